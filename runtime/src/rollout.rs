//! Unrolling the closed loop `LSTM → head → plant` to the horizon, with a tape for reverse mode.
//!
//! Step `k` of a rollout (starting from the real state `x̂₀ = x_t`):
//!
//! ```text
//! s_k   = LSTM(std(src_k), s_{k-1})        (for k = 0 only when starting from the init state)
//! u_k   = mid + half · tanh(W h_k + b)     (head)
//! x̂_k+1 = f(src_k, actuate(u_k, w_k))      (plant under disturbance w_k)
//! ```
//!
//! where `src_k = x̂_k`, or a demonstration state when the step is teacher-forced (imitation
//! training with scheduled sampling). Online, the LSTM state after the observed history is
//! cached, so a rollout starts from `s_0` and costs `K` head evaluations, `K` plant steps and
//! `K − 1` LSTM updates.
//!
//! Two tape modes give bit-identical gradients: *full* keeps the LSTM gate activations of every
//! step in a [`GateTape`]; *recompute* keeps only the states (in the [`Tape`]) and recomputes
//! the gates during the backward pass — for the paper's NH = 128, T = 55 the whole tape is
//! ≈ 59.6 KB. A [`Tape`] with checkpoints keeps the LSTM states of one segment only and
//! recomputes the others from their first state (the same bits again, for one more LSTM step
//! per backward step): the NH = 32 firmware's tape is 6.1 KB instead of 16.6 KB. In between, a
//! [`GateTape`] of the last `W < T` steps beside a checkpointed tape spares the gate
//! evaluations of those steps, and rebuilds their states without products: the NH = 128
//! firmware's 91 KB recompute 17 of 54 gate evaluations per backward pass. The LSTM inputs and
//! the applied controls are not stored: the backward pass recomputes them from the states,
//! controls and disturbances with the forward pass's code.

use crate::dynamics::Dynamics;
use crate::footprint::{Abi, Shape, floats, mul, record};
use crate::nn::kernel::Lines;
use crate::nn::{Dense, DenseParams, Gates, LstmParams, LstmState, lstm_state_bytes};
use crate::policy::{HeadOut, Policy};
use core::fmt;

/// What a rollout needs to back-propagate: states, controls and LSTM states per step.
///
/// `T` is the largest number of steps, `N = T + 1` the number of states. LSTM state `i` is
/// `s_{i−1}`, the state that produced `u_{i−1}`; state 0 is the initial state when the rollout
/// started from it.
///
/// The LSTM states are kept in segments of `L`: by default (`S = 0`, `L = N`) one segment holds
/// them all. With `S ≥ 1` checkpoints (`S · L ≥ N`) only the first state of each segment and
/// the states of one segment are kept — `(S + L) · 8 · NH` bytes instead of `8 · NH · N` — and
/// the backward pass recomputes each earlier segment from its checkpoint with the same LSTM
/// code, so the gradients are bit-identical, for one more LSTM evaluation per step. For
/// NH = 32, T = 55: `S = 7`, `L = 8` keep 3.8 KB instead of 14.3 KB.
#[derive(Clone, Debug)]
pub struct Tape<
    const NX: usize,
    const NU: usize,
    const NH: usize,
    const T: usize,
    const N: usize,
    const S: usize = 0,
    const L: usize = N,
> {
    steps: usize,
    prefix: bool,
    /// Predicted states `x̂_0 ..= x̂_K`.
    pub x: [[f32; NX]; N],
    /// Head outputs (commanded controls and their tanh).
    pub head: [HeadOut<NU>; T],
    /// Disturbances applied at each step.
    pub w: [[f32; NU]; T],
    /// `ckpt[j]`: the first recorded LSTM state of segment `j` (states `j·L ..`).
    ckpt: [LstmState<NH>; S],
    /// The LSTM states of segment `held`: state `i` at `seg[i % L]`.
    seg: [LstmState<NH>; L],
    /// The segment `seg` holds.
    held: usize,
}

impl<
    const NX: usize,
    const NU: usize,
    const NH: usize,
    const T: usize,
    const N: usize,
    const S: usize,
    const L: usize,
> Tape<NX, NU, NH, T, N, S, L>
{
    const SHAPE_OK: () = assert!(
        N == T + 1 && T > 0 && L > 0 && ((S == 0 && L >= N) || (S > 0 && S * L >= N)),
        "Tape: need T > 0, N = T + 1, and L >= N without checkpoints or S * L >= N with them"
    );

    /// An empty tape (usable in a `static`).
    pub const fn new() -> Self {
        let () = Self::SHAPE_OK;
        Tape {
            steps: 0,
            prefix: false,
            x: [[0.0; NX]; N],
            head: [HeadOut {
                u: [0.0; NU],
                th: [0.0; NU],
            }; T],
            w: [[0.0; NU]; T],
            ckpt: [LstmState::zeros(); S],
            seg: [LstmState::zeros(); L],
            held: 0,
        }
    }

    /// The first recorded LSTM state: 0 after [`Start::Initial`], 1 after [`Start::Cached`].
    fn first(&self) -> usize {
        if self.prefix { 0 } else { 1 }
    }

    /// Records LSTM state `i` (in increasing order within a rollout).
    fn record(&mut self, i: usize, s: &LstmState<NH>) {
        let j = i / L;
        if let Some(slot) = self.seg.get_mut(i % L) {
            *slot = *s;
        }
        if (i.is_multiple_of(L) || i == self.first())
            && let Some(c) = self.ckpt.get_mut(j)
        {
            *c = *s;
        }
        self.held = j;
    }

    /// LSTM state `i` if its segment is held.
    fn state(&self, i: usize) -> Option<&LstmState<NH>> {
        if i / L == self.held && i <= self.steps {
            self.seg.get(i % L)
        } else {
            None
        }
    }

    /// LSTM state `i` if its segment is held or it is a checkpoint (the first state of the
    /// segment after the held one, during the backward pass).
    fn state_ref(&self, i: usize) -> Option<&LstmState<NH>> {
        self.state(i).or_else(|| {
            if i.is_multiple_of(L) && i >= self.first() && i <= self.steps {
                self.ckpt.get(i / L)
            } else {
                None
            }
        })
    }

    /// Number of recorded steps `K`.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// The predicted states `x̂_0 ..= x̂_K`.
    pub fn states(&self) -> &[[f32; NX]] {
        &self.x[..self.steps + 1]
    }

    /// The commanded control of step `k`.
    pub fn control(&self, k: usize) -> Option<[f32; NU]> {
        (k < self.steps).then(|| self.head[k].u)
    }

    /// The LSTM state `s_k` that produced `u_k`, while its segment is held (always, after the
    /// forward pass, for a tape without checkpoints).
    pub fn lstm_state(&self, k: usize) -> Option<LstmState<NH>> {
        if k < self.steps {
            self.state(k + 1).copied()
        } else {
            None
        }
    }
}

impl<
    const NX: usize,
    const NU: usize,
    const NH: usize,
    const T: usize,
    const N: usize,
    const S: usize,
    const L: usize,
> Default for Tape<NX, NU, NH, T, N, S, L>
{
    fn default() -> Self {
        Self::new()
    }
}

/// `size_of::<Tape<NX, NU, NH, T, N, S, L>>()` for `shape`'s `nx, nu, nh, t, n, s, l`.
pub const fn tape_bytes(abi: Abi, shape: &Shape) -> usize {
    let p = abi.usize_bytes;
    let lstm = lstm_state_bytes(shape.nh);
    record(
        &[
            p,
            1,
            floats(mul(shape.nx, shape.n)),
            floats(mul(mul(2, shape.nu), shape.t)),
            floats(mul(shape.nu, shape.t)),
            mul(lstm, shape.s),
            mul(lstm, shape.l),
            p,
        ],
        p,
    )
}

/// `size_of::<GateTape<NH, W>>()` for `shape`'s `nh, w`.
pub const fn gate_tape_bytes(abi: Abi, shape: &Shape) -> usize {
    let p = abi.usize_bytes;
    record(
        &[floats(mul(mul(4, shape.nh), shape.w)), mul(p, shape.w)],
        p,
    )
}

/// Gate activations of the last `W` LSTM steps, for the full tape mode (`16 · NH · W` bytes
/// and a tag per step).
///
/// Step `k`'s gates live in slot `k % W`, tagged with `k`. With `W = T` every step of a
/// rollout stays (the full tape: the backward pass recomputes no gate). With `W < T` the
/// forward pass leaves the gates of the last `W` steps. Beside a [`Tape`] with checkpoints,
/// the backward pass rebuilds a segment's LSTM states from the gates the window holds with
/// the cell update alone (no products), and recomputes the other steps' gates into the window
/// as it goes, so only the steps before the window cost a gate evaluation: for NH = 128,
/// T = 55, segments of 8 and 37 gate steps recompute 17 of 54 gate evaluations, in 91 KB
/// (every state and no gates: all 54, in 56 KB). A step whose gates are not there is
/// recomputed; every choice gives the same bits.
#[derive(Clone, Debug)]
pub struct GateTape<const NH: usize, const W: usize> {
    gates: [Gates<NH>; W],
    /// `tag[s]`: one more than the step whose gates slot `s` holds (0: none, so that an empty
    /// tape is all zero bytes and a `static` of it lands in `.bss`).
    tag: [usize; W],
}

impl<const NH: usize, const W: usize> GateTape<NH, W> {
    /// An empty tape (usable in a `static`).
    pub const fn new() -> Self {
        GateTape {
            gates: [[[0.0; NH]; 4]; W],
            tag: [0; W],
        }
    }

    /// The post-activation gates of the LSTM step that produced `s_k`, if the tape holds them.
    pub fn get(&self, k: usize) -> Option<&Gates<NH>> {
        let s = k.checked_rem(W)?;
        match self.tag.get(s) {
            Some(&t) if t != 0 && t == k.wrapping_add(1) => self.gates.get(s),
            _ => None,
        }
    }

    /// The slot for step `k`'s gates, tagged with `k` (`None` for `W = 0`).
    fn slot(&mut self, k: usize) -> Option<&mut Gates<NH>> {
        let s = k.checked_rem(W)?;
        let (t, g) = (self.tag.get_mut(s)?, self.gates.get_mut(s)?);
        *t = k.wrapping_add(1);
        Some(g)
    }

    /// Forgets every step.
    fn clear(&mut self) {
        self.tag = [0; W];
    }
}

impl<const NH: usize, const W: usize> Default for GateTape<NH, W> {
    fn default() -> Self {
        Self::new()
    }
}

/// Where a rollout starts.
#[derive(Clone, Copy, Debug)]
pub enum Start<'s, const NX: usize, const NH: usize> {
    /// Online: `state` is the LSTM state after consuming the real state `x`.
    Cached {
        /// The current real state.
        x: [f32; NX],
        /// The cached LSTM state after consuming `x`.
        state: &'s LstmState<NH>,
    },
    /// From the encoder's initial state, before the LSTM consumed `x` (training, and the first
    /// real step); the tape then records the LSTM step that consumes `x`.
    Initial {
        /// The initial real state.
        x: [f32; NX],
        /// `(h0, c0)` from the init nets.
        init: &'s LstmState<NH>,
    },
}

/// Teacher forcing: step `k` starts from `states[k]` instead of the predicted state when
/// `forced[k]` is true.
#[derive(Clone, Copy, Debug)]
pub struct Teacher<'t, const NX: usize> {
    /// Demonstration states, one per step (at least as many as the rollout's steps).
    pub states: &'t [[f32; NX]],
    /// Which steps are forced.
    pub forced: &'t [bool],
}

impl<const NX: usize> Teacher<'_, NX> {
    fn source(&self, k: usize) -> Option<&[f32; NX]> {
        match self.forced.get(k) {
            Some(true) => self.states.get(k),
            _ => None,
        }
    }
}

/// Why a rollout could not run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum RolloutError {
    /// More steps than the tape holds, or fewer teacher states than steps.
    TooManySteps,
    /// Seed or output buffers whose lengths do not match the tape.
    LengthMismatch,
}

impl fmt::Display for RolloutError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            RolloutError::TooManySteps => "more rollout steps than the tape holds",
            RolloutError::LengthMismatch => "buffer lengths do not match the rollout",
        })
    }
}

impl core::error::Error for RolloutError {}

/// Where the backward pass accumulates parameter gradients (each optional).
pub struct Grads<'g, const NX: usize, const NU: usize, const NH: usize> {
    /// Head gradient.
    pub head: Option<&'g mut DenseParams<NH, NU>>,
    /// LSTM gradient (training only).
    pub lstm: Option<&'g mut LstmParams<NX, NH>>,
}

impl<const NX: usize, const NU: usize, const NH: usize> Grads<'_, NX, NU, NH> {
    /// No parameter gradients (state adjoints only).
    pub fn none() -> Self {
        Grads {
            head: None,
            lstm: None,
        }
    }
}

/// A policy in closed loop with a plant.
#[derive(Clone, Copy, Debug)]
pub struct Rollout<'a, 'w, D, const NX: usize, const NU: usize, const NH: usize> {
    /// The policy (LSTM, standardisation, control box).
    pub policy: &'a Policy<'w, NX, NU, NH>,
    /// The plant.
    pub dynamics: &'a D,
}

impl<D: Dynamics<NX, NU>, const NX: usize, const NU: usize, const NH: usize>
    Rollout<'_, '_, D, NX, NU, NH>
{
    /// Unrolls `w.len()` steps from `start` under disturbances `w` with head `head`, recording
    /// the tape (and the gates, in full mode).
    pub fn forward<
        const T: usize,
        const N: usize,
        const S: usize,
        const L: usize,
        const W: usize,
    >(
        &self,
        head: Dense<'_, NH, NU>,
        start: Start<'_, NX, NH>,
        w: &[[f32; NU]],
        teacher: Option<&Teacher<'_, NX>>,
        tape: &mut Tape<NX, NU, NH, T, N, S, L>,
        mut gates: Option<&mut GateTape<NH, W>>,
    ) -> Result<(), RolloutError> {
        let steps = w.len();
        if steps > T || teacher.is_some_and(|t| t.states.len() < steps) {
            return Err(RolloutError::TooManySteps);
        }
        let lstm = self.policy.lstm;
        let mut scratch: Gates<NH> = [[0.0; NH]; 4];
        let (x0, prefix, mut cur) = match start {
            Start::Cached { x, state } => (x, false, *state),
            Start::Initial { x, init } => (x, true, *init),
        };
        tape.steps = steps;
        tape.prefix = prefix;
        tape.record(tape.first(), &cur);
        tape.x[0] = x0;
        if let Some(gt) = gates.as_deref_mut() {
            gt.clear();
        }
        for k in 0..steps {
            let src = *teacher.and_then(|t| t.source(k)).unwrap_or(&tape.x[k]);
            if k > 0 || prefix {
                let xin = self.policy.input.apply(&src);
                let g = match gates.as_deref_mut().and_then(|gt| gt.slot(k)) {
                    Some(g) => g,
                    None => &mut scratch,
                };
                let mut next = LstmState::zeros();
                lstm.step(&xin, &cur, &mut next, g);
                tape.record(k + 1, &next);
                cur = next;
            }
            let out = self.policy.control(head, &cur.h);
            let ua = self.dynamics.actuate(&out.u, &w[k]);
            tape.head[k] = out;
            tape.w[k] = w[k];
            tape.x[k + 1] = self.dynamics.step(&src, &ua);
        }
        Ok(())
    }

    /// [`Rollout::forward`] of `B` rollouts from one start in lock step, one per disturbance
    /// sequence `w[b]` (all of one length) onto `tapes[b]` (and `gates[b]`, in full mode): each
    /// step evaluates the `B` LSTM steps in one pass over the weights
    /// ([`crate::nn::Lstm::gates_many`]). Every tape gets the bits [`Rollout::forward`] gives
    /// it.
    pub fn forward_many<
        const T: usize,
        const N: usize,
        const S: usize,
        const L: usize,
        const W: usize,
        const B: usize,
    >(
        &self,
        head: Dense<'_, NH, NU>,
        start: Start<'_, NX, NH>,
        w: [&[[f32; NU]]; B],
        mut tapes: [&mut Tape<NX, NU, NH, T, N, S, L>; B],
        mut gates: Option<[&mut GateTape<NH, W>; B]>,
    ) -> Result<(), RolloutError> {
        let steps = w.first().map_or(0, |w| w.len());
        if w.iter().any(|w| w.len() != steps) {
            return Err(RolloutError::LengthMismatch);
        }
        if steps > T {
            return Err(RolloutError::TooManySteps);
        }
        let lstm = self.policy.lstm;
        let mut scratch = Lines::<[Gates<NH>; B]>([[[0.0; NH]; 4]; B]);
        let scratch = &mut scratch.0;
        let (x0, prefix, init) = match start {
            Start::Cached { x, state } => (x, false, *state),
            Start::Initial { x, init } => (x, true, *init),
        };
        let mut cur = [init; B];
        for (tape, c) in tapes.iter_mut().zip(&cur) {
            tape.steps = steps;
            tape.prefix = prefix;
            tape.record(tape.first(), c);
            tape.x[0] = x0;
        }
        for gt in gates.iter_mut().flatten() {
            gt.clear();
        }
        for k in 0..steps {
            if k > 0 || prefix {
                let xin: [[f32; NX]; B] =
                    core::array::from_fn(|b| self.policy.input.apply(&tapes[b].x[k]));
                let mut next = [LstmState::<NH>::zeros(); B];
                {
                    let mut g: [&mut Gates<NH>; B] = scratch.each_mut();
                    for (slot, gt) in g.iter_mut().zip(gates.iter_mut().flatten()) {
                        if let Some(s) = gt.slot(k) {
                            *slot = s;
                        }
                    }
                    lstm.step_many(&xin.each_ref(), &cur.each_ref(), &mut next, &mut g);
                }
                for (tape, n) in tapes.iter_mut().zip(&next) {
                    tape.record(k + 1, n);
                }
                cur = next;
            }
            for ((tape, c), wb) in tapes.iter_mut().zip(&cur).zip(&w) {
                let out = self.policy.control(head, &c.h);
                let ua = self.dynamics.actuate(&out.u, &wb[k]);
                tape.head[k] = out;
                tape.w[k] = wb[k];
                tape.x[k + 1] = self.dynamics.step(&tape.x[k], &ua);
            }
        }
        Ok(())
    }

    /// Reverse mode through a recorded rollout.
    ///
    /// `gx[k]` holds on entry the adjoint of `x̂_k` from the loss (k = 0..=K; `gx[0]` is
    /// ignored) and on return the total adjoints (`gx[0]`: of the start state `x`); `gu[k]`
    /// (optional) is a loss adjoint on the commanded control `u_k`. Parameter gradients are
    /// accumulated into `grads`. Returns the adjoint of the initial LSTM state for a rollout
    /// started with [`Start::Initial`] (zero otherwise). `gates` must be the gate tape of the
    /// forward pass (full mode, or a window of it), `None` in recompute mode: gates it does not
    /// hold are recomputed, and the gradients are bit-identical either way.
    ///
    /// A tape with checkpoints is left holding its first segment (recomputed on the way back,
    /// its gates into the window of `gates`).
    pub fn backward<
        const T: usize,
        const N: usize,
        const S: usize,
        const L: usize,
        const W: usize,
    >(
        &self,
        head: Dense<'_, NH, NU>,
        tape: &mut Tape<NX, NU, NH, T, N, S, L>,
        mut gates: Option<&mut GateTape<NH, W>>,
        teacher: Option<&Teacher<'_, NX>>,
        gx: &mut [[f32; NX]],
        gu: Option<&[[f32; NU]]>,
        mut grads: Grads<'_, NX, NU, NH>,
    ) -> Result<LstmState<NH>, RolloutError> {
        let steps = tape.steps;
        if gx.len() != steps + 1 || gu.is_some_and(|g| g.len() < steps) {
            return Err(RolloutError::LengthMismatch);
        }
        gx[0] = [0.0; NX];
        let lstm = self.policy.lstm;
        let mut d = LstmState::<NH>::zeros();
        let mut dz: Gates<NH> = [[0.0; NH]; 4];
        let mut regates: Gates<NH> = [[0.0; NH]; 4];
        for k in (0..steps).rev() {
            let lstm_step = k > 0 || tape.prefix;
            // Hold the segment of s_{k−1} (state k), or of s_k when no LSTM step produced it;
            // state k + 1 is then held too, or is the next segment's checkpoint.
            self.hold(
                tape,
                gates.as_deref_mut(),
                teacher,
                if lstm_step { k } else { k + 1 },
                &mut regates,
            );
            let tape = &*tape;
            let Some(cur) = tape.state_ref(k + 1) else {
                return Err(RolloutError::LengthMismatch);
            };
            let forced = teacher.and_then(|t| t.source(k));
            let src = *forced.unwrap_or(&tape.x[k]);
            // Plant: x̂_{k+1} = f(src_k, ua_k); `ua_k` and the LSTM input are recomputed, not
            // stored (the same code as the forward pass: the same bits).
            let ua = self.dynamics.actuate(&tape.head[k].u, &tape.w[k]);
            let (dsrc, dua) = self.dynamics.step_vjp(&src, &ua, &gx[k + 1]);
            let mut du = self.dynamics.actuate_vjp(&tape.head[k].u, &tape.w[k], &dua);
            if let Some(gu) = gu {
                for i in 0..NU {
                    du[i] += gu[k][i];
                }
            }
            // Head: u_k from h_k; adds into d.h, the adjoint of s_k.
            self.policy.control_vjp(
                head,
                &cur.h,
                &tape.head[k],
                &du,
                &mut d.h,
                grads.head.as_deref_mut(),
            );
            let mut dsrc_total = dsrc;
            // LSTM step that produced s_k from s_{k-1} with input std(src_k).
            if lstm_step {
                let Some(prev) = tape.state_ref(k) else {
                    return Err(RolloutError::LengthMismatch);
                };
                let xin = self.policy.input.apply(&src);
                let g = match gates.as_deref().and_then(|gt| gt.get(k)) {
                    Some(g) => g,
                    None => {
                        lstm.gates(&xin, &prev.h, &mut regates);
                        &regates
                    }
                };
                let mut dxin = [0.0; NX];
                lstm.vjp(
                    &xin,
                    prev,
                    g,
                    &cur.c,
                    &mut d,
                    Some(&mut dxin),
                    grads.lstm.as_deref_mut(),
                    &mut dz,
                );
                self.policy.input.vjp_acc(&dxin, &mut dsrc_total);
            } else {
                // s_0 was given (cached): nothing flows further back.
                d = LstmState::zeros();
            }
            if forced.is_none() {
                for i in 0..NX {
                    gx[k][i] += dsrc_total[i];
                }
            }
        }
        Ok(if tape.prefix { d } else { LstmState::zeros() })
    }
    /// [`Rollout::backward`] of `B` rollouts in lock step, in full mode (`gates[b]`: the gate
    /// tape of `tapes[b]`'s forward pass; gates it lacks are recomputed), without checkpoints,
    /// a teacher or control adjoints: each step's
    /// transposed products take the LSTM weights once for all `B` ([`crate::nn::Lstm::vjp_many`]).
    /// Head gradients are not accumulated here: `du[b][k]` receives the adjoint of the commanded
    /// control `u_k` that [`Policy::control_vjp`] takes, so a caller can add the head terms in
    /// the order it needs. Every `gx[b]` gets the bits [`Rollout::backward`] gives it.
    pub fn backward_many<
        const T: usize,
        const N: usize,
        const S: usize,
        const L: usize,
        const W: usize,
        const B: usize,
    >(
        &self,
        head: Dense<'_, NH, NU>,
        mut tapes: [&mut Tape<NX, NU, NH, T, N, S, L>; B],
        gates: [&GateTape<NH, W>; B],
        mut gx: [&mut [[f32; NX]]; B],
        du: [&mut [[f32; NU]]; B],
    ) -> Result<(), RolloutError> {
        let steps = tapes.first().map_or(0, |t| t.steps);
        let prefix = tapes.first().is_some_and(|t| t.prefix);
        if tapes.iter().any(|t| t.steps != steps || t.prefix != prefix)
            || gx.iter().any(|g| g.len() != steps + 1)
            || du.iter().any(|d| d.len() < steps)
        {
            return Err(RolloutError::LengthMismatch);
        }
        for g in gx.iter_mut() {
            g[0] = [0.0; NX];
        }
        let lstm = self.policy.lstm;
        let mut d = Lines([LstmState::<NH>::zeros(); B]);
        let d = &mut d.0;
        let mut dz = Lines::<[Gates<NH>; B]>([[[0.0; NH]; 4]; B]);
        let dz = &mut dz.0;
        let mut regates: Gates<NH> = [[0.0; NH]; 4];
        let mut own = Lines::<[Gates<NH>; B]>([[[0.0; NH]; 4]; B]);
        let own = &mut own.0;
        for k in (0..steps).rev() {
            let lstm_step = k > 0 || prefix;
            for tape in tapes.iter_mut() {
                self.hold(
                    tape,
                    None::<&mut GateTape<NH, W>>,
                    None,
                    if lstm_step { k } else { k + 1 },
                    &mut regates,
                );
            }
            let view: [&Tape<NX, NU, NH, T, N, S, L>; B] = tapes.each_ref().map(|t| &**t);
            let mut dsrc_total = [[0.0f32; NX]; B];
            for b in 0..B {
                let tape = view[b];
                let Some(cur) = tape.state_ref(k + 1) else {
                    return Err(RolloutError::LengthMismatch);
                };
                let src = tape.x[k];
                let ua = self.dynamics.actuate(&tape.head[k].u, &tape.w[k]);
                let (dsrc, dua) = self.dynamics.step_vjp(&src, &ua, &gx[b][k + 1]);
                let dub = self.dynamics.actuate_vjp(&tape.head[k].u, &tape.w[k], &dua);
                du[b][k] = dub;
                self.policy
                    .control_vjp(head, &cur.h, &tape.head[k], &dub, &mut d[b].h, None);
                dsrc_total[b] = dsrc;
            }
            if lstm_step {
                let zero = LstmState::<NH>::zeros();
                let (mut prev, mut cur_c) = ([&zero; B], [&zero.c; B]);
                for b in 0..B {
                    let (Some(p), Some(c)) = (view[b].state_ref(k), view[b].state_ref(k + 1))
                    else {
                        return Err(RolloutError::LengthMismatch);
                    };
                    prev[b] = p;
                    cur_c[b] = &c.c;
                }
                // Each sample's gates from its tape, or recomputed into its own buffer.
                let mut b = 0;
                let g: [&Gates<NH>; B] = own.each_mut().map(|buf| {
                    let gb = match gates[b].get(k) {
                        Some(g) => g,
                        None => {
                            let xin = self.policy.input.apply(&view[b].x[k]);
                            lstm.gates(&xin, &prev[b].h, buf);
                            &*buf
                        }
                    };
                    b += 1;
                    gb
                });
                let mut dxin = [[0.0f32; NX]; B];
                lstm.vjp_many(
                    &prev,
                    &g,
                    &cur_c,
                    &mut d.each_mut(),
                    &mut dxin.each_mut(),
                    &mut dz.each_mut(),
                );
                for b in 0..B {
                    self.policy.input.vjp_acc(&dxin[b], &mut dsrc_total[b]);
                }
            } else {
                *d = [LstmState::zeros(); B];
            }
            for b in 0..B {
                for i in 0..NX {
                    gx[b][k][i] += dsrc_total[b][i];
                }
            }
        }
        Ok(())
    }

    /// The head-gradient terms of a backward pass through `tape` whose control adjoints
    /// [`Rollout::backward_many`] recorded in `du`, added into `grad` in the order
    /// [`Rollout::backward`] adds them (so the sum over rollouts keeps its bits). The tape must
    /// hold every LSTM state (no checkpoints).
    pub fn head_grad<const T: usize, const N: usize, const S: usize, const L: usize>(
        &self,
        head: Dense<'_, NH, NU>,
        tape: &Tape<NX, NU, NH, T, N, S, L>,
        du: &[[f32; NU]],
        grad: &mut DenseParams<NH, NU>,
    ) -> Result<(), RolloutError> {
        if du.len() < tape.steps {
            return Err(RolloutError::LengthMismatch);
        }
        for k in (0..tape.steps).rev() {
            let Some(cur) = tape.state_ref(k + 1) else {
                return Err(RolloutError::LengthMismatch);
            };
            self.policy
                .control_grad(head, &cur.h, &tape.head[k], &du[k], grad);
        }
        Ok(())
    }

    /// Makes the tape hold the segment of LSTM state `i`, recomputing it from its checkpoint
    /// when needed (the same `Lstm::step` as the forward pass: the same bits; the gates go to
    /// `gates`' window, or to `scratch`).
    fn hold<const T: usize, const N: usize, const S: usize, const L: usize, const W: usize>(
        &self,
        tape: &mut Tape<NX, NU, NH, T, N, S, L>,
        mut gates: Option<&mut GateTape<NH, W>>,
        teacher: Option<&Teacher<'_, NX>>,
        i: usize,
        scratch: &mut Gates<NH>,
    ) {
        let j = i / L;
        if j == tape.held {
            return;
        }
        let first = (j * L).max(tape.first());
        let last = (j * L + L - 1).min(tape.steps);
        let Some(c) = tape.ckpt.get(j) else {
            return;
        };
        let mut prev = *c;
        tape.held = j;
        for n in first..=last {
            let Some(slot) = tape.seg.get_mut(n % L) else {
                break;
            };
            if n > first {
                let lstm = &self.policy.lstm;
                if let Some(g) = gates.as_deref().and_then(|gt| gt.get(n - 1)) {
                    // The gates are there: the cell update alone gives the state.
                    lstm.step_with_gates(g, &prev, slot);
                } else {
                    let src = teacher
                        .and_then(|t| t.source(n - 1))
                        .unwrap_or(&tape.x[n - 1]);
                    let xin = self.policy.input.apply(src);
                    let g = match gates.as_deref_mut().and_then(|gt| gt.slot(n - 1)) {
                        Some(g) => g,
                        None => &mut *scratch,
                    };
                    lstm.step(&xin, &prev, slot, g);
                }
                prev = *slot;
            } else {
                *slot = prev;
            }
        }
    }
}
