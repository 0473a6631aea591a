//! Gradients of `tfstl::encoder` against central differences of f64 mirrors.

mod common;

use common::Rng;
use common::*;
use tfstl::encoder::{
    BN_EPS, Cnn, CnnParams, CnnScratch, InitNetParams, InitNetTape, InitStateParams, InitStateTape,
    MlpEncoderParams, MlpEncoderTape,
};
use tfstl::nn::{LstmState, ParamSet};

// Tolerance table (absolute, relative) for this file.
/// f32 forward vs the f64 mirror.
const TOL_FWD: (f64, f64) = (1e-5, 1e-5);
/// f32 VJP vs f64 central differences.
const TOL_GRAD: (f64, f64) = (5e-5, 2e-4);
/// Central-difference step on the f64 mirror.
const FD_STEP: f64 = 1e-6;
/// Smallest distance of any ReLU / max-pool decision from its kink for the CNN checks to be
/// valid with [`FD_STEP`].
const KINK_MARGIN: f64 = 1e-4;

// ---------------------------------------------------------------- CNN

/// f64 convolution, stride 4, pad 4, PyTorch semantics; `w[co][ci][ky][kx]` flat.
fn conv64(x: &[f64], cin: usize, n: usize, w: &[f64], b: &[f64], k: usize) -> (Vec<f64>, usize) {
    let cout = b.len();
    let m = (n + 8 - k) / 4 + 1;
    let mut y = vec![0.0; cout * m * m];
    for co in 0..cout {
        for oy in 0..m {
            for ox in 0..m {
                let mut s = b[co];
                for ci in 0..cin {
                    for ky in 0..k {
                        for kx in 0..k {
                            let (iy, ix) = ((oy * 4 + ky) as isize - 4, (ox * 4 + kx) as isize - 4);
                            if iy < 0 || ix < 0 || iy >= n as isize || ix >= n as isize {
                                continue;
                            }
                            let (iy, ix) = (iy as usize, ix as usize);
                            s += w[((co * cin + ci) * k + ky) * k + kx] * x[(ci * n + iy) * n + ix];
                        }
                    }
                }
                y[(co * m + oy) * m + ox] = s;
            }
        }
    }
    (y, m)
}

/// f64 mirror of the CNN over tensors in `CnnParams`' ParamSet order. Returns the code and
/// the smallest distance of any ReLU / max-pool decision from a kink.
fn cnn64(t: &[Vec<f64>], c: usize, s: usize, k: usize, img: &[f64]) -> (Vec<f64>, f64) {
    let c1 = t[1].len();
    let (z, s1) = conv64(img, c, s, &t[0], &t[1], k);
    let sp = s1 / 4;
    let mut pool = vec![0.0; c1 * sp * sp];
    let mut margin = f64::INFINITY;
    for co in 0..c1 {
        let bn = |v: f64| (v - t[4][co]) / (t[5][co] + BN_EPS as f64).sqrt() * t[2][co] + t[3][co];
        for py in 0..sp {
            for px in 0..sp {
                let mut vals: Vec<f64> = (0..16)
                    .map(|q| bn(z[(co * s1 + py * 4 + q / 4) * s1 + px * 4 + q % 4]))
                    .collect();
                vals.sort_by(|a, b| b.partial_cmp(a).unwrap());
                let top = vals[0];
                margin = margin.min(if top < 0.0 {
                    -top
                } else {
                    top.min(top - vals[1])
                });
                pool[(co * sp + py) * sp + px] = top.max(0.0);
            }
        }
    }
    let (code, _) = conv64(&pool, c1, sp, &t[6], &t[7], k);
    (code, margin)
}

fn random_cnn<const C: usize, const C1: usize, const K: usize>(
    rng: &mut Rng,
) -> CnnParams<C, C1, K> {
    let mut p = CnnParams::<C, C1, K>::zeros();
    rng.fill(
        p.conv1_w
            .as_flattened_mut()
            .as_flattened_mut()
            .as_flattened_mut(),
        0.2,
    );
    rng.fill(&mut p.conv1_b, 0.2);
    for co in 0..C1 {
        p.bn_weight[co] = rng.uniform(0.5, 1.5);
        p.bn_var[co] = rng.uniform(0.5, 2.0);
    }
    rng.fill(&mut p.bn_bias, 0.3);
    rng.fill(&mut p.bn_mean, 0.3);
    rng.fill(p.conv2_w.as_flattened_mut().as_flattened_mut(), 0.3);
    rng.fill(&mut p.conv2_b, 0.3);
    p
}

fn check_cnn<
    P: Copy + Into<f32>,
    const C: usize,
    const S: usize,
    const C1: usize,
    const K: usize,
    const S1: usize,
    const SP: usize,
    const S2: usize,
    const NE: usize,
>(
    seed: u64,
    pixel: impl Fn(&mut Rng) -> P,
) {
    let mut rng = Rng(seed);
    let p = random_cnn::<C, C1, K>(&mut rng);
    let cnn: Cnn<C, S, C1, K, S1, SP, S2, NE> = p.view();
    let mut image = Box::new([[[pixel(&mut rng); S]; S]; C]);
    for v in image.as_flattened_mut().as_flattened_mut() {
        *v = pixel(&mut rng);
    }
    let img64: Vec<f64> = image
        .as_flattened()
        .as_flattened()
        .iter()
        .map(|&v| v.into() as f64)
        .collect();
    let r: [f32; NE] = rng.array(1.0);

    let mut scratch = Box::new(CnnScratch::<C1, S1, SP>::zeros());
    let mut code = [f32::NAN; NE];
    cnn.forward(&image, &mut scratch, &mut code);
    let t = tensors64(&p);
    let (code64, margin) = cnn64(&t, C, S, K, &img64);
    assert!(
        margin > KINK_MARGIN,
        "seed {seed}: a ReLU/max-pool decision is {margin:.2e} from a kink"
    );
    assert_close("code", &code, &code64, TOL_FWD.0, TOL_FWD.1);

    let mut g = CnnParams::<C, C1, K>::zeros();
    cnn.vjp(&image, &mut scratch, &r, &mut g);
    let fdp = fd_tensors(&t, FD_STEP, |t| proj(&r, &cnn64(t, C, S, K, &img64).0));
    for i in 0..CnnParams::<C, C1, K>::TENSORS {
        if g.trainable(i) {
            assert_close("dparam", g.tensor(i), &fdp[i], TOL_GRAD.0, TOL_GRAD.1);
        } else {
            assert!(
                g.tensor(i).iter().all(|&v| v == 0.0),
                "buffer {i} got a gradient"
            );
        }
    }
    // Gradients accumulate (`+=`): a second pass doubles them.
    let mut g2 = g.clone();
    cnn.vjp(&image, &mut scratch, &r, &mut g2);
    for i in 0..CnnParams::<C, C1, K>::TENSORS {
        let twice: Vec<f64> = g.tensor(i).iter().map(|&v| 2.0 * v as f64).collect();
        assert_close("2·grad", g2.tensor(i), &twice, 1e-6, 1e-6);
    }
}

#[test]
fn cnn_vjp_matches_finite_differences_k8_binary_image() {
    for seed in 0..3 {
        check_cnn::<u8, 2, 60, 3, 8, 16, 4, 2, 4>(seed, |r| (r.next_u64() & 1) as u8);
    }
}

#[test]
fn cnn_vjp_matches_finite_differences_k6_float_image() {
    for seed in 10..13 {
        check_cnn::<f32, 3, 50, 2, 6, 14, 3, 2, 4>(seed, |r| r.uniform(0.0, 1.0));
    }
}

#[test]
fn cnn_max_pool_ties_go_to_the_first_element() {
    // Zero conv1 weights and bias 1 make every conv1 output 1, so every pool window is a
    // full tie; its first element (row-major) is (4·py, 4·px). The conv1 weight gradient at
    // tap (ky, kx) then sums the image at 4·(4·py) + ky − 4, 4·(4·px) + kx − 4 over the
    // windows, and an image whose pixels encode their position shows which element won.
    const S: usize = 28; // S1 = 8, SP = 2, S2 = 1
    let mut p = CnnParams::<1, 1, 8>::zeros();
    p.conv1_b[0] = 1.0;
    p.bn_weight[0] = 1.0;
    p.bn_var[0] = 1.0;
    p.conv2_w[0] = [[1.0; 8]; 8];
    let cnn: Cnn<1, S, 1, 8, 8, 2, 1, 1> = p.view();
    let mut image = [[[0.0f32; S]; S]; 1];
    for (iy, row) in image[0].iter_mut().enumerate() {
        for (ix, v) in row.iter_mut().enumerate() {
            *v = (iy * S + ix) as f32;
        }
    }
    let mut scratch = CnnScratch::zeros();
    let mut code = [0.0];
    cnn.forward(&image, &mut scratch, &mut code);
    let mut g = CnnParams::zeros();
    cnn.vjp(&image, &mut scratch, &[1.0], &mut g);
    // conv2's only output reads pool rows/cols 0..2 through taps 4, 5: dpool = 1 everywhere.
    let inv_std = 1.0 / (1.0 + BN_EPS as f64).sqrt();
    let pixel = |y: usize, x: usize| -> f64 {
        if y < 4 || x < 4 || y - 4 >= S || x - 4 >= S {
            0.0
        } else {
            ((y - 4) * S + x - 4) as f64
        }
    };
    for ky in 0..8 {
        for kx in 0..8 {
            let mut want = 0.0;
            for py in 0..2 {
                for px in 0..2 {
                    want += pixel(16 * py + ky, 16 * px + kx);
                }
            }
            want *= inv_std;
            let got = g.conv1_w[0][0][ky][kx] as f64;
            assert!(
                (got - want).abs() <= 1e-5 * (1.0 + want),
                "tap ({ky},{kx}): {got} vs {want}"
            );
        }
    }
}

// ---------------------------------------------------------------- MLP encoder

const NP: usize = 5;
const NE: usize = 7;

#[test]
fn mlp_encoder_vjp_matches_finite_differences() {
    let mirror = |t: &[Vec<f64>], p: &[f64]| {
        let mut a = dense64(&t[0], &t[1], p);
        tanh_vec(&mut a);
        let mut y = dense64(&t[2], &t[3], &a);
        tanh_vec(&mut y);
        y
    };
    for seed in 0..8 {
        let mut rng = Rng(seed);
        let mut params = MlpEncoderParams::<NP, NE>::zeros();
        rng.params(&mut params, 0.8);
        let enc = params.view();
        let p: [f32; NP] = rng.array(1.5);
        let r: [f32; NE] = rng.array(1.0);
        let mut tape = MlpEncoderTape::zeros();
        enc.forward(&p, &mut tape);
        let t = tensors64(&params);
        let p64 = widen(&p);
        assert_close("code", &tape.code, &mirror(&t, &p64), TOL_FWD.0, TOL_FWD.1);

        let mut dp = [f32::NAN; NP];
        let mut g = MlpEncoderParams::zeros();
        enc.vjp(&p, &tape, &r, Some(&mut dp), Some(&mut g));
        assert_close(
            "dp",
            &dp,
            &fd(&p64, FD_STEP, |p| proj(&r, &mirror(&t, p))),
            TOL_GRAD.0,
            TOL_GRAD.1,
        );
        let fdp = fd_tensors(&t, FD_STEP, |t| proj(&r, &mirror(t, &p64)));
        for i in 0..MlpEncoderParams::<NP, NE>::TENSORS {
            assert_close("dparam", g.tensor(i), &fdp[i], TOL_GRAD.0, TOL_GRAD.1);
        }
    }
}

// ---------------------------------------------------------------- init nets

const IE: usize = 6;
const IX: usize = 4;
const IH: usize = 9;

/// f64 mirror of one init net over its 7 tensors (wa, wb, b, w1, b1, w2, b2).
fn init64(t: &[Vec<f64>], code: &[f64], x0: &[f64]) -> Vec<f64> {
    let w: Vec<f64> = t[0].iter().chain(&t[1]).copied().collect();
    let x: Vec<f64> = code.iter().chain(x0).copied().collect();
    let mut a0 = dense64(&w, &t[2], &x);
    tanh_vec(&mut a0);
    let mut a1 = dense64(&t[3], &t[4], &a0);
    tanh_vec(&mut a1);
    dense64(&t[5], &t[6], &a1)
}

#[test]
fn init_net_vjp_matches_finite_differences() {
    for seed in 0..8 {
        let mut rng = Rng(seed);
        let mut params = InitNetParams::<IE, IX, IH>::zeros();
        rng.params(&mut params, 0.6);
        let net = params.view();
        let code: [f32; IE] = rng.array(1.0);
        let x0: [f32; IX] = rng.array(1.5);
        let r: [f32; IH] = rng.array(1.0);
        let mut tape = InitNetTape::zeros();
        let mut out = [0.0; IH];
        net.forward(&code, &x0, &mut tape, &mut out);
        let t = tensors64(&params);
        let (c64, x64) = (widen(&code), widen(&x0));
        assert_close("out", &out, &init64(&t, &c64, &x64), TOL_FWD.0, TOL_FWD.1);

        let (mut dcode, mut dx0) = ([f32::NAN; IE], [f32::NAN; IX]);
        let mut g = InitNetParams::zeros();
        net.vjp(
            &code,
            &x0,
            &tape,
            &r,
            Some(&mut dcode),
            Some(&mut dx0),
            Some(&mut g),
        );
        assert_close(
            "dcode",
            &dcode,
            &fd(&c64, FD_STEP, |c| proj(&r, &init64(&t, c, &x64))),
            TOL_GRAD.0,
            TOL_GRAD.1,
        );
        assert_close(
            "dx0",
            &dx0,
            &fd(&x64, FD_STEP, |x| proj(&r, &init64(&t, &c64, x))),
            TOL_GRAD.0,
            TOL_GRAD.1,
        );
        let fdp = fd_tensors(&t, FD_STEP, |t| proj(&r, &init64(t, &c64, &x64)));
        for i in 0..InitNetParams::<IE, IX, IH>::TENSORS {
            assert_close("dparam", g.tensor(i), &fdp[i], TOL_GRAD.0, TOL_GRAD.1);
        }
    }
}

#[test]
fn init_state_vjp_matches_finite_differences() {
    for seed in 0..4 {
        let mut rng = Rng(seed);
        let mut params = Box::new(InitStateParams::<IE, IX, IH>::zeros());
        rng.params(&mut *params, 0.6);
        let init = params.view();
        let code: [f32; IE] = rng.array(1.0);
        let x0: [f32; IX] = rng.array(1.5);
        let d = LstmState {
            h: rng.array(1.0),
            c: rng.array(1.0),
        };
        let mut tape = InitStateTape::zeros();
        let mut s0 = LstmState::zeros();
        init.forward(&code, &x0, &mut tape, &mut s0);
        let t = tensors64(&*params);
        let (c64, x64) = (widen(&code), widen(&x0));
        // Tensors 0..7 are the h net, 7..14 the c net.
        let loss = |t: &[Vec<f64>], c: &[f64], x: &[f64]| {
            proj(&d.h, &init64(&t[..7], c, x)) + proj(&d.c, &init64(&t[7..], c, x))
        };
        assert_close(
            "h0",
            &s0.h,
            &init64(&t[..7], &c64, &x64),
            TOL_FWD.0,
            TOL_FWD.1,
        );
        assert_close(
            "c0",
            &s0.c,
            &init64(&t[7..], &c64, &x64),
            TOL_FWD.0,
            TOL_FWD.1,
        );

        let (mut dcode, mut dx0) = ([f32::NAN; IE], [f32::NAN; IX]);
        let mut g = Box::new(InitStateParams::zeros());
        init.vjp(
            &code,
            &x0,
            &tape,
            &d,
            Some(&mut dcode),
            Some(&mut dx0),
            Some(&mut *g),
        );
        assert_close(
            "dcode",
            &dcode,
            &fd(&c64, FD_STEP, |c| loss(&t, c, &x64)),
            TOL_GRAD.0,
            TOL_GRAD.1,
        );
        assert_close(
            "dx0",
            &dx0,
            &fd(&x64, FD_STEP, |x| loss(&t, &c64, x)),
            TOL_GRAD.0,
            TOL_GRAD.1,
        );
        let fdp = fd_tensors(&t, FD_STEP, |t| loss(t, &c64, &x64));
        for i in 0..InitStateParams::<IE, IX, IH>::TENSORS {
            assert_close("dparam", g.tensor(i), &fdp[i], TOL_GRAD.0, TOL_GRAD.1);
        }

        // Without input adjoints, the parameter gradients are the same.
        let mut g2 = Box::new(InitStateParams::zeros());
        init.vjp(&code, &x0, &tape, &d, None, None, Some(&mut *g2));
        assert_eq!(g, g2);
    }
}
