//! The per-sample training objectives of Algorithm 1 and their exact gradients, built on the
//! runtime's own forward and reverse code (so what is trained is what is flashed).
//!
//! The objectives start from an environment code (the encoder runs once per environment and
//! batch, outside these functions): `[code, std x0] → init nets → (h0, c0) → rollout`. They
//! accumulate gradients for the init nets, the LSTM and the head into [`CoreGrads`] and return
//! the adjoint of the code for the encoder's backward pass.
//!
//! - STL: `LeakyReLU(−ρ_β)` (slope [`LEAKY_SLOPE`]) of the smooth robustness of a closed-loop
//!   rollout under a sampled disturbance.
//! - STL, open loop ([`Execution::Blind`]): the same loss for the plan made at t = 0 executed
//!   blind — the controls of the undisturbed rollout applied to the plant under the sample's
//!   disturbance; the gradient flows through the disturbed plant into the plan's controls and
//!   from them through the undisturbed rollout (exact: the plan is a function of the
//!   parameters).
//! - Imitation (scheduled sampling): mean squared error of the standardised predicted states
//!   against a demonstration, plus `γ_imit` times that of the standardised controls; step `k`
//!   starts from the demonstration state when `forced[k]`, from the prediction otherwise.

use tfstl::dynamics::{Bicycle, Dynamics};
use tfstl::encoder::{InitState, InitStateParams, InitStateTape};
use tfstl::model::{NU, NX};
use tfstl::nn::{DenseParams, LstmParams, LstmState};
use tfstl::policy::{Policy, Standardise};
use tfstl::robustness::{RobustnessError, TrajectoryBuffers, robustness, robustness_grad};
use tfstl::rollout::{GateTape, Grads, Rollout, RolloutError, Start, Tape, Teacher};
use tfstl::stl::{Formula, Mode, SignalSet};

/// Slope of the LeakyReLU on the negative robustness (PyTorch's default).
pub const LEAKY_SLOPE: f32 = 0.01;

/// Gradients of everything but the encoder (owned, boxed by callers: ≈ 270 KB at NH = 128).
#[derive(Clone, Debug, PartialEq)]
pub struct CoreGrads<const NH: usize, const NE: usize> {
    /// Init nets.
    pub init: InitStateParams<NE, NX, NH>,
    /// LSTM.
    pub lstm: LstmParams<NX, NH>,
    /// Head.
    pub head: DenseParams<NH, NU>,
}

impl<const NH: usize, const NE: usize> CoreGrads<NH, NE> {
    /// Zeros, on the heap.
    pub fn boxed() -> Box<Self> {
        Box::new(CoreGrads {
            init: InitStateParams::zeros(),
            lstm: LstmParams::zeros(),
            head: DenseParams::zeros(),
        })
    }
}

/// The model parts an objective reads.
pub struct Core<'a, 'w, const NH: usize, const NE: usize, const CAP: usize> {
    /// Init nets.
    pub init: InitState<'w, NE, NX, NH>,
    /// LSTM, head, standardisation, control box.
    pub policy: &'a Policy<'w, NX, NU, NH>,
    /// Plant.
    pub dynamics: &'a Bicycle,
    /// Spec.
    pub formula: &'a Formula<CAP>,
    /// Standardisation of the controls (for the imitation loss).
    pub controls: Standardise<NU>,
}

/// Per-thread buffers for one sample at a time.
pub struct Scratch<
    const NH: usize,
    const T: usize,
    const N: usize,
    const NS: usize,
    const CAP: usize,
> {
    tape: Tape<NX, NU, NH, T, N>,
    gates: GateTape<NH, T>,
    traj: TrajectoryBuffers<NX, N, NS, CAP>,
    init_tape: InitStateTape<NH>,
    gx: [[f32; NX]; N],
    gu: [[f32; NU]; T],
    /// The blind execution of an open-loop plan.
    blind: [[f32; NX]; N],
}

impl<const NH: usize, const T: usize, const N: usize, const NS: usize, const CAP: usize>
    Scratch<NH, T, N, NS, CAP>
{
    /// Zeroed buffers on the heap.
    pub fn boxed() -> Box<Self> {
        Box::new(Scratch {
            tape: Tape::new(),
            gates: GateTape::new(),
            traj: TrajectoryBuffers::new(),
            init_tape: InitStateTape::zeros(),
            gx: [[0.0; NX]; N],
            gu: [[0.0; NU]; T],
            blind: [[0.0; NX]; N],
        })
    }

    /// The states of the last rollout.
    pub fn states(&self) -> &[[f32; NX]] {
        self.tape.states()
    }

    /// The commanded controls of the last rollout.
    pub fn controls(&self) -> impl Iterator<Item = [f32; NU]> + '_ {
        (0..self.tape.steps()).filter_map(|k| self.tape.control(k))
    }
}

/// Why an objective could not be evaluated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ObjectiveError {
    /// The rollout failed (lengths).
    Rollout(RolloutError),
    /// Judging the trajectory failed.
    Robustness(RobustnessError),
}

impl std::fmt::Display for ObjectiveError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ObjectiveError::Rollout(e) => write!(f, "rollout: {e}"),
            ObjectiveError::Robustness(e) => write!(f, "robustness: {e}"),
        }
    }
}

impl std::error::Error for ObjectiveError {}

impl From<RolloutError> for ObjectiveError {
    fn from(e: RolloutError) -> Self {
        ObjectiveError::Rollout(e)
    }
}

impl From<RobustnessError> for ObjectiveError {
    fn from(e: RobustnessError) -> Self {
        ObjectiveError::Robustness(e)
    }
}

/// How an STL sample's controls reach the plant.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Execution {
    /// Closed loop: the rollout under the disturbance itself.
    ClosedLoop,
    /// Open loop: the plan — the commanded controls of the undisturbed rollout — applied
    /// blind to the plant under the disturbance.
    Blind,
}

/// What one STL sample gave.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StlSample {
    /// `LeakyReLU(−ρ_β)`.
    pub loss: f32,
    /// The smooth robustness `ρ_β`.
    pub rho_smooth: f32,
    /// The exact robustness of the same rollout.
    pub rho: f32,
}

impl<const NH: usize, const NE: usize, const CAP: usize> Core<'_, '_, NH, NE, CAP> {
    fn start_state<const T: usize, const N: usize, const NS: usize>(
        &self,
        code: &[f32; NE],
        x0: &[f32; NX],
        s: &mut Scratch<NH, T, N, NS, CAP>,
    ) -> LstmState<NH> {
        let mut init = LstmState::zeros();
        self.init.forward(
            code,
            &self.policy.input.apply(x0),
            &mut s.init_tape,
            &mut init,
        );
        init
    }

    fn finish_backward<const T: usize, const N: usize, const NS: usize>(
        &self,
        code: &[f32; NE],
        x0: &[f32; NX],
        d_init: &LstmState<NH>,
        s: &Scratch<NH, T, N, NS, CAP>,
        grads: &mut CoreGrads<NH, NE>,
        dcode: &mut [f32; NE],
    ) {
        let mut dc = [0.0; NE];
        self.init.vjp(
            code,
            &self.policy.input.apply(x0),
            &s.init_tape,
            d_init,
            Some(&mut dc),
            None,
            Some(&mut grads.init),
        );
        for (d, v) in dcode.iter_mut().zip(dc) {
            *d += v;
        }
    }

    /// Exact ρ of `x0 ⧺ pred`, and the smooth `ρ_β` with its gradient (scaled by `weight`)
    /// written into `gx` (one per state); returns `(ρ, ρ_β, dl)` where `dl` is the slope of
    /// the loss: `LeakyReLU(−ρ_β) = dl · ρ_β`, `dl = −1` for `ρ_β < 0`, `−slope` otherwise.
    fn judge<const N: usize, const NS: usize>(
        &self,
        signals: &SignalSet<NS>,
        x0: &[f32; NX],
        pred: &[[f32; NX]],
        beta: f32,
        weight: f32,
        traj: &mut TrajectoryBuffers<NX, N, NS, CAP>,
        gx: &mut [[f32; NX]],
    ) -> Result<(f32, f32, f32), ObjectiveError> {
        let history = [*x0];
        let rho = robustness(self.formula, signals, &history, pred, Mode::Exact, traj)?;
        gx.fill([0.0; NX]);
        let mode = Mode::Smooth { beta };
        let rho_smooth = robustness_grad(
            self.formula,
            signals,
            &history,
            pred,
            mode,
            weight,
            traj,
            gx,
        )?;
        let dl = if rho_smooth < 0.0 { -1.0 } else { -LEAKY_SLOPE };
        Ok((rho, rho_smooth, dl))
    }

    /// The STL objective of one `(environment, x0, disturbance)` sample, executed as `exec`
    /// says, scaled by `weight` into the gradients (`weight = 1 / batch` for a batch mean);
    /// adds the code adjoint into `dcode`. `w.len()` steps are rolled out.
    pub fn stl<const T: usize, const N: usize, const NS: usize>(
        &self,
        signals: &SignalSet<NS>,
        code: &[f32; NE],
        x0: &[f32; NX],
        w: &[[f32; NU]],
        exec: Execution,
        beta: f32,
        weight: f32,
        s: &mut Scratch<NH, T, N, NS, CAP>,
        grads: &mut CoreGrads<NH, NE>,
        dcode: &mut [f32; NE],
    ) -> Result<StlSample, ObjectiveError> {
        let k = w.len();
        if k > T {
            return Err(RolloutError::TooManySteps.into());
        }
        let blind = exec == Execution::Blind;
        let r = Rollout {
            policy: self.policy,
            dynamics: self.dynamics,
        };
        let init = self.start_state(code, x0, s);
        let head = self.policy.head;
        let zero = [[0.0; NU]; T];
        r.forward(
            head,
            Start::Initial {
                x: *x0,
                init: &init,
            },
            if blind { &zero[..k] } else { w },
            None,
            &mut s.tape,
            Some(&mut s.gates),
        )?;
        if blind {
            // x_{j+1} = f(x_j, actuate(u_j, w_j)) with the plan's u_j.
            s.blind[0] = *x0;
            for j in 0..k {
                let ua = self.dynamics.actuate(&s.tape.head[j].u, &w[j]);
                s.blind[j + 1] = self.dynamics.step(&s.blind[j], &ua);
            }
        }
        let pred = if blind {
            &s.blind[1..=k]
        } else {
            &s.tape.states()[1..]
        };
        let gx = &mut s.gx[..k + 1];
        let (rho, rho_smooth, dl) = self.judge(signals, x0, pred, beta, weight, &mut s.traj, gx)?;
        let gu = if blind {
            // Back through the blind plant into the plan's controls; the plan's own states
            // carry no loss.
            for j in (0..k).rev() {
                let u = s.tape.head[j].u;
                let ua = self.dynamics.actuate(&u, &w[j]);
                let (dx, dua) = self.dynamics.step_vjp(&s.blind[j], &ua, &gx[j + 1]);
                let du = self.dynamics.actuate_vjp(&u, &w[j], &dua);
                for i in 0..NX {
                    gx[j][i] += dx[i];
                }
                for i in 0..NU {
                    s.gu[j][i] = dl * du[i];
                }
            }
            gx.fill([0.0; NX]);
            Some(&s.gu[..k])
        } else {
            for g in gx.iter_mut().flatten() {
                *g *= dl;
            }
            None
        };
        let d_init = r.backward(
            head,
            &mut s.tape,
            Some(&mut s.gates),
            None,
            gx,
            gu,
            Grads {
                head: Some(&mut grads.head),
                lstm: Some(&mut grads.lstm),
            },
        )?;
        self.finish_backward(code, x0, &d_init, s, grads, dcode);
        Ok(StlSample {
            loss: dl * rho_smooth,
            rho_smooth,
            rho,
        })
    }

    /// The imitation objective of one demonstration (`demo_x` has one more state than
    /// `demo_u` has controls), with teacher forcing where `forced[k]`; gradients scaled by
    /// `weight`; adds the code adjoint into `dcode`. Returns the (unweighted) loss.
    pub fn imitation<const T: usize, const N: usize, const NS: usize>(
        &self,
        code: &[f32; NE],
        demo_x: &[[f32; NX]],
        demo_u: &[[f32; NU]],
        forced: &[bool],
        gamma_imit: f32,
        weight: f32,
        s: &mut Scratch<NH, T, N, NS, CAP>,
        grads: &mut CoreGrads<NH, NE>,
        dcode: &mut [f32; NE],
    ) -> Result<f32, ObjectiveError> {
        let k = demo_u.len();
        if demo_x.len() != k + 1 || forced.len() < k || k > T {
            return Err(RolloutError::LengthMismatch.into());
        }
        let r = Rollout {
            policy: self.policy,
            dynamics: self.dynamics,
        };
        let x0 = demo_x[0];
        let init = self.start_state(code, &x0, s);
        let head = self.policy.head;
        let zero = [[0.0; NU]; T];
        let teacher = Teacher {
            states: demo_x,
            forced,
        };
        r.forward(
            head,
            Start::Initial { x: x0, init: &init },
            &zero[..k],
            Some(&teacher),
            &mut s.tape,
            Some(&mut s.gates),
        )?;
        let sx = self.policy.input.std;
        let su = self.controls.std;
        let (nx, nu) = ((k * NX) as f32, (k * NU) as f32);
        let mut state_mse = 0.0f32;
        let mut ctrl_mse = 0.0f32;
        s.gx[0] = [0.0; NX];
        for t in 1..=k {
            for i in 0..NX {
                let e = (s.tape.x[t][i] - demo_x[t][i]) / sx[i];
                state_mse += e * e / nx;
                s.gx[t][i] = weight * 2.0 * e / (sx[i] * nx);
            }
        }
        for t in 0..k {
            let u = s.tape.head[t].u;
            for i in 0..NU {
                let e = (u[i] - demo_u[t][i]) / su[i];
                ctrl_mse += e * e / nu;
                s.gu[t][i] = weight * gamma_imit * 2.0 * e / (su[i] * nu);
            }
        }
        let d_init = r.backward(
            head,
            &mut s.tape,
            Some(&mut s.gates),
            Some(&teacher),
            &mut s.gx[..k + 1],
            Some(&s.gu[..k]),
            Grads {
                head: Some(&mut grads.head),
                lstm: Some(&mut grads.lstm),
            },
        )?;
        self.finish_backward(code, &x0, &d_init, s, grads, dcode);
        Ok(state_mse + gamma_imit * ctrl_mse)
    }
}
