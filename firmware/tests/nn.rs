//! On-target: dense and LSTM reverse mode against central differences of the forward pass,
//! computed on the M4F itself, and the accumulation order of the forward and transposed
//! products in this target's blocking.
#![no_std]
#![no_main]

use cortex_m_rt::entry;
use tfstl::nn::kernel::{dot as lane_dot, gemv_acc, gemv_t_transposed};
use tfstl::nn::{DenseParams, Gates, LstmParams, LstmState, ParamSet};
use tfstl::rng::Rng;
use tfstl_firmware::check::Suite;

// Tolerance table: f32 central differences (step H) of f32 forwards.
const H: f32 = 1e-2;
const TOL: (f32, f32) = (2e-3, 1e-2);

const NI: usize = 3;
const NH: usize = 5;
const NO: usize = 4;

fn fill(rng: &mut Rng, v: &mut [f32], scale: f32) {
    for x in v {
        *x = rng.uniform_in(-scale, scale);
    }
}

fn dot(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn dense(s: &mut Suite, rng: &mut Rng) {
    let mut p = DenseParams::<NI, NO>::zeros();
    for i in 0..DenseParams::<NI, NO>::TENSORS {
        fill(rng, p.tensor_mut(i), 0.8);
    }
    let mut x = [0.0; NI];
    fill(rng, &mut x, 1.0);
    let mut r = [0.0; NO];
    fill(rng, &mut r, 1.0);
    let loss = |p: &DenseParams<NI, NO>, x: &[f32; NI]| {
        let mut y = [0.0; NO];
        p.view().forward(x, &mut y);
        dot(&r, &y)
    };
    let mut dx = [0.0; NI];
    let mut g = DenseParams::<NI, NO>::zeros();
    p.view().vjp(&x, &r, Some(&mut dx), Some(&mut g));
    s.grad("dense_dx", &dx, H, TOL, |i, d| {
        let mut xx = x;
        xx[i] += d;
        loss(&p, &xx)
    });
    for t in 0..DenseParams::<NI, NO>::TENSORS {
        s.grad(["dense_dw", "dense_db"][t], g.tensor(t), H, TOL, |i, d| {
            let mut pp = p.clone();
            pp.tensor_mut(t)[i] += d;
            loss(&pp, &x)
        });
    }
}

fn lstm(s: &mut Suite, rng: &mut Rng) {
    let mut p = LstmParams::<NI, NH>::zeros();
    for i in 0..LstmParams::<NI, NH>::TENSORS {
        fill(rng, p.tensor_mut(i), 0.6);
    }
    let mut x = [0.0; NI];
    fill(rng, &mut x, 1.0);
    let mut s0 = LstmState::<NH>::zeros();
    fill(rng, &mut s0.h, 0.9);
    fill(rng, &mut s0.c, 1.5);
    let mut rh = [0.0; NH];
    let mut rc = [0.0; NH];
    fill(rng, &mut rh, 1.0);
    fill(rng, &mut rc, 1.0);
    let loss = |p: &LstmParams<NI, NH>, x: &[f32; NI], s0: &LstmState<NH>| {
        let mut out = LstmState::zeros();
        let mut g: Gates<NH> = [[0.0; NH]; 4];
        p.view().step(x, s0, &mut out, &mut g);
        dot(&rh, &out.h) + dot(&rc, &out.c)
    };
    let mut out = LstmState::zeros();
    let mut gates: Gates<NH> = [[0.0; NH]; 4];
    p.view().step(&x, &s0, &mut out, &mut gates);
    // step_in_place gives the same bits.
    let mut inplace = s0;
    let mut g2: Gates<NH> = [[0.0; NH]; 4];
    p.view().step_in_place(&x, &mut inplace, &mut g2);
    s.check(
        "lstm_step_in_place_same_bits",
        inplace
            .h
            .iter()
            .zip(&out.h)
            .all(|(a, b)| a.to_bits() == b.to_bits())
            && inplace
                .c
                .iter()
                .zip(&out.c)
                .all(|(a, b)| a.to_bits() == b.to_bits()),
    );
    let mut d = LstmState { h: rh, c: rc };
    let mut dx = [0.0; NI];
    let mut g = LstmParams::<NI, NH>::zeros();
    let mut dz: Gates<NH> = [[0.0; NH]; 4];
    p.view().vjp(
        &x,
        &s0,
        &gates,
        &out.c,
        &mut d,
        Some(&mut dx),
        Some(&mut g),
        &mut dz,
    );
    s.grad("lstm_dx", &dx, H, TOL, |i, dd| {
        let mut xx = x;
        xx[i] += dd;
        loss(&p, &xx, &s0)
    });
    s.grad("lstm_dh", &d.h, H, TOL, |i, dd| {
        let mut ss = s0;
        ss.h[i] += dd;
        loss(&p, &x, &ss)
    });
    s.grad("lstm_dc", &d.c, H, TOL, |i, dd| {
        let mut ss = s0;
        ss.c[i] += dd;
        loss(&p, &x, &ss)
    });
    for t in 0..LstmParams::<NI, NH>::TENSORS {
        let name = ["lstm_dw_ih", "lstm_dw_hh", "lstm_db_ih", "lstm_db_hh"][t];
        s.grad(name, g.tensor(t), H, TOL, |i, dd| {
            let mut pp = p.clone();
            pp.tensor_mut(t)[i] += dd;
            loss(&pp, &x, &s0)
        });
    }
    // With `w_hh` transposed attached: the same bits.
    let mut wt = [[[0.0f32; NH]; NH]; 4];
    for (k, row) in p.w_hh.iter().enumerate() {
        for (gate, wg) in row.iter().enumerate() {
            for (j, &w) in wg.iter().enumerate() {
                wt[gate][j][k] = w;
            }
        }
    }
    let same = match p.view().with_recurrent_transpose(&wt) {
        Ok(lt) => {
            let mut d2 = LstmState { h: rh, c: rc };
            let mut dx2 = [0.0; NI];
            let mut g2 = LstmParams::<NI, NH>::zeros();
            lt.vjp(
                &x,
                &s0,
                &gates,
                &out.c,
                &mut d2,
                Some(&mut dx2),
                Some(&mut g2),
                &mut dz,
            );
            let bits =
                |a: &[f32], b: &[f32]| a.iter().zip(b).all(|(u, v)| u.to_bits() == v.to_bits());
            bits(&d2.h, &d.h)
                && bits(&d2.c, &d.c)
                && bits(&dx2, &dx)
                && (0..LstmParams::<NI, NH>::TENSORS).all(|t| bits(g2.tensor(t), g.tensor(t)))
        }
        Err(_) => false,
    };
    s.check("lstm_vjp_transposed_same_bits", same);
}

/// `gemv_acc` in the Arm build's blocks (20 outputs, then 12, then one at a time: 37 outputs
/// take all three) is bit-equal to the scalar loop `y[o] = ((y[o] + w0·x0) + w1·x1) + …`.
fn gemv_order(s: &mut Suite, rng: &mut Rng) {
    const I: usize = 7;
    const O: usize = 37;
    let mut w = [0.0f32; I * O];
    let mut x = [0.0f32; I];
    let mut y = [0.0f32; O];
    fill(rng, &mut w, 2.0);
    fill(rng, &mut x, 2.0);
    fill(rng, &mut y, 2.0);
    let mut got = y;
    gemv_acc(&mut got, &w, &x);
    let same = (0..O).all(|o| {
        let mut want = y[o];
        for i in 0..I {
            want += w[i * O + o] * x[i];
        }
        got[o].to_bits() == want.to_bits()
    });
    s.check("gemv_acc_order", same);
}

/// `gemv_t_transposed` (blocks of 20 inputs, then 8, then one at a time: 31 inputs take all three; 21
/// outputs: two chunks of lanes and a tail) is bit-equal to a `dot` per row of `w`.
fn gemv_t_transposed_order(s: &mut Suite, rng: &mut Rng) {
    const I: usize = 31;
    const O: usize = 21;
    let mut w = [0.0f32; I * O];
    let mut dy = [0.0f32; O];
    fill(rng, &mut w, 2.0);
    fill(rng, &mut dy, 2.0);
    let mut wt = [0.0f32; I * O];
    for i in 0..I {
        for o in 0..O {
            wt[o * I + i] = w[i * O + o];
        }
    }
    let mut got = [f32::NAN; I];
    gemv_t_transposed(&mut got, &wt, &dy);
    let same = (0..I).all(|i| got[i].to_bits() == lane_dot(&w[i * O..(i + 1) * O], &dy).to_bits());
    s.check("gemv_t_transposed_order", same);
}

#[entry]
fn main() -> ! {
    let mut s = Suite::new("nn");
    let mut rng = Rng::new(2024);
    dense(&mut s, &mut rng);
    lstm(&mut s, &mut rng);
    gemv_order(&mut s, &mut rng);
    gemv_t_transposed_order(&mut s, &mut rng);
    s.finish()
}
