//! Gradients of `tfstl::nn` against central differences of an f64 mirror, and the fixed
//! accumulation order of the kernels.

mod common;

use common::Rng;
use common::*;
use proptest::prelude::*;
use tfstl::nn::kernel::{
    LANES, LOCK_STEP, dot, gemv_acc, gemv_acc_blocked, gemv_acc_many, gemv_t, gemv_t_many,
    gemv_t_many_rows, gemv_t_many2, gemv_t_pairs, gemv_t_rows, gemv_t_transposed,
    gemv_t_transposed_blocked,
};
use tfstl::nn::{
    ConcatDenseParams, DenseParams, GATE_F, GATE_G, GATE_I, GATE_O, Gates, LstmParams, LstmState,
    PackError, PackRow, ParamSet, RecurrentTranspose, TransposeError, act, pack_rows,
};

// Tolerance table (absolute, relative) for this file.
/// f32 forward vs the f64 mirror.
const TOL_FWD: (f64, f64) = (1e-6, 1e-5);
/// f32 VJP vs f64 central differences.
const TOL_GRAD: (f64, f64) = (2e-5, 1e-4);
/// f32 `dot` vs the f64 sum, per unit of Σ|a·b|.
const TOL_DOT: f64 = 1e-6;
/// Sigmoid vs f64 (absolute).
const TOL_SIGMOID: f64 = 2e-7;
/// Central-difference step on the f64 mirror.
const FD_STEP: f64 = 1e-6;

const CASES: u32 = 24;

// ---------------------------------------------------------------- dense

const NI: usize = 13;
const NO: usize = 19;

proptest! {
    #![proptest_config(ProptestConfig::with_cases(CASES))]

    #[test]
    fn dense_vjp_matches_finite_differences(seed in any::<u64>()) {
        let mut rng = Rng(seed);
        let mut p = DenseParams::<NI, NO>::zeros();
        rng.params(&mut p, 0.7);
        let x: [f32; NI] = rng.array(1.0);
        let r: [f32; NO] = rng.array(1.0);
        let layer = p.view();

        let mut y = [0.0; NO];
        layer.forward(&x, &mut y);
        let t = tensors64(&p);
        let y64 = dense64(&t[0], &t[1], &widen(&x));
        assert_close("y", &y, &y64, TOL_FWD.0, TOL_FWD.1);

        let mut dx = [f32::NAN; NI];
        let mut g = DenseParams::<NI, NO>::zeros();
        layer.vjp(&x, &r, Some(&mut dx), Some(&mut g));
        let fdx = fd(&widen(&x), FD_STEP, |x| proj(&r, &dense64(&t[0], &t[1], x)));
        assert_close("dx", &dx, &fdx, TOL_GRAD.0, TOL_GRAD.1);
        let fdp = fd_tensors(&t, FD_STEP, |t| proj(&r, &dense64(&t[0], &t[1], &widen(&x))));
        for i in 0..DenseParams::<NI, NO>::TENSORS {
            assert_close("dparam", g.tensor(i), &fdp[i], TOL_GRAD.0, TOL_GRAD.1);
        }

        // Accumulation: a second VJP doubles the gradient, and `None`s change nothing else.
        layer.vjp(&x, &r, None, Some(&mut g));
        let mut g1 = DenseParams::<NI, NO>::zeros();
        layer.vjp(&x, &r, None, Some(&mut g1));
        g1.scale(2.0);
        prop_assert_eq!(g, g1);
    }

    #[test]
    fn concat_dense_vjp_matches_finite_differences(seed in any::<u64>()) {
        const NA: usize = 9;
        const NB: usize = 4;
        let mut rng = Rng(seed);
        let mut p = ConcatDenseParams::<NA, NB, NO>::zeros();
        rng.params(&mut p, 0.7);
        let a: [f32; NA] = rng.array(1.0);
        let b: [f32; NB] = rng.array(1.0);
        let r: [f32; NO] = rng.array(1.0);
        let layer = p.view();
        // The mirror: one dense layer over the concatenation (rows of `a` first).
        let f = |t: &[Vec<f64>], a: &[f64], b: &[f64]| {
            let w: Vec<f64> = t[0].iter().chain(&t[1]).copied().collect();
            let x: Vec<f64> = a.iter().chain(b).copied().collect();
            dense64(&w, &t[2], &x)
        };
        let t = tensors64(&p);
        let (a64, b64) = (widen(&a), widen(&b));

        let mut y = [0.0; NO];
        layer.forward(&a, &b, &mut y);
        assert_close("y", &y, &f(&t, &a64, &b64), TOL_FWD.0, TOL_FWD.1);

        let (mut da, mut db) = ([f32::NAN; NA], [f32::NAN; NB]);
        let mut g = ConcatDenseParams::<NA, NB, NO>::zeros();
        layer.vjp(&a, &b, &r, Some(&mut da), Some(&mut db), Some(&mut g));
        assert_close("da", &da, &fd(&a64, FD_STEP, |a| proj(&r, &f(&t, a, &b64))),
            TOL_GRAD.0, TOL_GRAD.1);
        assert_close("db", &db, &fd(&b64, FD_STEP, |b| proj(&r, &f(&t, &a64, b))),
            TOL_GRAD.0, TOL_GRAD.1);
        let fdp = fd_tensors(&t, FD_STEP, |t| proj(&r, &f(t, &a64, &b64)));
        for i in 0..3 {
            assert_close("dparam", g.tensor(i), &fdp[i], TOL_GRAD.0, TOL_GRAD.1);
        }
    }
}

// ---------------------------------------------------------------- LSTM

/// Input size and hidden size of the test LSTM (4·NH = 44: full dot chunks plus a tail).
const LI: usize = 3;
const LH: usize = 11;

fn sigmoid64(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

/// f64 mirror of one LSTM step over tensors in `LstmParams`' ParamSet order.
fn lstm_step64(t: &[Vec<f64>], x: &[f64], h: &[f64], c: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let nh = h.len();
    let g4 = 4 * nh;
    let mut z: Vec<f64> = (0..g4).map(|k| t[2][k] + t[3][k]).collect();
    for (i, &xi) in x.iter().enumerate() {
        for k in 0..g4 {
            z[k] += t[0][i * g4 + k] * xi;
        }
    }
    for (j, &hj) in h.iter().enumerate() {
        for k in 0..g4 {
            z[k] += t[1][j * g4 + k] * hj;
        }
    }
    let mut h2 = vec![0.0; nh];
    let mut c2 = vec![0.0; nh];
    for j in 0..nh {
        let i = sigmoid64(z[j]);
        let f = sigmoid64(z[nh + j]);
        let g = z[2 * nh + j].tanh();
        let o = sigmoid64(z[3 * nh + j]);
        c2[j] = f * c[j] + i * g;
        h2[j] = o * c2[j].tanh();
    }
    (h2, c2)
}

fn random_lstm(rng: &mut Rng) -> Box<LstmParams<LI, LH>> {
    let mut p = Box::new(LstmParams::<LI, LH>::zeros());
    rng.params(&mut *p, 0.6);
    p
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(CASES))]

    #[test]
    fn lstm_step_vjp_matches_finite_differences(seed in any::<u64>()) {
        let mut rng = Rng(seed);
        let p = random_lstm(&mut rng);
        let lstm = p.view();
        let x: [f32; LI] = rng.array(1.5);
        let s = LstmState { h: rng.array(0.9), c: rng.array(1.5) };
        let rh: [f32; LH] = rng.array(1.0);
        let rc: [f32; LH] = rng.array(1.0);

        let mut out = LstmState::zeros();
        let mut gates: Gates<LH> = [[0.0; LH]; 4];
        lstm.step(&x, &s, &mut out, &mut gates);
        let t = tensors64(&*p);
        let (x64, h64, c64) = (widen(&x), widen(&s.h), widen(&s.c));
        let (h2, c2) = lstm_step64(&t, &x64, &h64, &c64);
        assert_close("h'", &out.h, &h2, TOL_FWD.0, TOL_FWD.1);
        assert_close("c'", &out.c, &c2, TOL_FWD.0, TOL_FWD.1);

        // In-place stepping gives the same bits.
        let mut s2 = s;
        let mut gates2 = [[0.0; LH]; 4];
        lstm.step_in_place(&x, &mut s2, &mut gates2);
        prop_assert_eq!(s2, out);
        prop_assert_eq!(gates2, gates);

        let loss = |t: &[Vec<f64>], x: &[f64], h: &[f64], c: &[f64]| {
            let (h2, c2) = lstm_step64(t, x, h, c);
            proj(&rh, &h2) + proj(&rc, &c2)
        };
        let mut d = LstmState { h: rh, c: rc };
        let mut dx = [f32::NAN; LI];
        let mut g = Box::new(LstmParams::<LI, LH>::zeros());
        let mut dz = [[0.0; LH]; 4];
        lstm.vjp(&x, &s, &gates, &out.c, &mut d, Some(&mut dx), Some(&mut *g), &mut dz);

        assert_close("dx", &dx, &fd(&x64, FD_STEP, |x| loss(&t, x, &h64, &c64)),
            TOL_GRAD.0, TOL_GRAD.1);
        assert_close("dh", &d.h, &fd(&h64, FD_STEP, |h| loss(&t, &x64, h, &c64)),
            TOL_GRAD.0, TOL_GRAD.1);
        assert_close("dc", &d.c, &fd(&c64, FD_STEP, |c| loss(&t, &x64, &h64, c)),
            TOL_GRAD.0, TOL_GRAD.1);
        let fdp = fd_tensors(&t, FD_STEP, |t| loss(t, &x64, &h64, &c64));
        for i in 0..LstmParams::<LI, LH>::TENSORS {
            assert_close("dparam", g.tensor(i), &fdp[i], TOL_GRAD.0, TOL_GRAD.1);
        }
    }
}

/// `w_hh` of `p` output-major.
fn transpose_hh(p: &LstmParams<LI, LH>) -> Box<RecurrentTranspose<LH>> {
    let mut t = Box::new([[[0.0f32; LH]; LH]; 4]);
    for (k, row) in p.w_hh.iter().enumerate() {
        for (g, wg) in row.iter().enumerate() {
            for (j, &w) in wg.iter().enumerate() {
                t[g][j][k] = w;
            }
        }
    }
    t
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(CASES))]

    /// With a transposed copy of `w_hh` attached, the VJP gives the same bits (every adjoint
    /// and parameter gradient); the copy is also accepted as bytes.
    #[test]
    fn lstm_vjp_with_transposed_recurrent_weights_is_bit_identical(seed in any::<u64>()) {
        let mut rng = Rng(seed);
        let p = random_lstm(&mut rng);
        let t = transpose_hh(&p);
        let plain = p.view();
        prop_assert!(!plain.has_recurrent_transpose());
        let with = plain.with_recurrent_transpose(&t).expect("the transpose");
        prop_assert!(with.has_recurrent_transpose());
        let bytes: &[u8] = bytemuck::cast_slice(t.as_flattened().as_flattened());
        let from_bytes = plain.with_recurrent_transpose_bytes(bytes).expect("its bytes");
        let x: [f32; LI] = rng.array(1.5);
        let s = LstmState { h: rng.array(0.9), c: rng.array(1.5) };
        let d0 = LstmState { h: rng.array(1.0), c: rng.array(1.0) };
        let mut out = LstmState::zeros();
        let mut gates: Gates<LH> = [[0.0; LH]; 4];
        plain.step(&x, &s, &mut out, &mut gates);
        let run = |l: &tfstl::nn::Lstm<'_, LI, LH>| {
            let mut d = d0;
            let mut dx = [f32::NAN; LI];
            let mut g = Box::new(LstmParams::<LI, LH>::zeros());
            let mut dz = [[0.0; LH]; 4];
            l.vjp(&x, &s, &gates, &out.c, &mut d, Some(&mut dx), Some(&mut *g), &mut dz);
            (d, dx.map(f32::to_bits), g)
        };
        let want = run(&plain);
        prop_assert_eq!(&run(&with), &want);
        prop_assert_eq!(&run(&from_bytes), &want);
    }
}

/// A copy that is not `w_hh` transposed is refused at the first differing weight, and bytes
/// of the wrong size or alignment with `Layout`.
#[test]
fn a_wrong_recurrent_transpose_is_refused() {
    let mut rng = Rng(7);
    let p = random_lstm(&mut rng);
    let mut t = transpose_hh(&p);
    let l = p.view();
    assert!(l.with_recurrent_transpose(&t).is_ok());
    // One weight off by one unit in the last place.
    t[2][5][3] = f32::from_bits(t[2][5][3].to_bits() ^ 1);
    let e = l.with_recurrent_transpose(&t).unwrap_err();
    assert_eq!(
        e,
        TransposeError::Mismatch {
            k: 3,
            gate: 2,
            j: 5
        }
    );
    assert_eq!(
        e.to_string(),
        "transposed recurrent weights differ from w_hh[3][2][5]"
    );
    t[2][5][3] = p.w_hh[3][2][5];
    let bytes: &[u8] = bytemuck::cast_slice(t.as_flattened().as_flattened());
    assert!(l.with_recurrent_transpose_bytes(bytes).is_ok());
    // The copy stays tied to the `w_hh` it was checked against: pointed at other weights,
    // the cell reads those (the same bits as a cell that never had a copy).
    let q = random_lstm(&mut rng);
    let mut moved = l.with_recurrent_transpose(&t).expect("the transpose");
    moved.w_hh = &q.w_hh;
    assert!(!moved.has_recurrent_transpose());
    let fresh = tfstl::nn::Lstm::new(&p.w_ih, &q.w_hh, &p.b_ih, &p.b_hh);
    let x: [f32; LI] = rng.array(1.5);
    let s = LstmState {
        h: rng.array(0.9),
        c: rng.array(1.5),
    };
    let mut out = LstmState::zeros();
    let mut gates: Gates<LH> = [[0.0; LH]; 4];
    fresh.step(&x, &s, &mut out, &mut gates);
    let dh = |c: &tfstl::nn::Lstm<'_, LI, LH>| {
        let mut d = LstmState {
            h: [0.5; LH],
            c: [0.25; LH],
        };
        let mut dz = [[0.0; LH]; 4];
        c.vjp(&x, &s, &gates, &out.c, &mut d, None, None, &mut dz);
        d.h.map(f32::to_bits)
    };
    assert_eq!(dh(&moved), dh(&fresh));
    let mut shifted = vec![0u8; bytes.len() + 1];
    shifted[1..].copy_from_slice(bytes);
    for bad in [&bytes[..bytes.len() - 4], &bytes[4..], &shifted[1..]] {
        assert_eq!(
            l.with_recurrent_transpose_bytes(bad).unwrap_err(),
            TransposeError::Layout
        );
    }
}

/// With a packed copy attached, an `NI → NH` cell's gates (one sample, `LOCK_STEP` samples
/// at once, and three) have the bits of the plain cell's.
fn packed_gates_same_bits<const NI: usize, const NH: usize>(
    seed: u64,
) -> Result<(), TestCaseError> {
    let mut rng = Rng(seed);
    let mut p = Box::new(LstmParams::<NI, NH>::zeros());
    rng.params(&mut *p, 0.6);
    let plain = p.view();
    let mut rows = vec![PackRow::ZERO; pack_rows(NI, NH)];
    plain.pack_into(&mut rows).expect("packs");
    let packed = plain.with_pack(&rows).expect("its own copy");
    prop_assert!(packed.has_pack() && !plain.has_pack());
    let xs: [[f32; NI]; 4] = core::array::from_fn(|_| rng.array(1.5));
    let hs: [[f32; NH]; 4] = core::array::from_fn(|_| rng.array(0.9));
    let bits = |g: &Gates<NH>| {
        g.as_flattened()
            .iter()
            .map(|v| v.to_bits())
            .collect::<Vec<_>>()
    };
    let mut want = [[[0.0f32; NH]; 4]; 4];
    for ((w, x), h) in want.iter_mut().zip(&xs).zip(&hs) {
        plain.gates(x, h, w);
    }
    let mut one = [[0.0f32; NH]; 4];
    packed.gates(&xs[1], &hs[1], &mut one);
    prop_assert_eq!(bits(&one), bits(&want[1]));
    let mut many = [[[f32::NAN; NH]; 4]; LOCK_STEP];
    packed.gates_many(
        &core::array::from_fn(|b| &xs[b % 4]),
        &core::array::from_fn(|b| &hs[b % 4]),
        &mut many.each_mut(),
    );
    for (b, g) in many.iter().enumerate() {
        prop_assert_eq!(bits(g), bits(&want[b % 4]), "sample {} of LOCK_STEP", b);
    }
    let mut three = [[[f32::NAN; NH]; 4]; 3];
    packed.gates_many(
        &core::array::from_fn(|b| &xs[b]),
        &core::array::from_fn(|b| &hs[b]),
        &mut three.each_mut(),
    );
    for (b, g) in three.iter().enumerate() {
        prop_assert_eq!(bits(g), bits(&want[b]), "sample {} of three", b);
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(CASES))]

    /// The packed forward products change no bit: one block (NH = 8) and three (NH = 24),
    /// and the paper's cell (4 → 128: sixteen).
    #[test]
    fn lstm_gates_with_a_packed_copy_are_bit_identical(seed in any::<u64>()) {
        packed_gates_same_bits::<3, 8>(seed)?;
        packed_gates_same_bits::<5, 24>(seed)?;
        packed_gates_same_bits::<4, 128>(seed)?;
    }
}

/// A packed copy of the wrong length, of a cell whose `4·NH` is not a multiple of `PACK`, or
/// with one weight off is refused with the right error; one left behind by repointing a
/// weight field is not used.
#[test]
fn a_wrong_packed_copy_is_refused() {
    let mut rng = Rng(11);
    // LH = 11: 44 pre-activations, not whole blocks.
    let odd = random_lstm(&mut rng);
    let mut none = vec![PackRow::ZERO; pack_rows(LI, LH)];
    assert_eq!(odd.view().pack_into(&mut none), Err(PackError::Shape));
    assert_eq!(odd.view().with_pack(&none).unwrap_err(), PackError::Shape);
    let mut p = Box::new(LstmParams::<LI, 16>::zeros());
    rng.params(&mut *p, 0.6);
    let l = p.view();
    let mut rows = vec![PackRow::ZERO; pack_rows(LI, 16)];
    assert_eq!(rows.len(), (LI + 16) * 2);
    assert_eq!(l.pack_into(&mut rows[1..]), Err(PackError::Shape));
    l.pack_into(&mut rows).expect("packs");
    assert_eq!(l.with_pack(&rows[1..]).unwrap_err(), PackError::Shape);
    // Block 1 (outputs 32..64), row LI + 2 (h input 2), column 5: output 37, gate 2, unit 5.
    let at = LI + 16 + LI + 2;
    rows[at].0[5] = f32::from_bits(rows[at].0[5].to_bits() ^ 1);
    let e = l.with_pack(&rows).unwrap_err();
    assert_eq!(
        e,
        PackError::Mismatch {
            row: LI + 2,
            col: 37
        }
    );
    assert_eq!(
        e.to_string(),
        format!(
            "packed LSTM weights differ from the cell's at input {}, output 37",
            LI + 2
        )
    );
    assert_eq!(rows[at].0[5], f32::from_bits(p.w_hh[2][2][5].to_bits() ^ 1));
    rows[at].0[5] = p.w_hh[2][2][5];
    let mut moved = l.with_pack(&rows).expect("the copy");
    let mut q = Box::new(LstmParams::<LI, 16>::zeros());
    rng.params(&mut *q, 0.6);
    moved.w_ih = &q.w_ih;
    assert!(!moved.has_pack());
    let fresh = tfstl::nn::Lstm::new(&q.w_ih, &p.w_hh, &p.b_ih, &p.b_hh);
    let (x, h): ([f32; LI], [f32; 16]) = (rng.array(1.5), rng.array(0.9));
    let (mut a, mut b) = ([[0.0f32; 16]; 4], [[0.0f32; 16]; 4]);
    moved.gates(&x, &h, &mut a);
    fresh.gates(&x, &h, &mut b);
    assert_eq!(
        a.map(|g| g.map(f32::to_bits)),
        b.map(|g| g.map(f32::to_bits))
    );
}

/// Steps of the BPTT test.
const T: usize = 6;

/// Everything a BPTT pass produces.
#[derive(PartialEq, Debug)]
struct Bptt {
    dx: [[f32; LI]; T],
    d0: LstmState<LH>,
    grad: Box<LstmParams<LI, LH>>,
}

/// Unrolls `T` steps from `s0` over `xs`, with loss `Σ_t r[t]·h_{t+1} + q·c_T`, and
/// back-propagates; `full` keeps the gates of the forward, otherwise they are recomputed.
fn bptt(
    p: &LstmParams<LI, LH>,
    s0: &LstmState<LH>,
    xs: &[[f32; LI]; T],
    r: &[[f32; LH]; T],
    q: &[f32; LH],
    full: bool,
) -> Bptt {
    let lstm = p.view();
    let mut states = [LstmState::<LH>::zeros(); T + 1];
    let mut tape_gates = [[[0.0f32; LH]; 4]; T];
    states[0] = *s0;
    for t in 0..T {
        let (before, after) = states.split_at_mut(t + 1);
        lstm.step(&xs[t], &before[t], &mut after[0], &mut tape_gates[t]);
    }
    let mut out = Bptt {
        dx: [[0.0; LI]; T],
        d0: LstmState::zeros(),
        grad: Box::new(LstmParams::zeros()),
    };
    let mut d = LstmState { h: r[T - 1], c: *q };
    let mut dz = [[0.0; LH]; 4];
    let mut scratch = [[0.0; LH]; 4];
    for t in (0..T).rev() {
        let gates = if full {
            &tape_gates[t]
        } else {
            lstm.gates(&xs[t], &states[t].h, &mut scratch);
            &scratch
        };
        lstm.vjp(
            &xs[t],
            &states[t],
            gates,
            &states[t + 1].c,
            &mut d,
            Some(&mut out.dx[t]),
            Some(&mut *out.grad),
            &mut dz,
        );
        if t > 0 {
            for j in 0..LH {
                d.h[j] += r[t - 1][j];
            }
        }
    }
    out.d0 = d;
    out
}

#[test]
fn bptt_matches_finite_differences_and_recompute_is_bit_identical() {
    for seed in 0..4u64 {
        let mut rng = Rng(seed);
        let p = random_lstm(&mut rng);
        let s0 = LstmState {
            h: rng.array(0.9),
            c: rng.array(1.5),
        };
        let mut xs = [[0.0; LI]; T];
        let mut r = [[0.0; LH]; T];
        for t in 0..T {
            xs[t] = rng.array(1.5);
            r[t] = rng.array(1.0);
        }
        let q: [f32; LH] = rng.array(1.0);

        let full = bptt(&p, &s0, &xs, &r, &q, true);
        let recompute = bptt(&p, &s0, &xs, &r, &q, false);
        assert_eq!(
            full, recompute,
            "full tape and recompute-gates tape must agree exactly"
        );

        // f64 mirror of the whole unroll over (params, flat xs, h0, c0).
        let loss = |t: &[Vec<f64>], xs: &[f64], h0: &[f64], c0: &[f64]| {
            let (mut h, mut c) = (h0.to_vec(), c0.to_vec());
            let mut l = 0.0;
            for k in 0..T {
                (h, c) = lstm_step64(t, &xs[k * LI..(k + 1) * LI], &h, &c);
                l += proj(&r[k], &h);
            }
            l + proj(&q, &c)
        };
        let t = tensors64(&*p);
        let xs64 = widen(xs.as_flattened());
        let (h64, c64) = (widen(&s0.h), widen(&s0.c));
        assert_close(
            "dxs",
            full.dx.as_flattened(),
            &fd(&xs64, FD_STEP, |xs| loss(&t, xs, &h64, &c64)),
            TOL_GRAD.0,
            TOL_GRAD.1,
        );
        assert_close(
            "dh0",
            &full.d0.h,
            &fd(&h64, FD_STEP, |h| loss(&t, &xs64, h, &c64)),
            TOL_GRAD.0,
            TOL_GRAD.1,
        );
        assert_close(
            "dc0",
            &full.d0.c,
            &fd(&c64, FD_STEP, |c| loss(&t, &xs64, &h64, c)),
            TOL_GRAD.0,
            TOL_GRAD.1,
        );
        let fdp = fd_tensors(&t, FD_STEP, |t| loss(t, &xs64, &h64, &c64));
        for i in 0..LstmParams::<LI, LH>::TENSORS {
            assert_close(
                "dparam",
                full.grad.tensor(i),
                &fdp[i],
                TOL_GRAD.0,
                TOL_GRAD.1,
            );
        }
    }
}

#[test]
fn gate_indices_follow_pytorch_order() {
    // i, f, g, o: with every pre-activation zero, i = f = o = ½ and g = 0.
    let p = LstmParams::<1, 2>::zeros();
    let mut gates = [[9.0; 2]; 4];
    p.view().gates(&[0.0], &[0.0; 2], &mut gates);
    assert_eq!([GATE_I, GATE_F, GATE_G, GATE_O], [0, 1, 2, 3]);
    assert_eq!(gates, [[0.5; 2], [0.5; 2], [0.0; 2], [0.5; 2]]);
}

// ---------------------------------------------------------------- kernels and activations

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// `gemv_acc` accumulates every output over the inputs in index order: bit-equal to the
    /// scalar loop `y[o] = ((y[o] + w0·x0) + w1·x1) + …`; so do the Arm build's blocking
    /// (20 outputs, then 12, then the rest) and the earlier 16 then 8, checked here on the
    /// host (output counts around the blocks).
    #[test]
    fn gemv_acc_has_the_documented_order(
        (ni, no, w, x, y) in (0usize..20, 1usize..60).prop_flat_map(|(ni, no)| (
            Just(ni), Just(no),
            prop::collection::vec(-10.0f32..10.0, ni * no),
            prop::collection::vec(-10.0f32..10.0, ni),
            prop::collection::vec(-10.0f32..10.0, no),
        ))
    ) {
        let mut got = y.clone();
        gemv_acc(&mut got, &w, &x);
        let mut arm = y.clone();
        gemv_acc_blocked::<20, 12>(&mut arm, &w, &x);
        let mut arm16 = y.clone();
        gemv_acc_blocked::<16, 8>(&mut arm16, &w, &x);
        for o in 0..no {
            let mut want = y[o];
            for i in 0..ni {
                want += w[i * no + o] * x[i];
            }
            prop_assert_eq!(got[o].to_bits(), want.to_bits());
            prop_assert_eq!(arm[o].to_bits(), want.to_bits());
            prop_assert_eq!(arm16[o].to_bits(), want.to_bits());
        }
    }

    /// `gemv_acc_many` gives each of its three inputs the bits of `gemv_acc` (output counts
    /// below, at and beyond its blocks of 16 to 64, input counts beyond its 64-row passes).
    #[test]
    fn gemv_acc_many_is_gemv_acc_per_input(
        (w, x, y) in (0usize..70, 1usize..140).prop_flat_map(|(ni, no)| (
            prop::collection::vec(-10.0f32..10.0, ni * no),
            prop::collection::vec(prop::collection::vec(-10.0f32..10.0, ni), 3),
            prop::collection::vec(prop::collection::vec(-10.0f32..10.0, no), 3),
        ))
    ) {
        let mut got = y.clone();
        let [g0, g1, g2] = &mut got[..] else { unreachable!() };
        gemv_acc_many(&mut [&mut g0[..], &mut g1[..], &mut g2[..]], &w, &[&x[0], &x[1], &x[2]]);
        for b in 0..3 {
            let mut want = y[b].clone();
            gemv_acc(&mut want, &w, &x[b]);
            let bits = |v: &[f32]| v.iter().map(|f| f.to_bits()).collect::<Vec<_>>();
            prop_assert_eq!(bits(&got[b]), bits(&want));
        }
    }

    /// `gemv_t` is, output by output, bit-equal to `dot` of the weight row with `dy`
    /// (input counts around the groups of 2, 3, 4 and 8 rows per pass).
    #[test]
    fn gemv_t_is_a_dot_per_row(
        (ni, no, w, dy) in (0usize..20, 0usize..40).prop_flat_map(|(ni, no)| (
            Just(ni), Just(no),
            prop::collection::vec(-10.0f32..10.0, ni * no),
            prop::collection::vec(-10.0f32..10.0, no),
        ))
    ) {
        let mut got = vec![f32::NAN; ni];
        gemv_t(&mut got, &w, &dy);
        let mut grouped = [(); 6].map(|_| vec![f32::NAN; ni]);
        gemv_t_pairs(&mut grouped[4], &w, &dy);
        gemv_t_rows::<8>(&mut grouped[5], &w, &dy);
        gemv_t_rows::<1>(&mut grouped[0], &w, &dy);
        gemv_t_rows::<2>(&mut grouped[1], &w, &dy);
        gemv_t_rows::<3>(&mut grouped[2], &w, &dy);
        gemv_t_rows::<4>(&mut grouped[3], &w, &dy);
        for i in 0..ni {
            let want = if no == 0 { 0.0 } else { dot(&w[i * no..(i + 1) * no], &dy) };
            prop_assert_eq!(got[i].to_bits(), want.to_bits());
            for g in &grouped {
                prop_assert_eq!(g[i].to_bits(), want.to_bits());
            }
        }
    }

    /// `gemv_t_transposed` over the output-major copy of `w` is, input by input, bit-equal
    /// to `dot` of `w`'s row with `dy` (input counts around its blocks of 16 and the
    /// smaller blocks tested here, output counts around the lanes).
    #[test]
    fn gemv_t_transposed_is_a_dot_per_row(
        (ni, no, w, dy) in (0usize..40, 0usize..40).prop_flat_map(|(ni, no)| (
            Just(ni), Just(no),
            prop::collection::vec(-10.0f32..10.0, ni * no),
            prop::collection::vec(-10.0f32..10.0, no),
        ))
    ) {
        // wt[o·ni + i] = w[i·no + o].
        let wt: Vec<f32> = (0..no * ni).map(|k| w[(k % ni) * no + k / ni]).collect();
        let mut got = vec![f32::NAN; ni];
        gemv_t_transposed(&mut got, &wt, &dy);
        let mut k3 = vec![f32::NAN; ni];
        gemv_t_transposed_blocked::<3, 2>(&mut k3, &wt, &dy);
        let mut k1 = vec![f32::NAN; ni];
        gemv_t_transposed_blocked::<1, 1>(&mut k1, &wt, &dy);
        for i in 0..ni {
            let want = dot(&w[i * no..(i + 1) * no], &dy);
            prop_assert_eq!(got[i].to_bits(), want.to_bits(), "row {}", i);
            prop_assert_eq!(k3[i].to_bits(), want.to_bits(), "row {} (blocks of 3)", i);
            prop_assert_eq!(k1[i].to_bits(), want.to_bits(), "row {} (blocks of 1)", i);
        }
    }

    /// `gemv_t_many` (three, four and five adjoints), its row-group form (groups of 1, 4 and
    /// 8 rows) and `gemv_t_many2` (two matrices, four adjoints) give each adjoint the bits of
    /// a `dot` per row (input counts around the groups, lengths around the lanes, and around
    /// the vector kernels' buffer sizes: 16 and 64 chunks of 8, and beyond).
    #[test]
    fn gemv_t_many_is_a_dot_per_row_and_adjoint(
        (ni, no, w, dy) in (0usize..11, prop_oneof![0usize..40, 120usize..140, 500usize..530])
            .prop_flat_map(|(ni, no)| (
            Just(ni), Just(no),
            prop::collection::vec(-10.0f32..10.0, ni * no),
            prop::collection::vec(prop::collection::vec(-10.0f32..10.0, no), 5),
        ))
    ) {
        type Many = fn(&mut [&mut [f32]; 3], &[f32], &[&[f32]; 3]);
        let kernels: [(&str, Many); 4] = [
            ("gemv_t_many", gemv_t_many::<3>),
            ("rows 1", gemv_t_many_rows::<3, 1>),
            ("rows 4", gemv_t_many_rows::<3, 4>),
            ("rows 8", gemv_t_many_rows::<3, 8>),
        ];
        for (name, kernel) in kernels {
            let mut got = vec![vec![f32::NAN; ni]; 3];
            let [g0, g1, g2] = &mut got[..] else { unreachable!() };
            kernel(&mut [&mut g0[..], &mut g1[..], &mut g2[..]], &w, &[&dy[0], &dy[1], &dy[2]]);
            for (b, g) in got.iter().enumerate() {
                for i in 0..ni {
                    let want = if no == 0 { 0.0 } else { dot(&w[i * no..(i + 1) * no], &dy[b]) };
                    prop_assert_eq!(g[i].to_bits(), want.to_bits(), "{}: adjoint {}, row {}", name, b, i);
                }
            }
        }
        // Two matrices against the same four adjoints (all of `w`, and its first rows).
        let n2 = ni.min(3);
        let (mut a, mut c) = (vec![vec![f32::NAN; ni]; 4], vec![vec![f32::NAN; n2]; 4]);
        let [a0, a1, a2, a3] = &mut a[..] else { unreachable!() };
        let [c0, c1, c2, c3] = &mut c[..] else { unreachable!() };
        gemv_t_many2(
            &mut [&mut a0[..], &mut a1[..], &mut a2[..], &mut a3[..]], &w,
            &mut [&mut c0[..], &mut c1[..], &mut c2[..], &mut c3[..]], &w[..n2 * no],
            &[&dy[0], &dy[1], &dy[2], &dy[3]],
        );
        for b in 0..4 {
            for i in 0..ni {
                let want = if no == 0 { 0.0 } else { dot(&w[i * no..(i + 1) * no], &dy[b]) };
                prop_assert_eq!(a[b][i].to_bits(), want.to_bits(), "two, first: adjoint {}, row {}", b, i);
                if i < n2 {
                    prop_assert_eq!(c[b][i].to_bits(), want.to_bits(), "two, second: adjoint {}, row {}", b, i);
                }
            }
        }
        // Four and five adjoints: a whole group of the AVX kernel, and one left over.
        let mut got = vec![vec![f32::NAN; ni]; 5];
        let [g0, g1, g2, g3, g4] = &mut got[..] else { unreachable!() };
        gemv_t_many(&mut [&mut g0[..], &mut g1[..], &mut g2[..], &mut g3[..], &mut g4[..]], &w, &[&dy[0], &dy[1], &dy[2], &dy[3], &dy[4]]);
        let mut four = vec![vec![f32::NAN; ni]; 4];
        let [f0, f1, f2, f3] = &mut four[..] else { unreachable!() };
        gemv_t_many(&mut [&mut f0[..], &mut f1[..], &mut f2[..], &mut f3[..]], &w, &[&dy[1], &dy[2], &dy[3], &dy[4]]);
        for i in 0..ni {
            for b in 0..5 {
                let want = if no == 0 { 0.0 } else { dot(&w[i * no..(i + 1) * no], &dy[b]) };
                prop_assert_eq!(got[b][i].to_bits(), want.to_bits(), "five: adjoint {}, row {}", b, i);
                if b > 0 {
                    prop_assert_eq!(four[b - 1][i].to_bits(), want.to_bits(), "four: adjoint {}, row {}", b, i);
                }
            }
        }
    }

    /// `dot` is bit-equal to its documented lane tree and close to the f64 sum.
    #[test]
    fn dot_has_the_documented_order(
        (a, b) in (0usize..70).prop_flat_map(|n| (
            prop::collection::vec(-10.0f32..10.0, n),
            prop::collection::vec(-10.0f32..10.0, n),
        ))
    ) {
        let n = a.len();
        let full = n / LANES * LANES;
        let mut s = [0.0f32; LANES];
        for k in 0..full {
            s[k % LANES] += a[k] * b[k];
        }
        let mut want = ((s[0] + s[4]) + (s[2] + s[6])) + ((s[1] + s[5]) + (s[3] + s[7]));
        for k in full..n {
            want += a[k] * b[k];
        }
        let got = dot(&a, &b);
        prop_assert_eq!(got.to_bits(), want.to_bits());
        let exact: f64 = a.iter().zip(&b).map(|(&x, &y)| x as f64 * y as f64).sum();
        let scale: f64 = a.iter().zip(&b).map(|(&x, &y)| (x as f64 * y as f64).abs()).sum();
        prop_assert!((got as f64 - exact).abs() <= TOL_DOT * (scale + 1.0));
    }

    #[test]
    fn sigmoid_is_accurate_and_never_overflows(x in -200.0f32..200.0) {
        let s = act::sigmoid(x);
        prop_assert!((0.0..=1.0).contains(&s));
        prop_assert!((s as f64 - sigmoid64(x as f64)).abs() <= TOL_SIGMOID);
        let t = act::tanh(x);
        prop_assert!((t as f64 - (x as f64).tanh()).abs() <= TOL_SIGMOID);
    }
}

#[test]
fn sigmoid_extremes() {
    assert_eq!(act::sigmoid(f32::INFINITY), 1.0);
    assert_eq!(act::sigmoid(f32::NEG_INFINITY), 0.0);
    assert_eq!(act::sigmoid(f32::MAX), 1.0);
    assert_eq!(act::sigmoid(-f32::MAX), 0.0);
    assert!(act::sigmoid(f32::NAN).is_nan());
}
