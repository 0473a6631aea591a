//! A strong offline solver for one trial: the whole control sequence optimised from the
//! initial state (optionally with a fixed prefix of executed controls) against the trial's own
//! disturbance realisation, or none.
//!
//! The plant is the runtime's bicycle (`x_{k+1} = f(x_k, actuate(u_k, w_k))`, the closed
//! loop of `tfstl simulate`), the objective the exact robustness of `x_0 ..= x_T` (the blob's
//! spec and signals), its gradient the runtime's reverse mode through the spec and the plant.
//! Each start runs a continuation: projected L-BFGS ([`crate::closed_loop::lbfgs`]) on the smooth
//! robustness at rising temperatures (log-sum-exp spreads the gradient over every near-active
//! time step, so the optimiser sees where to go while the exact semantics gives a subgradient
//! at one sample), then on the exact robustness to convergence. The best exact ρ over all
//! starts and stages is kept; since every evaluated point is a real control sequence under
//! the trial's disturbance, ρ > 0 found is a certificate, while ρ ≤ 0 is only evidence.

use crate::caps::{HOST_CAP, HOST_NS};
use crate::closed_loop::lbfgs::{LbfgsOptions, minimize};
use crate::tfw::HostConfig;
use tfstl::dynamics::{Bicycle, Dynamics};
use tfstl::model::{NU, NX};
use tfstl::rng::Rng;
use tfstl::robustness::{TrajectoryBuffers, robustness, robustness_grad};
use tfstl::stl::{Formula, Mode, SignalSet};

/// Largest trajectory (states) the solver's buffers hold: the longest supported horizon + 1.
pub const MAX_STATES: usize = 101;

/// Trajectory → robustness buffers of the solver.
type Buffers = TrajectoryBuffers<NX, MAX_STATES, HOST_NS, HOST_CAP>;

/// One stage of the continuation: a semantics and an iteration budget.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stage {
    /// Robustness semantics the stage maximises.
    pub mode: Mode,
    /// L-BFGS iterations at most.
    pub iterations: usize,
}

/// How hard the solver tries.
#[derive(Clone, Debug, PartialEq)]
pub struct SolveOptions {
    /// The continuation each start runs, in order.
    pub stages: Vec<Stage>,
    /// Random starts on top of the given ones (piecewise-constant plans).
    pub random_starts: usize,
    /// Steps per piece of a random start.
    pub piece: usize,
    /// Seed of the random starts.
    pub seed: u64,
    /// Stop as soon as an exact ρ of at least this is found (`f32::INFINITY`: never).
    pub enough: f32,
}

impl Default for SolveOptions {
    /// Smooth β = 2, 5, 20, 100 (300 iterations each), then exact (1 000); 12 random starts
    /// of pieces of 5 steps; stop at ρ ≥ 0.05.
    fn default() -> Self {
        let smooth = |beta| Stage {
            mode: Mode::Smooth { beta },
            iterations: 300,
        };
        SolveOptions {
            stages: vec![
                smooth(2.0),
                smooth(5.0),
                smooth(20.0),
                smooth(100.0),
                Stage {
                    mode: Mode::Exact,
                    iterations: 1000,
                },
            ],
            random_starts: 12,
            piece: 5,
            seed: 0x5eed,
            enough: 0.05,
        }
    }
}

/// The best control sequence found.
#[derive(Clone, Debug, PartialEq)]
pub struct Solution {
    /// Its exact robustness.
    pub rho: f32,
    /// The controls after the prefix (`T − prefix` of them).
    pub controls: Vec<[f32; NU]>,
    /// Which start found it (index into the given starts, then the random ones).
    pub start: usize,
    /// Objective evaluations over every start and stage.
    pub evaluations: usize,
}

/// Why the solver could not run.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SolveError(pub String);

impl std::fmt::Display for SolveError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for SolveError {}

/// One trial's shooting problem.
pub struct Problem<'a> {
    /// Plant.
    pub dynamics: &'a Bicycle,
    /// The spec.
    pub formula: &'a Formula<HOST_CAP>,
    /// Its signals in the trial's environment.
    pub signals: &'a SignalSet<HOST_NS>,
    /// Initial state.
    pub x0: [f32; NX],
    /// The disturbance of every step (`T` of them; zeros for the undisturbed problem).
    pub w: &'a [[f32; NU]],
    /// Controls held fixed at the first steps (executed ones, to ask whether the episode was
    /// still recoverable after them).
    pub prefix: &'a [[f32; NU]],
}

/// The signals of the blob's spec in environment `env`.
pub fn signals(config: &HostConfig, env: &[f32]) -> Result<SignalSet<HOST_NS>, SolveError> {
    let mut s = SignalSet::new();
    config
        .signals
        .instantiate(env, NX, &mut s)
        .map_err(|e| SolveError(format!("environment: {e}")))?;
    Ok(s)
}

/// Evaluation workspace.
struct Work {
    states: Vec<[f32; NX]>,
    applied: Vec<[f32; NU]>,
    gx: Vec<[f32; NX]>,
    buf: Box<Buffers>,
}

impl Problem<'_> {
    /// Steps `T`.
    pub fn steps(&self) -> usize {
        self.w.len()
    }

    /// Free controls `T − prefix`.
    pub fn free(&self) -> usize {
        self.steps().saturating_sub(self.prefix.len())
    }

    fn check(&self) -> Result<(), SolveError> {
        if self.w.is_empty() || self.w.len() + 1 > MAX_STATES {
            return Err(SolveError(format!(
                "horizon {} outside 1..={}",
                self.w.len(),
                MAX_STATES - 1
            )));
        }
        if self.prefix.len() > self.w.len() {
            return Err(SolveError("prefix longer than the horizon".into()));
        }
        Ok(())
    }

    fn work(&self) -> Work {
        Work {
            states: Vec::with_capacity(self.steps() + 1),
            applied: Vec::with_capacity(self.steps()),
            gx: Vec::with_capacity(self.steps() + 1),
            buf: Box::new(TrajectoryBuffers::new()),
        }
    }

    /// The plant under `prefix ⧺ u` into `wk.states`, `wk.applied`.
    fn simulate(&self, u: &[[f32; NU]], wk: &mut Work) {
        wk.states.clear();
        wk.applied.clear();
        let mut x = self.x0;
        wk.states.push(x);
        for (k, c) in self.prefix.iter().chain(u).enumerate() {
            let a = self.dynamics.actuate(c, &self.w[k]);
            x = self.dynamics.step(&x, &a);
            wk.applied.push(a);
            wk.states.push(x);
        }
    }

    /// The trajectory `x_0 ..= x_T` under `prefix ⧺ u` (`u` of [`Problem::free`] controls).
    pub fn trajectory(&self, u: &[[f32; NU]]) -> Vec<[f32; NX]> {
        let mut wk = self.work();
        self.simulate(u, &mut wk);
        wk.states
    }

    /// Exact ρ of the trajectory under `prefix ⧺ u`.
    pub fn rho(&self, u: &[[f32; NU]]) -> Result<f32, SolveError> {
        self.check()?;
        let mut wk = self.work();
        self.value(u, Mode::Exact, &mut wk)
    }

    fn value(&self, u: &[[f32; NU]], mode: Mode, wk: &mut Work) -> Result<f32, SolveError> {
        self.simulate(u, wk);
        robustness(
            self.formula,
            self.signals,
            &wk.states[..1],
            &wk.states[1..],
            mode,
            &mut wk.buf,
        )
        .map_err(|e| SolveError(format!("robustness: {e}")))
    }

    /// ρ under `mode` and ∂ρ/∂u into `grad`.
    fn value_grad(
        &self,
        u: &[[f32; NU]],
        mode: Mode,
        wk: &mut Work,
        grad: &mut [[f32; NU]],
    ) -> Result<f32, SolveError> {
        self.simulate(u, wk);
        let t = self.steps();
        wk.gx.clear();
        wk.gx.resize(t + 1, [0.0; NX]);
        let rho = robustness_grad(
            self.formula,
            self.signals,
            &wk.states[..1],
            &wk.states[1..],
            mode,
            1.0,
            &mut wk.buf,
            &mut wk.gx,
        )
        .map_err(|e| SolveError(format!("robustness: {e}")))?;
        let p = self.prefix.len();
        let mut adj = [0.0f32; NX];
        for k in (p..t).rev() {
            let mut a = wk.gx[k + 1];
            for i in 0..NX {
                a[i] += adj[i];
            }
            let (dx, dua) = self.dynamics.step_vjp(&wk.states[k], &wk.applied[k], &a);
            adj = dx;
            grad[k - p] = self.dynamics.actuate_vjp(&u[k - p], &self.w[k], &dua);
        }
        Ok(rho)
    }

    /// Runs the continuation of `opts` from `start` (projected into the box); returns the
    /// best exact ρ seen at a stage's end and its controls, and the evaluations.
    fn polish(
        &self,
        start: &[[f32; NU]],
        opts: &SolveOptions,
        wk: &mut Work,
    ) -> Result<(f32, Vec<[f32; NU]>, usize), SolveError> {
        let n = self.free();
        let (lo, hi) = self.dynamics.control_bounds();
        let lo64: Vec<f64> = (0..n * NU).map(|i| f64::from(lo[i % NU])).collect();
        let hi64: Vec<f64> = (0..n * NU).map(|i| f64::from(hi[i % NU])).collect();
        let clampu =
            |c: &[f32; NU]| -> [f32; NU] { core::array::from_fn(|i| c[i].clamp(lo[i], hi[i])) };
        let mut cur: Vec<[f32; NU]> = start.iter().map(clampu).collect();
        cur.resize(n, [0.0; NU]);
        let mut best_u = cur.clone();
        let mut best = self.value(&cur, Mode::Exact, wk)?;
        let mut evals = 1;
        let mut u = vec![[0.0f32; NU]; n];
        let mut gu = vec![[0.0f32; NU]; n];
        for stage in &opts.stages {
            if best >= opts.enough {
                break;
            }
            let mut z: Vec<f64> = cur.as_flattened().iter().map(|&v| f64::from(v)).collect();
            let mut failure = None;
            let r = minimize(
                |z, g| {
                    for (ui, zi) in u.as_flattened_mut().iter_mut().zip(z) {
                        *ui = *zi as f32;
                    }
                    match self.value_grad(&u, stage.mode, wk, &mut gu) {
                        Ok(rho) => {
                            for (gi, v) in g.iter_mut().zip(gu.as_flattened()) {
                                *gi = -f64::from(*v);
                            }
                            -f64::from(rho)
                        }
                        Err(e) => {
                            failure = Some(e);
                            f64::NAN
                        }
                    }
                },
                &mut z,
                &lo64,
                &hi64,
                &LbfgsOptions {
                    max_iter: stage.iterations,
                    pg_tol: 1e-9,
                    ..LbfgsOptions::default()
                },
            );
            if let Some(e) = failure {
                return Err(e);
            }
            // A start where the objective is not finite is skipped, not an error.
            let Ok(r) = r else { break };
            evals += r.evaluations;
            for (ci, zi) in cur.as_flattened_mut().iter_mut().zip(&z) {
                *ci = *zi as f32;
            }
            let exact = self.value(&cur, Mode::Exact, wk)?;
            evals += 1;
            if exact > best {
                best = exact;
                best_u.clone_from(&cur);
            }
        }
        Ok((best, best_u, evals))
    }

    /// The best exact ρ over `starts` (each `free()` controls long; shorter ones are padded
    /// with zeros) and `opts.random_starts` random ones.
    pub fn solve(
        &self,
        starts: &[Vec<[f32; NU]>],
        opts: &SolveOptions,
    ) -> Result<Solution, SolveError> {
        self.check()?;
        let mut wk = self.work();
        let n = self.free();
        let (lo, hi) = self.dynamics.control_bounds();
        let mut rng = Rng::new(opts.seed);
        let piece = opts.piece.max(1);
        let random: Vec<Vec<[f32; NU]>> = (0..opts.random_starts)
            .map(|_| {
                let mut v = Vec::with_capacity(n);
                let mut c = [0.0f32; NU];
                for k in 0..n {
                    if k % piece == 0 {
                        c = core::array::from_fn(|i| lo[i] + (hi[i] - lo[i]) * rng.uniform());
                    }
                    v.push(c);
                }
                v
            })
            .collect();
        let mut best = Solution {
            rho: f32::NEG_INFINITY,
            controls: vec![[0.0; NU]; n],
            start: 0,
            evaluations: 0,
        };
        for (i, s) in starts.iter().chain(&random).enumerate() {
            let (rho, u, ev) = self.polish(s, opts, &mut wk)?;
            best.evaluations += ev;
            if rho > best.rho {
                best.rho = rho;
                best.controls = u;
                best.start = i;
            }
            if best.rho >= opts.enough {
                break;
            }
        }
        Ok(best)
    }
}

#[cfg(test)]
mod tests {
    //! The solver's plan gradient against central finite differences, and a solve raising a
    //! violating plan's robustness with a certificate that replays to the same ρ.
    use super::*;
    use crate::tfw::TfwFile;
    use std::path::Path;

    /// Relative / absolute tolerance of the f32 plan gradient against central differences.
    const FD_REL: f32 = 3e-2;
    const FD_ABS: f32 = 3e-3;

    fn blob() -> TfwFile {
        let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../weights/coverage-h32.tfw");
        TfwFile::read(&p).unwrap()
    }

    #[test]
    fn smooth_plan_gradient_matches_finite_differences() {
        let f = blob();
        let sig = signals(&f.config, &[6.0]).unwrap();
        let w: Vec<[f32; NU]> = (0..55).map(|k| [0.01 * (k % 3) as f32, -0.005]).collect();
        let prefix = [[0.5f32, 0.1]; 3];
        let p = Problem {
            dynamics: &f.config.dynamics,
            formula: &f.config.formula,
            signals: &sig,
            x0: [4.0, -3.0, 1.5, 1.0],
            w: &w,
            prefix: &prefix,
        };
        let u: Vec<[f32; NU]> = (0..p.free())
            .map(|k| [1.0 - 0.04 * k as f32, 0.2 * ((k as f32) * 0.3).sin()])
            .collect();
        let mode = Mode::Smooth { beta: 5.0 };
        let mut wk = p.work();
        let mut g = vec![[0.0; NU]; u.len()];
        p.value_grad(&u, mode, &mut wk, &mut g).unwrap();
        let h = 2e-3f32;
        let mut checked = 0;
        for k in (0..u.len()).step_by(7) {
            for i in 0..NU {
                let mut v = u.clone();
                v[k][i] += h;
                let up = p.value(&v, mode, &mut wk).unwrap();
                v[k][i] -= 2.0 * h;
                let dn = p.value(&v, mode, &mut wk).unwrap();
                let fd = (up - dn) / (2.0 * h);
                assert!(
                    (fd - g[k][i]).abs() <= FD_ABS + FD_REL * fd.abs(),
                    "u[{k}][{i}]: analytic {} fd {fd}",
                    g[k][i]
                );
                checked += usize::from(g[k][i] != 0.0);
            }
        }
        assert!(checked > 4, "too few non-zero gradient entries checked");
    }

    #[test]
    fn a_solve_improves_a_violating_plan_and_its_controls_replay() {
        let f = blob();
        let sig = signals(&f.config, &[6.0]).unwrap();
        let w = vec![[0.0f32; NU]; 55];
        let p = Problem {
            dynamics: &f.config.dynamics,
            formula: &f.config.formula,
            signals: &sig,
            x0: [4.0, -3.0, 1.5, 1.0],
            w: &w,
            prefix: &[],
        };
        let brake = vec![[-3.0f32, 0.0]; 55];
        let rho0 = p.rho(&brake).unwrap();
        assert!(rho0 < 0.0, "{rho0}");
        let opts = SolveOptions {
            random_starts: 0,
            ..SolveOptions::default()
        };
        let s = p.solve(&[brake], &opts).unwrap();
        assert!(s.rho > 0.0, "{} from {rho0}", s.rho);
        assert_eq!(p.rho(&s.controls).unwrap(), s.rho);
        let (lo, hi) = f.config.dynamics.control_bounds();
        for c in &s.controls {
            for i in 0..NU {
                assert!(c[i] >= lo[i] && c[i] <= hi[i], "{c:?}");
            }
        }
    }
}
