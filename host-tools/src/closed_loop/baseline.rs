//! The paper's baseline: a shooting method that re-plans the remaining controls at every step.
//!
//! At step `t` with observed states `x_0 ..= x_t`, the plan `u_t .. u_{T−1}` is scored by the
//! exact robustness of `x_0 ..= x_t ⧺ x̂_{t+1} ..= x̂_T`, where `x̂` is the plant rolled out
//! from `x_t` under the plan with **zero disturbance**. When that robustness is negative, at
//! most [`BASELINE_ITERATIONS`] iterations of projected L-BFGS ([`super::lbfgs`]) maximise it
//! over the plan within the control box, with the runtime's exact gradient: plant forward with
//! [`Dynamics::step`], `∂ρ/∂x̂` from [`robustness_grad`], back through [`Dynamics::step_vjp`]
//! (and [`Dynamics::actuate_vjp`]). The first control of the plan is applied; the rest, shifted
//! by one, warm-starts the next step. The plan of step 0 is π_θ's own rollout from the initial
//! LSTM state under zero disturbance.

use super::lbfgs::{LbfgsError, LbfgsOptions, minimize};
use tfstl::dynamics::Dynamics;
use tfstl::model::{NU, NX};
use tfstl::nn::LstmState;
use tfstl::robustness::{RobustnessError, TrajectoryBuffers, robustness, robustness_grad};
use tfstl::rollout::{GateTape, Rollout, RolloutError, Start, Tape};
use tfstl::stl::{Formula, Mode, SignalSet};

/// L-BFGS iterations per control step at most (the paper's budget).
pub const BASELINE_ITERATIONS: usize = 3;

/// Why a baseline step failed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BaselineError {
    /// `step` before `reset`, or past the horizon.
    NotReady,
    /// The warm-start rollout of π_θ failed.
    Rollout(RolloutError),
    /// Judging a plan failed.
    Robustness(RobustnessError),
    /// The optimiser rejected the problem.
    Optimiser(LbfgsError),
}

impl std::fmt::Display for BaselineError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            BaselineError::NotReady => {
                f.write_str("baseline stepped before reset or past the horizon")
            }
            BaselineError::Rollout(e) => write!(f, "baseline warm start: {e}"),
            BaselineError::Robustness(e) => write!(f, "baseline plan: {e}"),
            BaselineError::Optimiser(e) => write!(f, "baseline optimiser: {e}"),
        }
    }
}

impl std::error::Error for BaselineError {}

/// What one baseline step did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BaselineReport {
    /// Robustness of the warm-start plan.
    pub rho_before: f32,
    /// Robustness of the plan that was applied.
    pub rho_after: f32,
    /// L-BFGS iterations taken (0 when the plan already satisfied the spec).
    pub iterations: usize,
    /// Objective evaluations (forward + gradient).
    pub evaluations: usize,
}

/// Per-episode state of the baseline (`T` steps, `N = T + 1` states), heap-allocated.
pub struct BaselineState<
    const NH: usize,
    const T: usize,
    const N: usize,
    const NS: usize,
    const CAP: usize,
> {
    init: Option<LstmState<NH>>,
    history: Vec<[f32; NX]>,
    plan: Vec<[f32; NU]>,
    pred: Vec<[f32; NX]>,
    applied: Vec<[f32; NU]>,
    gx: Vec<[f32; NX]>,
    tape: Box<Tape<NX, NU, NH, T, N>>,
    traj: Box<TrajectoryBuffers<NX, N, NS, CAP>>,
}

impl<const NH: usize, const T: usize, const N: usize, const NS: usize, const CAP: usize>
    BaselineState<NH, T, N, NS, CAP>
{
    /// Empty state; [`Baseline::reset`] before use.
    pub fn new() -> Self {
        BaselineState {
            init: None,
            history: Vec::with_capacity(N),
            plan: Vec::with_capacity(T),
            pred: Vec::with_capacity(N),
            applied: Vec::with_capacity(T),
            gx: Vec::with_capacity(N),
            tape: Box::new(Tape::new()),
            traj: Box::new(TrajectoryBuffers::new()),
        }
    }

    /// The plan for the remaining steps (after the last `step`).
    pub fn plan(&self) -> &[[f32; NU]] {
        &self.plan
    }
}

impl<const NH: usize, const T: usize, const N: usize, const NS: usize, const CAP: usize> Default
    for BaselineState<NH, T, N, NS, CAP>
{
    fn default() -> Self {
        Self::new()
    }
}

/// The shooting baseline: π_θ for the first plan, the plant and the spec for re-planning.
pub struct Baseline<'a, 'w, D, const NH: usize, const CAP: usize, const NS: usize> {
    /// Policy and plant (the policy only warm-starts step 0).
    pub rollout: Rollout<'a, 'w, D, NX, NU, NH>,
    /// The specification.
    pub formula: &'a Formula<CAP>,
    /// Its signals in this environment.
    pub signals: &'a SignalSet<NS>,
    /// Optimiser settings (`max_iter` is the per-step budget).
    pub options: LbfgsOptions,
}

/// L-BFGS settings of the baseline: [`BASELINE_ITERATIONS`] iterations, memory 10.
pub fn baseline_options() -> LbfgsOptions {
    LbfgsOptions {
        max_iter: BASELINE_ITERATIONS,
        pg_tol: 1e-9,
        ..LbfgsOptions::default()
    }
}

impl<D: Dynamics<NX, NU>, const NH: usize, const CAP: usize, const NS: usize>
    Baseline<'_, '_, D, NH, CAP, NS>
{
    /// Starts an episode whose initial LSTM state (from the encoder and init nets) is `init`.
    pub fn reset<const T: usize, const N: usize>(
        &self,
        st: &mut BaselineState<NH, T, N, NS, CAP>,
        init: &LstmState<NH>,
    ) {
        st.init = Some(*init);
        st.history.clear();
        st.plan.clear();
    }

    /// Plant rollout of `plan` from `x` with zero disturbance into `st.pred` (and the applied
    /// controls into `st.applied`).
    fn predict<const T: usize, const N: usize>(
        &self,
        st: &mut BaselineState<NH, T, N, NS, CAP>,
        x: &[f32; NX],
        plan: &[[f32; NU]],
    ) {
        let d = self.rollout.dynamics;
        st.pred.clear();
        st.applied.clear();
        st.pred.push(*x);
        for u in plan {
            let ua = d.actuate(u, &[0.0; NU]);
            let next = d.step(st.pred.last().unwrap_or(x), &ua);
            st.applied.push(ua);
            st.pred.push(next);
        }
    }

    /// ρ of `history ⧺ rollout(plan)`.
    fn value<const T: usize, const N: usize>(
        &self,
        st: &mut BaselineState<NH, T, N, NS, CAP>,
        x: &[f32; NX],
        plan: &[[f32; NU]],
    ) -> Result<f32, RobustnessError> {
        self.predict(st, x, plan);
        robustness(
            self.formula,
            self.signals,
            &st.history,
            &st.pred[1..],
            Mode::Exact,
            &mut st.traj,
        )
    }

    /// ρ of `history ⧺ rollout(plan)` and `∂ρ/∂plan` into `grad`.
    fn value_grad<const T: usize, const N: usize>(
        &self,
        st: &mut BaselineState<NH, T, N, NS, CAP>,
        x: &[f32; NX],
        plan: &[[f32; NU]],
        grad: &mut [[f32; NU]],
    ) -> Result<f32, RobustnessError> {
        self.predict(st, x, plan);
        let k = plan.len();
        st.gx.clear();
        st.gx.resize(k + 1, [0.0; NX]);
        let rho = robustness_grad(
            self.formula,
            self.signals,
            &st.history,
            &st.pred[1..],
            Mode::Exact,
            1.0,
            &mut st.traj,
            &mut st.gx,
        )?;
        let d = self.rollout.dynamics;
        let mut adj = [0.0f32; NX];
        for j in (0..k).rev() {
            let mut a = st.gx[j + 1];
            for i in 0..NX {
                a[i] += adj[i];
            }
            let (dx, dua) = d.step_vjp(&st.pred[j], &st.applied[j], &a);
            adj = dx;
            grad[j] = d.actuate_vjp(&plan[j], &[0.0; NU], &dua);
        }
        Ok(rho)
    }

    /// Consumes the state `x_t` and returns `u_t`.
    pub fn step<const T: usize, const N: usize>(
        &self,
        st: &mut BaselineState<NH, T, N, NS, CAP>,
        x: &[f32; NX],
    ) -> Result<([f32; NU], BaselineReport), BaselineError> {
        let Some(init) = st.init else {
            return Err(BaselineError::NotReady);
        };
        let t = st.history.len();
        if t >= T {
            return Err(BaselineError::NotReady);
        }
        st.history.push(*x);
        if t == 0 {
            let zero = [[0.0; NU]; T];
            self.rollout
                .forward(
                    self.rollout.policy.head,
                    Start::Initial { x: *x, init: &init },
                    &zero,
                    None,
                    &mut st.tape,
                    None::<&mut GateTape<NH, 0>>,
                )
                .map_err(BaselineError::Rollout)?;
            st.plan.clear();
            st.plan.extend((0..T).filter_map(|k| st.tape.control(k)));
        }
        let plan = std::mem::take(&mut st.plan);
        let rho0 = self
            .value(st, x, &plan)
            .map_err(BaselineError::Robustness)?;
        let mut report = BaselineReport {
            rho_before: rho0,
            rho_after: rho0,
            iterations: 0,
            evaluations: 1,
        };
        let mut plan = plan;
        if rho0 < 0.0 {
            let (lo, hi) = self.rollout.dynamics.control_bounds();
            let k = plan.len();
            let lo64: Vec<f64> = (0..k * NU).map(|i| f64::from(lo[i % NU])).collect();
            let hi64: Vec<f64> = (0..k * NU).map(|i| f64::from(hi[i % NU])).collect();
            let mut z: Vec<f64> = plan.as_flattened().iter().map(|&v| f64::from(v)).collect();
            let mut u = vec![[0.0f32; NU]; k];
            let mut gu = vec![[0.0f32; NU]; k];
            let mut failure = None;
            let r = minimize(
                |z, g| {
                    for (ui, zi) in u.as_flattened_mut().iter_mut().zip(z) {
                        *ui = *zi as f32;
                    }
                    match self.value_grad(st, x, &u, &mut gu) {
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
                &self.options,
            );
            if let Some(e) = failure {
                return Err(BaselineError::Robustness(e));
            }
            let r = r.map_err(BaselineError::Optimiser)?;
            for (p, zi) in plan.as_flattened_mut().iter_mut().zip(&z) {
                *p = *zi as f32;
            }
            report.iterations = r.iterations;
            report.evaluations += r.evaluations;
            report.rho_after = -(r.f as f32);
        }
        let u = plan[0];
        plan.remove(0);
        st.plan = plan;
        Ok((u, report))
    }
}

#[cfg(test)]
mod tests {
    //! The baseline's plan gradient against central finite differences, and its optimisation
    //! raising the plan's robustness.
    use super::*;
    use tfstl::dynamics::Bicycle;
    use tfstl::nn::{DenseParams, LstmParams};
    use tfstl::policy::{Policy, Standardise};
    use tfstl::stl::{Cmp, Formula, Interval, SignalMap};

    /// Tolerances of this file: relative FD error of the plan gradient (f32 plant, h = 1e-3).
    const FD_REL: f32 = 2e-2;
    const FD_ABS: f32 = 2e-3;

    const T: usize = 10;
    const N: usize = T + 1;
    const NH: usize = 4;
    const CAP: usize = 8;
    const NS: usize = 2;

    /// `F[0,10] (d_goal < 0)` for a goal disc at (3, 4), radius 1, and `G (V < 4)`.
    fn spec() -> (Formula<CAP>, SignalSet<NS>) {
        let mut s = SignalSet::new();
        let d = s
            .push(
                "d_goal",
                SignalMap::Circle {
                    x: 0,
                    y: 1,
                    centre: [3.0, 4.0],
                    radius: 1.0,
                },
            )
            .unwrap();
        let v = s.push("V", SignalMap::Component { index: 3 }).unwrap();
        let mut f = Formula::new();
        let a = f.pred(d, Cmp::Lt, 0.0).unwrap();
        let ev = f.eventually(Interval::bounded(0, 10).unwrap(), a).unwrap();
        let b = f.pred(v, Cmp::Lt, 4.0).unwrap();
        let g = f.always(Interval::ALL, b).unwrap();
        f.and(ev, g).unwrap();
        (f, s)
    }

    fn fixture() -> (LstmParams<NX, NH>, DenseParams<NH, NU>) {
        let mut l = LstmParams::zeros();
        let mut h = DenseParams::zeros();
        let mut k = 0.3f32;
        let (wi, wh) = (&mut l.w_ih, &mut l.w_hh);
        for v in wi
            .as_flattened_mut()
            .as_flattened_mut()
            .iter_mut()
            .chain(wh.as_flattened_mut().as_flattened_mut())
        {
            k = (k * 7.13 + 0.17) % 1.0;
            *v = k - 0.5;
        }
        for v in h.w.as_flattened_mut() {
            k = (k * 7.13 + 0.17) % 1.0;
            *v = k - 0.5;
        }
        (l, h)
    }

    type TestState = BaselineState<NH, T, N, NS, CAP>;

    /// Runs `f` on the baseline over [`fixture`]'s policy and the paper's bicycle, with a state
    /// reset at the zero LSTM state.
    fn with_baseline(f: impl FnOnce(&Baseline<'_, '_, Bicycle, NH, CAP, NS>, &mut TestState)) {
        let (formula, signals) = spec();
        let (lp, hp) = fixture();
        let bike = Bicycle::PAPER;
        let (u_lo, u_hi) = bike.control_bounds();
        let policy = Policy {
            lstm: lp.view(),
            head: hp.view(),
            input: Standardise::IDENTITY,
            u_lo,
            u_hi,
        };
        let b = Baseline {
            rollout: Rollout {
                policy: &policy,
                dynamics: &bike,
            },
            formula: &formula,
            signals: &signals,
            options: baseline_options(),
        };
        let mut st = TestState::new();
        b.reset(&mut st, &LstmState::zeros());
        f(&b, &mut st);
    }

    #[test]
    fn plan_gradient_matches_finite_differences() {
        with_baseline(|b, st| {
            let x0 = [0.0, 0.0, 1.0, 1.0];
            st.history.push(x0);
            let plan: Vec<[f32; NU]> = (0..T)
                .map(|k| [0.5 - 0.1 * k as f32, 0.2 - 0.03 * k as f32])
                .collect();
            let mut g = vec![[0.0; NU]; T];
            b.value_grad(st, &x0, &plan, &mut g).unwrap();
            let h = 1e-3f32;
            for k in 0..T {
                for i in 0..NU {
                    let mut p = plan.clone();
                    p[k][i] += h;
                    let up = b.value(st, &x0, &p).unwrap();
                    p[k][i] -= 2.0 * h;
                    let dn = b.value(st, &x0, &p).unwrap();
                    let fd = (up - dn) / (2.0 * h);
                    let err = (fd - g[k][i]).abs();
                    assert!(
                        err <= FD_ABS + FD_REL * fd.abs(),
                        "u[{k}][{i}]: analytic {} fd {fd}",
                        g[k][i]
                    );
                }
            }
        });
    }

    #[test]
    fn a_violating_plan_is_improved_and_controls_stay_in_the_box() {
        with_baseline(|b, st| {
            let bike = Bicycle::PAPER;
            let (lo, hi) = bike.control_bounds();
            let mut x = [0.0, 0.0, 1.0, 0.5];
            let (u, r) = b.step(st, &x).unwrap();
            assert!(r.rho_before < 0.0, "{r:?}");
            assert!(r.iterations > 0 && r.rho_after > r.rho_before, "{r:?}");
            for p in std::iter::once(&u).chain(st.plan()) {
                for i in 0..NU {
                    assert!(p[i] >= lo[i] && p[i] <= hi[i], "{p:?}");
                }
            }
            assert_eq!(st.plan().len(), T - 1);
            x = bike.step(&x, &u);
            let (_, r2) = b.step(st, &x).unwrap();
            // The shifted plan starts where the last optimisation ended.
            assert!((r2.rho_before - r.rho_after).abs() < 1e-5, "{r:?} {r2:?}");
        });
    }
}
