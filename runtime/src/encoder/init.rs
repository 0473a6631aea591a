//! The initial-state networks: `(h0, c0)` from `[code, standardised x0]` through two MLPs
//! `Linear(NE+NX → NH), Tanh, Linear(NH → NH), Tanh, Linear(NH → NH)` (no final activation).

use crate::nn::act::{tanh_in_place, tanh_vjp_in_place};
use crate::nn::kernel::add_assign;
use crate::nn::{
    ConcatDense, ConcatDenseParams, Dense, DenseParams, LstmState, impl_param_set_composite,
};

/// One read-only init MLP over `[code (NE), x0 (NX)]`, output `NH`.
#[derive(Clone, Copy, Debug)]
pub struct InitNet<'a, const NE: usize, const NX: usize, const NH: usize> {
    /// First layer over the concatenation (code columns first, as in PyTorch), then tanh.
    pub l0: ConcatDense<'a, NE, NX, NH>,
    /// Second layer, then tanh.
    pub l1: Dense<'a, NH, NH>,
    /// Output layer (linear).
    pub l2: Dense<'a, NH, NH>,
}

/// Hidden activations of an [`InitNet`] forward, needed by its VJP.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InitNetTape<const NH: usize> {
    /// After the first layer and tanh.
    pub a0: [f32; NH],
    /// After the second layer and tanh.
    pub a1: [f32; NH],
}

impl<const NH: usize> InitNetTape<NH> {
    /// All zeros.
    pub const fn zeros() -> Self {
        InitNetTape {
            a0: [0.0; NH],
            a1: [0.0; NH],
        }
    }
}

impl<const NE: usize, const NX: usize, const NH: usize> InitNet<'_, NE, NX, NH> {
    /// `out = net([code, x0])`, keeping the hidden activations in `tape`.
    pub fn forward(
        &self,
        code: &[f32; NE],
        x0: &[f32; NX],
        tape: &mut InitNetTape<NH>,
        out: &mut [f32; NH],
    ) {
        self.l0.forward(code, x0, &mut tape.a0);
        tanh_in_place(&mut tape.a0);
        self.l1.forward(&tape.a0, &mut tape.a1);
        tanh_in_place(&mut tape.a1);
        self.l2.forward(&tape.a1, out);
    }

    /// Reverse mode from the output adjoint `dout`: overwrites `dcode` / `dx0` (if asked) and
    /// accumulates parameter gradients into `grad` (if given).
    pub fn vjp(
        &self,
        code: &[f32; NE],
        x0: &[f32; NX],
        tape: &InitNetTape<NH>,
        dout: &[f32; NH],
        dcode: Option<&mut [f32; NE]>,
        dx0: Option<&mut [f32; NX]>,
        grad: Option<&mut InitNetParams<NE, NX, NH>>,
    ) {
        let (g0, g1, g2) = match grad {
            Some(g) => (Some(&mut g.l0), Some(&mut g.l1), Some(&mut g.l2)),
            None => (None, None, None),
        };
        let mut d1 = [0.0; NH];
        self.l2.vjp(&tape.a1, dout, Some(&mut d1), g2);
        tanh_vjp_in_place(&tape.a1, &mut d1);
        let mut d0 = [0.0; NH];
        self.l1.vjp(&tape.a0, &d1, Some(&mut d0), g1);
        tanh_vjp_in_place(&tape.a0, &mut d0);
        self.l0.vjp(code, x0, &d0, dcode, dx0, g0);
    }
}

/// Owned parameters (or gradient accumulator) of an [`InitNet`].
#[derive(Clone, Debug, PartialEq)]
pub struct InitNetParams<const NE: usize, const NX: usize, const NH: usize> {
    /// First layer.
    pub l0: ConcatDenseParams<NE, NX, NH>,
    /// Second layer.
    pub l1: DenseParams<NH, NH>,
    /// Output layer.
    pub l2: DenseParams<NH, NH>,
}

impl<const NE: usize, const NX: usize, const NH: usize> InitNetParams<NE, NX, NH> {
    /// All zeros (usable in a `static`).
    pub const fn zeros() -> Self {
        InitNetParams {
            l0: ConcatDenseParams::zeros(),
            l1: DenseParams::zeros(),
            l2: DenseParams::zeros(),
        }
    }

    /// A read-only view for the forward/VJP.
    pub fn view(&self) -> InitNet<'_, NE, NX, NH> {
        InitNet {
            l0: self.l0.view(),
            l1: self.l1.view(),
            l2: self.l2.view(),
        }
    }
}

impl_param_set_composite!(
    impl[const NE: usize, const NX: usize, const NH: usize] InitNetParams<NE, NX, NH> {
        l0: ConcatDenseParams<NE, NX, NH>,
        l1: DenseParams<NH, NH>,
        l2: DenseParams<NH, NH>,
    }
);

/// The pair of init nets giving the LSTM's initial state: `h0 = h([code, x0])`,
/// `c0 = c([code, x0])` (the paper's `initialize_rnn_h` / `initialize_rnn_c`).
#[derive(Clone, Copy, Debug)]
pub struct InitState<'a, const NE: usize, const NX: usize, const NH: usize> {
    /// Net for `h0`.
    pub h: InitNet<'a, NE, NX, NH>,
    /// Net for `c0`.
    pub c: InitNet<'a, NE, NX, NH>,
}

/// Tapes of both nets of an [`InitState`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InitStateTape<const NH: usize> {
    /// Tape of the `h0` net.
    pub h: InitNetTape<NH>,
    /// Tape of the `c0` net.
    pub c: InitNetTape<NH>,
}

/// `size_of::<InitStateTape<nh>>()`.
pub const fn init_state_tape_bytes(nh: usize) -> usize {
    crate::footprint::floats(crate::footprint::mul(4, nh))
}

impl<const NH: usize> InitStateTape<NH> {
    /// All zeros.
    pub const fn zeros() -> Self {
        InitStateTape {
            h: InitNetTape::zeros(),
            c: InitNetTape::zeros(),
        }
    }
}

impl<const NE: usize, const NX: usize, const NH: usize> InitState<'_, NE, NX, NH> {
    /// The initial LSTM state for environment code `code` and standardised state `x0`.
    pub fn forward(
        &self,
        code: &[f32; NE],
        x0: &[f32; NX],
        tape: &mut InitStateTape<NH>,
        out: &mut LstmState<NH>,
    ) {
        self.h.forward(code, x0, &mut tape.h, &mut out.h);
        self.c.forward(code, x0, &mut tape.c, &mut out.c);
    }

    /// Reverse mode from the adjoint `d = (dh0, dc0)`: overwrites `dcode` / `dx0` (if asked)
    /// with the sum over both nets and accumulates parameter gradients into `grad`.
    pub fn vjp(
        &self,
        code: &[f32; NE],
        x0: &[f32; NX],
        tape: &InitStateTape<NH>,
        d: &LstmState<NH>,
        mut dcode: Option<&mut [f32; NE]>,
        mut dx0: Option<&mut [f32; NX]>,
        grad: Option<&mut InitStateParams<NE, NX, NH>>,
    ) {
        let (gh, gc) = match grad {
            Some(g) => (Some(&mut g.h), Some(&mut g.c)),
            None => (None, None),
        };
        self.h.vjp(
            code,
            x0,
            &tape.h,
            &d.h,
            dcode.as_deref_mut(),
            dx0.as_deref_mut(),
            gh,
        );
        let mut dcode_c = [0.0; NE];
        let mut dx0_c = [0.0; NX];
        let want_code = dcode.is_some();
        let want_x0 = dx0.is_some();
        self.c.vjp(
            code,
            x0,
            &tape.c,
            &d.c,
            want_code.then_some(&mut dcode_c),
            want_x0.then_some(&mut dx0_c),
            gc,
        );
        if let Some(dc) = dcode {
            add_assign(dc, &dcode_c);
        }
        if let Some(dx) = dx0 {
            add_assign(dx, &dx0_c);
        }
    }
}

/// Owned parameters (or gradient accumulator) of an [`InitState`].
#[derive(Clone, Debug, PartialEq)]
pub struct InitStateParams<const NE: usize, const NX: usize, const NH: usize> {
    /// Net for `h0`.
    pub h: InitNetParams<NE, NX, NH>,
    /// Net for `c0`.
    pub c: InitNetParams<NE, NX, NH>,
}

impl<const NE: usize, const NX: usize, const NH: usize> InitStateParams<NE, NX, NH> {
    /// All zeros (usable in a `static`).
    pub const fn zeros() -> Self {
        InitStateParams {
            h: InitNetParams::zeros(),
            c: InitNetParams::zeros(),
        }
    }

    /// A read-only view for the forward/VJP.
    pub fn view(&self) -> InitState<'_, NE, NX, NH> {
        InitState {
            h: self.h.view(),
            c: self.c.view(),
        }
    }
}

impl_param_set_composite!(
    impl[const NE: usize, const NX: usize, const NH: usize] InitStateParams<NE, NX, NH> {
        h: InitNetParams<NE, NX, NH>,
        c: InitNetParams<NE, NX, NH>,
    }
);
