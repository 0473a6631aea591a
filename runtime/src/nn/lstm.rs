//! The LSTM cell with PyTorch semantics (gate order i, f, g, o; separate `b_ih`, `b_hh`).
//!
//! ```text
//! z = b_ih + b_hh + W_ihᵀ x + W_hhᵀ h        (4·NH pre-activations, gates i, f, g, o)
//! i = σ(z_i)  f = σ(z_f)  g = tanh(z_g)  o = σ(z_o)
//! c' = f ⊙ c + i ⊙ g      h' = o ⊙ tanh(c')
//! ```
//!
//! For back-propagation through time a tape keeps, per step, the input `x`, the state before
//! the step and `c'`; the post-activation [`Gates`] are either stored too ("full" tape, from
//! [`Lstm::step`]) or recomputed from `(x, h)` with [`Lstm::gates`] ("recompute" tape). Both
//! give bit-identical gradients because the gates come from the same code.

mod pack;

pub use pack::{LstmPack, PackError, PackRow, pack_rows};

use super::ParamSet;
use super::act::{sigmoid, sigmoid_grad_from_output, tanh, tanh_grad_from_output};
use super::kernel::{
    LOCK_STEP, add_assign, add_to, gemv_acc, gemv_acc_many, gemv_t, gemv_t_many2,
    gemv_t_transposed, ger_acc,
};

/// Post-activation gate values (or, in the VJP, pre-activation adjoints) `[i, f, g, o]`.
pub type Gates<const NH: usize> = [[f32; NH]; 4];

/// Index of the input gate in [`Gates`].
pub const GATE_I: usize = 0;
/// Index of the forget gate in [`Gates`].
pub const GATE_F: usize = 1;
/// Index of the cell candidate in [`Gates`].
pub const GATE_G: usize = 2;
/// Index of the output gate in [`Gates`].
pub const GATE_O: usize = 3;

/// The recurrent state `(h, c)`; in a VJP, its adjoint `(dh, dc)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LstmState<const NH: usize> {
    /// Hidden state (the LSTM's output).
    pub h: [f32; NH],
    /// Cell state.
    pub c: [f32; NH],
}

impl<const NH: usize> LstmState<NH> {
    /// Both zero.
    pub const fn zeros() -> Self {
        LstmState {
            h: [0.0; NH],
            c: [0.0; NH],
        }
    }
}

/// `size_of::<LstmState<nh>>()`.
pub const fn lstm_state_bytes(nh: usize) -> usize {
    crate::footprint::floats(crate::footprint::mul(2, nh))
}

/// A read-only LSTM cell `NI → NH`.
///
/// Weights are input-major with the gate block as the inner dimensions:
/// `w_ih[k][gate][j] = weight_ih_l0[gate·NH + j][k]` in PyTorch terms; likewise `w_hh`, and
/// `b_ih[gate][j] = bias_ih_l0[gate·NH + j]`.
#[derive(Clone, Copy, Debug)]
pub struct Lstm<'a, const NI: usize, const NH: usize> {
    /// Input weights.
    pub w_ih: &'a [[[f32; NH]; 4]; NI],
    /// Recurrent weights.
    pub w_hh: &'a [[[f32; NH]; 4]; NH],
    /// Input bias.
    pub b_ih: &'a [[f32; NH]; 4],
    /// Recurrent bias.
    pub b_hh: &'a [[f32; NH]; 4],
    /// An output-major copy of `w_hh` for [`Lstm::vjp`], if attached
    /// ([`Lstm::with_recurrent_transpose`]).
    w_hh_t: Option<Transposed<'a, NH>>,
    /// A packed copy of both weight matrices for the forward products, if attached
    /// ([`Lstm::with_pack`]).
    pack: Option<pack::Packed<'a, NI, NH>>,
}

/// An attached [`RecurrentTranspose`], the `w_hh` it was checked against, and the product
/// that reads it. The product is reached through this pointer, set only by
/// [`Lstm::with_recurrent_transpose`], so an image that never attaches a copy links none of
/// its code (816 B of the NH = 32 firmware's flash).
#[derive(Clone, Copy, Debug)]
struct Transposed<'a, const NH: usize> {
    of: &'a [[[f32; NH]; 4]; NH],
    t: &'a RecurrentTranspose<NH>,
    product: fn(&mut [f32], &[f32], &[f32]),
}

/// `w_hh` output-major: `t[gate][j][k] = w_hh[k][gate][j]`. Given to an [`Lstm`], its
/// backward pass takes the recurrent product from it ([`super::kernel::gemv_t_transposed`]):
/// on the M4F an NH = 128 product takes 152 728 instructions against 180 164, the same bits,
/// for the price of the copy (256 KiB at NH = 128, e.g. in flash).
pub type RecurrentTranspose<const NH: usize> = [[[f32; NH]; NH]; 4];

/// Why [`Lstm::with_recurrent_transpose`] refused a copy.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum TransposeError {
    /// The bytes are not 4-byte aligned or not `4 · NH · NH · 4` long.
    Layout,
    /// `t[gate][j][k]` is not the bits of `w_hh[k][gate][j]`.
    Mismatch {
        /// Input index `k`.
        k: usize,
        /// Gate.
        gate: usize,
        /// Unit `j`.
        j: usize,
    },
}

impl core::fmt::Display for TransposeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            TransposeError::Layout => {
                f.write_str("transposed recurrent weights: wrong size or misaligned")
            }
            TransposeError::Mismatch { k, gate, j } => write!(
                f,
                "transposed recurrent weights differ from w_hh[{k}][{gate}][{j}]"
            ),
        }
    }
}

impl core::error::Error for TransposeError {}

impl<'a, const NI: usize, const NH: usize> Lstm<'a, NI, NH> {
    /// The cell over these weights (no transposed copy).
    pub const fn new(
        w_ih: &'a [[[f32; NH]; 4]; NI],
        w_hh: &'a [[[f32; NH]; 4]; NH],
        b_ih: &'a [[f32; NH]; 4],
        b_hh: &'a [[f32; NH]; 4],
    ) -> Self {
        Lstm {
            w_ih,
            w_hh,
            b_ih,
            b_hh,
            w_hh_t: None,
            pack: None,
        }
    }

    /// The cell with `t`, checked bit for bit to be `w_hh` transposed, for its backward
    /// pass's recurrent product (see [`RecurrentTranspose`]). Gradients keep their bits. The
    /// copy stays tied to this `w_hh`: if the field is later pointed at other weights, the
    /// backward pass goes back to reading `w_hh` itself.
    pub fn with_recurrent_transpose(
        self,
        t: &'a RecurrentTranspose<NH>,
    ) -> Result<Self, TransposeError> {
        for (k, row) in self.w_hh.iter().enumerate() {
            for (gate, (wg, tg)) in row.iter().zip(t).enumerate() {
                for (j, (&w, tj)) in wg.iter().zip(tg).enumerate() {
                    if w.to_bits() != tj[k].to_bits() {
                        return Err(TransposeError::Mismatch { k, gate, j });
                    }
                }
            }
        }
        Ok(Lstm {
            w_hh_t: Some(Transposed {
                of: self.w_hh,
                t,
                product: gemv_t_transposed,
            }),
            ..self
        })
    }

    /// [`Lstm::with_recurrent_transpose`] from the copy's bytes (native `f32`s, as a build
    /// script writes them for `include_bytes!`), viewed in place, so a copy in flash stays
    /// there.
    pub fn with_recurrent_transpose_bytes(self, bytes: &'a [u8]) -> Result<Self, TransposeError> {
        let t = bytemuck::try_from_bytes::<RecurrentTranspose<NH>>(bytes)
            .map_err(|_| TransposeError::Layout)?;
        self.with_recurrent_transpose(t)
    }

    /// Whether a transposed copy of the current `w_hh` is attached.
    pub fn has_recurrent_transpose(&self) -> bool {
        self.transposed().is_some()
    }

    /// The attached copy, if it is still of the current `w_hh`.
    #[inline]
    fn transposed(&self) -> Option<&Transposed<'a, NH>> {
        self.w_hh_t
            .as_ref()
            .filter(|tr| core::ptr::eq(tr.of, self.w_hh))
    }
}

impl<const NI: usize, const NH: usize> Lstm<'_, NI, NH> {
    /// The post-activation gates for input `x` and hidden state `h` (overwrites `gates`).
    ///
    /// Accumulation order of each pre-activation: `(b_ih + b_hh)`, then `x` in index order,
    /// then `h` in index order, whether the products read the weights or an attached packed
    /// copy ([`Lstm::with_pack`]).
    #[inline]
    pub fn gates(&self, x: &[f32; NI], h: &[f32; NH], gates: &mut Gates<NH>) {
        let z = gates.as_flattened_mut();
        add_to(z, self.b_ih.as_flattened(), self.b_hh.as_flattened());
        match self.packed() {
            Some(p) => (p.one)(&mut [z], p.rows, &[x], &[h]),
            None => {
                gemv_acc(z, self.w_ih.as_flattened().as_flattened(), x);
                gemv_acc(z, self.w_hh.as_flattened().as_flattened(), h);
            }
        }
        activate(gates);
    }

    /// [`Lstm::gates`] for `B` inputs and hidden states in one pass over the weights (the
    /// same bits for each as `B` calls of [`Lstm::gates`]). With a packed copy attached
    /// ([`Lstm::with_pack`]) the pass reads the copy when `B` is
    /// [`super::kernel::LOCK_STEP`], else the copy once per sample.
    #[inline]
    pub fn gates_many<const B: usize>(
        &self,
        x: &[&[f32; NI]; B],
        h: &[&[f32; NH]; B],
        gates: &mut [&mut Gates<NH>; B],
    ) {
        for g in gates.iter_mut() {
            add_to(
                g.as_flattened_mut(),
                self.b_ih.as_flattened(),
                self.b_hh.as_flattened(),
            );
        }
        let mut z = gates.each_mut().map(|g| g.as_flattened_mut());
        if let Some(p) = self.packed() {
            let group = (
                z.first_chunk_mut::<LOCK_STEP>(),
                x.first_chunk::<LOCK_STEP>(),
                h.first_chunk::<LOCK_STEP>(),
            );
            match group {
                (Some(zs), Some(xs), Some(hs)) if B == LOCK_STEP => {
                    (p.many)(zs, p.rows, xs, hs);
                }
                _ => {
                    for ((zb, xb), hb) in z.iter_mut().zip(x).zip(h) {
                        (p.one)(&mut [&mut **zb], p.rows, &[*xb], &[*hb]);
                    }
                }
            }
            for g in gates.iter_mut() {
                activate(g);
            }
            return;
        }
        gemv_acc_many(
            &mut z,
            self.w_ih.as_flattened().as_flattened(),
            &x.map(|v| v.as_slice()),
        );
        gemv_acc_many(
            &mut z,
            self.w_hh.as_flattened().as_flattened(),
            &h.map(|v| v.as_slice()),
        );
        for g in gates.iter_mut() {
            activate(g);
        }
    }

    /// The step from `s` whose post-activation gates are `gates` (as [`Lstm::step`] left
    /// them) without the products: the cell update alone, the same bits as that step's `out`.
    #[inline]
    pub fn step_with_gates(&self, gates: &Gates<NH>, s: &LstmState<NH>, out: &mut LstmState<NH>) {
        cell(gates, &s.c, &mut out.h, &mut out.c);
    }

    /// One step `(x, s) → out`, storing the post-activation gates in `gates` (keep them for a
    /// full tape, or pass a scratch and recompute them later with [`Lstm::gates`]).
    #[inline]
    pub fn step(
        &self,
        x: &[f32; NI],
        s: &LstmState<NH>,
        out: &mut LstmState<NH>,
        gates: &mut Gates<NH>,
    ) {
        self.gates(x, &s.h, gates);
        cell(gates, &s.c, &mut out.h, &mut out.c);
    }

    /// [`Lstm::step`] for `B` inputs and states in one pass over the weights (the same bits
    /// for each as `B` calls of [`Lstm::step`]).
    #[inline]
    pub fn step_many<const B: usize>(
        &self,
        x: &[&[f32; NI]; B],
        s: &[&LstmState<NH>; B],
        out: &mut [LstmState<NH>; B],
        gates: &mut [&mut Gates<NH>; B],
    ) {
        self.gates_many(x, &s.map(|s| &s.h), gates);
        for ((g, s), o) in gates.iter().zip(s).zip(out.iter_mut()) {
            cell(g, &s.c, &mut o.h, &mut o.c);
        }
    }

    /// One step updating `s` in place; same arithmetic (and bits) as [`Lstm::step`].
    #[inline]
    pub fn step_in_place(&self, x: &[f32; NI], s: &mut LstmState<NH>, gates: &mut Gates<NH>) {
        self.gates(x, &s.h, gates);
        for j in 0..NH {
            let c = gates[GATE_F][j] * s.c[j] + gates[GATE_I][j] * gates[GATE_G][j];
            s.c[j] = c;
            s.h[j] = gates[GATE_O][j] * tanh(c);
        }
    }

    /// Reverse mode through one step.
    ///
    /// Inputs: the step's input `x`, the state `s` before the step, the post-activation
    /// `gates` of the step, the new cell state `c_out`, and in `d` the adjoint `(dh', dc')`
    /// of the state after the step. On return `d` holds the adjoint `(dh, dc)` of `s`, so a
    /// BPTT loop carries one `d` backwards (adding any other use of `h` into `d.h` between
    /// steps). `dx` (if asked) is overwritten with the input adjoint; parameter gradients are
    /// accumulated into `grad` (if given). `dz` is caller scratch; on return it holds the
    /// adjoints of the gate pre-activations.
    #[inline]
    pub fn vjp(
        &self,
        x: &[f32; NI],
        s: &LstmState<NH>,
        gates: &Gates<NH>,
        c_out: &[f32; NH],
        d: &mut LstmState<NH>,
        dx: Option<&mut [f32; NI]>,
        grad: Option<&mut LstmParams<NI, NH>>,
        dz: &mut Gates<NH>,
    ) {
        cell_vjp(s, gates, c_out, d, dz);
        let dzf = dz.as_flattened();
        match self.transposed() {
            Some(tr) => (tr.product)(&mut d.h, tr.t.as_flattened().as_flattened(), dzf),
            None => gemv_t(&mut d.h, self.w_hh.as_flattened().as_flattened(), dzf),
        }
        if let Some(dx) = dx {
            gemv_t(dx, self.w_ih.as_flattened().as_flattened(), dzf);
        }
        if let Some(g) = grad {
            ger_acc(g.w_ih.as_flattened_mut().as_flattened_mut(), x, dzf);
            ger_acc(g.w_hh.as_flattened_mut().as_flattened_mut(), &s.h, dzf);
            add_assign(g.b_ih.as_flattened_mut(), dzf);
            add_assign(g.b_hh.as_flattened_mut(), dzf);
        }
    }

    /// [`Lstm::vjp`] of `B` steps (one of each of `B` rollouts in lock step) with the input
    /// adjoints and no parameter gradients: the transposed products take each weight once for
    /// all `B` ([`super::kernel::gemv_t_many`]; an attached transposed copy is not used). The
    /// same bits for each as [`Lstm::vjp`].
    #[inline]
    pub fn vjp_many<const B: usize>(
        &self,
        s: &[&LstmState<NH>; B],
        gates: &[&Gates<NH>; B],
        c_out: &[&[f32; NH]; B],
        d: &mut [&mut LstmState<NH>; B],
        dx: &mut [&mut [f32; NI]; B],
        dz: &mut [&mut Gates<NH>; B],
    ) {
        for b in 0..B {
            cell_vjp(s[b], gates[b], c_out[b], d[b], dz[b]);
        }
        let dzf: [&[f32]; B] = core::array::from_fn(|b| dz[b].as_flattened());
        let mut dh: [&mut [f32]; B] = d.each_mut().map(|d| &mut d.h[..]);
        let mut dxs: [&mut [f32]; B] = dx.each_mut().map(|x| &mut x[..]);
        gemv_t_many2(
            &mut dh,
            self.w_hh.as_flattened().as_flattened(),
            &mut dxs,
            self.w_ih.as_flattened().as_flattened(),
            &dzf,
        );
    }
}

/// The cell's part of [`Lstm::vjp`]: `dz` from `d = (dh', dc')`, and `d.c` becomes `dc`.
#[inline]
fn cell_vjp<const NH: usize>(
    s: &LstmState<NH>,
    gates: &Gates<NH>,
    c_out: &[f32; NH],
    d: &mut LstmState<NH>,
    dz: &mut Gates<NH>,
) {
    for j in 0..NH {
        let (i, f, g, o) = (
            gates[GATE_I][j],
            gates[GATE_F][j],
            gates[GATE_G][j],
            gates[GATE_O][j],
        );
        let tc = tanh(c_out[j]);
        let dh = d.h[j];
        let dc = d.c[j] + dh * o * tanh_grad_from_output(tc);
        dz[GATE_I][j] = dc * g * sigmoid_grad_from_output(i);
        dz[GATE_F][j] = dc * s.c[j] * sigmoid_grad_from_output(f);
        dz[GATE_G][j] = dc * i * tanh_grad_from_output(g);
        dz[GATE_O][j] = dh * tc * sigmoid_grad_from_output(o);
        d.c[j] = dc * f;
    }
}

/// The gate nonlinearities in place: σ on i, f, o and tanh on g.
#[inline]
fn activate<const NH: usize>(gates: &mut Gates<NH>) {
    for v in gates[GATE_I].iter_mut() {
        *v = sigmoid(*v);
    }
    for v in gates[GATE_F].iter_mut() {
        *v = sigmoid(*v);
    }
    for v in gates[GATE_G].iter_mut() {
        *v = tanh(*v);
    }
    for v in gates[GATE_O].iter_mut() {
        *v = sigmoid(*v);
    }
}

/// `c' = f ⊙ c + i ⊙ g`, `h' = o ⊙ tanh(c')`.
#[inline]
fn cell<const NH: usize>(
    gates: &Gates<NH>,
    c: &[f32; NH],
    h_out: &mut [f32; NH],
    c_out: &mut [f32; NH],
) {
    for j in 0..NH {
        let cn = gates[GATE_F][j] * c[j] + gates[GATE_I][j] * gates[GATE_G][j];
        c_out[j] = cn;
        h_out[j] = gates[GATE_O][j] * tanh(cn);
    }
}

/// Owned parameters (or gradient accumulator) of an [`Lstm`]; about `16·NH·(NI+NH+2)` bytes
/// (≈ 270 KB for NI = 4, NH = 128): keep it in a `static` or a `Box`, not on the stack.
#[derive(Clone, Debug, PartialEq)]
// On a host, cache-line aligned, so that no vector load of a `w_ih` row straddles two lines
// (nor of a `w_hh` row where `w_ih`, 16·NI·NH bytes, is whole lines: NH = 32 and 128); the
// M4F has no cache, and its statics keep their layout.
#[cfg_attr(not(target_arch = "arm"), repr(C, align(64)))]
pub struct LstmParams<const NI: usize, const NH: usize> {
    /// Input weights, `w_ih[k][gate][j]`.
    pub w_ih: [[[f32; NH]; 4]; NI],
    /// Recurrent weights, `w_hh[k][gate][j]`.
    pub w_hh: [[[f32; NH]; 4]; NH],
    /// Input bias, `b_ih[gate][j]`.
    pub b_ih: [[f32; NH]; 4],
    /// Recurrent bias, `b_hh[gate][j]`.
    pub b_hh: [[f32; NH]; 4],
}

impl<const NI: usize, const NH: usize> LstmParams<NI, NH> {
    /// All zeros (usable in a `static`).
    pub const fn zeros() -> Self {
        LstmParams {
            w_ih: [[[0.0; NH]; 4]; NI],
            w_hh: [[[0.0; NH]; 4]; NH],
            b_ih: [[0.0; NH]; 4],
            b_hh: [[0.0; NH]; 4],
        }
    }

    /// A read-only view for the forward/VJP.
    pub fn view(&self) -> Lstm<'_, NI, NH> {
        Lstm::new(&self.w_ih, &self.w_hh, &self.b_ih, &self.b_hh)
    }

    /// Copies the weights of `v`.
    pub fn copy_from(&mut self, v: Lstm<'_, NI, NH>) {
        for i in 0..Self::TENSORS {
            let src = match i {
                0 => v.w_ih.as_flattened().as_flattened(),
                1 => v.w_hh.as_flattened().as_flattened(),
                2 => v.b_ih.as_flattened(),
                _ => v.b_hh.as_flattened(),
            };
            self.tensor_mut(i).copy_from_slice(src);
        }
    }
}

impl<const NI: usize, const NH: usize> ParamSet for LstmParams<NI, NH> {
    const TENSORS: usize = 4;

    fn tensor(&self, i: usize) -> &[f32] {
        match i {
            0 => self.w_ih.as_flattened().as_flattened(),
            1 => self.w_hh.as_flattened().as_flattened(),
            2 => self.b_ih.as_flattened(),
            3 => self.b_hh.as_flattened(),
            _ => &[],
        }
    }

    fn tensor_mut(&mut self, i: usize) -> &mut [f32] {
        match i {
            0 => self.w_ih.as_flattened_mut().as_flattened_mut(),
            1 => self.w_hh.as_flattened_mut().as_flattened_mut(),
            2 => self.b_ih.as_flattened_mut(),
            3 => self.b_hh.as_flattened_mut(),
            _ => &mut [],
        }
    }
}
