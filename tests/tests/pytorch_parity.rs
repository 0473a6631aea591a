//! The network (`tfstl::nn`, `tfstl::encoder`) against PyTorch: fixtures written by
//! `tests/fixtures/gen_pytorch.py` (the paper's `STLCNNPolicy`, NH = 128, 4×480×480 image).
//! The closed-loop rollout recorded there is checked by the rollout module's tests.

use safetensors::{Dtype, SafeTensors};
use serde_json::Value;
use std::path::PathBuf;
use tfstl::encoder::{CnnParams, InitStateParams, InitStateTape, PaperCnn, PaperCnnScratch};
use tfstl::nn::{DenseParams, Gates, LstmParams, LstmState, ParamSet, act};

// Tolerance table for this file (absolute; every compared value is O(1)).
/// Any recorded PyTorch float32 value.
const TOL: f32 = 1e-4;

const NH: usize = 128;
const NX: usize = 4;
const NE: usize = 64;

fn fixture(name: &str) -> Vec<u8> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/pytorch")
        .join(name);
    std::fs::read(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// A float32 tensor with its shape.
fn tensor(st: &SafeTensors, name: &str, shape: &[usize]) -> Vec<f32> {
    let t = st.tensor(name).unwrap_or_else(|e| panic!("{name}: {e}"));
    assert_eq!(t.dtype(), Dtype::F32, "{name}");
    assert_eq!(t.shape(), shape, "{name}");
    t.data()
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect()
}

/// `[rows][cols]` → `[cols][rows]` (PyTorch's output-major weight → tfstl's input-major).
fn transpose(w: &[f32], rows: usize, cols: usize) -> Vec<f32> {
    (0..cols)
        .flat_map(|c| (0..rows).map(move |r| w[r * cols + c]))
        .collect()
}

fn vec_of(v: &Value) -> Vec<f32> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number") as f32)
        .collect()
}

fn rows_of(v: &Value) -> Vec<Vec<f32>> {
    v.as_array().expect("array").iter().map(vec_of).collect()
}

#[track_caller]
fn assert_close(what: &str, got: &[f32], want: &[f32]) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    let worst = got
        .iter()
        .zip(want)
        .map(|(g, w)| (g - w).abs())
        .fold(0.0, f32::max);
    assert!(worst <= TOL, "{what}: max |Δ| = {worst:e} > {TOL:e}");
}

struct Policy {
    cnn: CnnParams<4, 4, 8>,
    lstm: Box<LstmParams<NX, NH>>,
    init: Box<InitStateParams<NE, NX, NH>>,
    head: DenseParams<NH, 2>,
    mean: Vec<f32>,
    std: Vec<f32>,
}

fn init_net(st: &SafeTensors, prefix: &str, p: &mut tfstl::encoder::InitNetParams<NE, NX, NH>) {
    let w0 = transpose(
        &tensor(st, &format!("{prefix}.0.weight"), &[NH, NE + NX]),
        NH,
        NE + NX,
    );
    p.l0.wa.as_flattened_mut().copy_from_slice(&w0[..NE * NH]);
    p.l0.wb.as_flattened_mut().copy_from_slice(&w0[NE * NH..]);
    p.l0.b
        .copy_from_slice(&tensor(st, &format!("{prefix}.0.bias"), &[NH]));
    for (layer, idx) in [(&mut p.l1, 2), (&mut p.l2, 4)] {
        let w = tensor(st, &format!("{prefix}.{idx}.weight"), &[NH, NH]);
        layer
            .w
            .as_flattened_mut()
            .copy_from_slice(&transpose(&w, NH, NH));
        layer
            .b
            .copy_from_slice(&tensor(st, &format!("{prefix}.{idx}.bias"), &[NH]));
    }
}

fn load_policy() -> Policy {
    let bytes = fixture("policy.safetensors");
    let st = SafeTensors::deserialize(&bytes).expect("policy.safetensors");

    let mut cnn = CnnParams::<4, 4, 8>::zeros();
    for (i, (name, shape)) in [
        ("cnn.0.weight", &[4, 4, 8, 8][..]),
        ("cnn.0.bias", &[4]),
        ("cnn.1.weight", &[4]),
        ("cnn.1.bias", &[4]),
        ("cnn.1.running_mean", &[4]),
        ("cnn.1.running_var", &[4]),
        ("cnn.4.weight", &[1, 4, 8, 8]),
        ("cnn.4.bias", &[1]),
    ]
    .into_iter()
    .enumerate()
    {
        // CnnParams keeps PyTorch's layouts, in this ParamSet order.
        cnn.tensor_mut(i).copy_from_slice(&tensor(&st, name, shape));
    }

    let mut lstm = Box::new(LstmParams::<NX, NH>::zeros());
    let w_ih = tensor(&st, "lstm.weight_ih_l0", &[4 * NH, NX]);
    let w_hh = tensor(&st, "lstm.weight_hh_l0", &[4 * NH, NH]);
    lstm.tensor_mut(0)
        .copy_from_slice(&transpose(&w_ih, 4 * NH, NX));
    lstm.tensor_mut(1)
        .copy_from_slice(&transpose(&w_hh, 4 * NH, NH));
    lstm.tensor_mut(2)
        .copy_from_slice(&tensor(&st, "lstm.bias_ih_l0", &[4 * NH]));
    lstm.tensor_mut(3)
        .copy_from_slice(&tensor(&st, "lstm.bias_hh_l0", &[4 * NH]));

    let mut init = Box::new(InitStateParams::<NE, NX, NH>::zeros());
    init_net(&st, "initialize_rnn_h", &mut init.h);
    init_net(&st, "initialize_rnn_c", &mut init.c);

    let mut head = DenseParams::<NH, 2>::zeros();
    let w = tensor(&st, "proj.0.weight", &[2, NH]);
    head.w
        .as_flattened_mut()
        .copy_from_slice(&transpose(&w, 2, NH));
    head.b.copy_from_slice(&tensor(&st, "proj.0.bias", &[2]));

    Policy {
        cnn,
        lstm,
        init,
        head,
        mean: tensor(&st, "stats.mean", &[6]),
        std: tensor(&st, "stats.std", &[6]),
    }
}

fn expected() -> Value {
    serde_json::from_slice(&fixture("expected.json")).expect("expected.json")
}

fn arr<const N: usize>(v: &[f32]) -> [f32; N] {
    v.try_into().expect("length")
}

fn head(p: &Policy, h: &[f32; NH]) -> [f32; 2] {
    let mut y = [0.0; 2];
    p.head.view().forward(h, &mut y);
    act::tanh_in_place(&mut y);
    y
}

#[test]
fn cnn_code_matches_pytorch() {
    let p = load_policy();
    let bytes = fixture("image.safetensors");
    let st = SafeTensors::deserialize(&bytes).expect("image.safetensors");
    let t = st.tensor("image").expect("image");
    assert_eq!((t.dtype(), t.shape()), (Dtype::U8, &[4, 480, 480][..]));
    let mut image: Box<[[[u8; 480]; 480]; 4]> = vec![[[0u8; 480]; 480]; 4]
        .into_boxed_slice()
        .try_into()
        .expect("4 planes");
    image
        .as_flattened_mut()
        .as_flattened_mut()
        .copy_from_slice(t.data());

    let cnn: PaperCnn = p.cnn.view();
    let mut scratch = Box::new(PaperCnnScratch::zeros());
    let mut code = [0.0; NE];
    cnn.forward(&image, &mut scratch, &mut code);
    assert_close("code", &code, &vec_of(&expected()["code"]));
}

#[test]
fn initial_state_matches_pytorch() {
    let p = load_policy();
    let e = expected();
    let x0 = vec_of(&e["x0"]);
    let x0_std: Vec<f32> = (0..NX).map(|k| (x0[k] - p.mean[k]) / p.std[k]).collect();
    assert_close("x0_std", &x0_std, &vec_of(&e["x0_std"]));

    let mut tape = InitStateTape::zeros();
    let mut s0 = LstmState::zeros();
    p.init
        .view()
        .forward(&arr(&vec_of(&e["code"])), &arr(&x0_std), &mut tape, &mut s0);
    assert_close("h0", &s0.h, &vec_of(&e["h0"]));
    assert_close("c0", &s0.c, &vec_of(&e["c0"]));
}

#[test]
fn lstm_sequence_and_head_match_pytorch() {
    let p = load_policy();
    let e = expected();
    let lstm = p.lstm.view();
    let inputs = rows_of(&e["lstm_inputs"]);
    let (want_h, want_c, want_head) = (
        rows_of(&e["lstm_h"]),
        rows_of(&e["lstm_c"]),
        rows_of(&e["head"]),
    );
    assert_eq!(inputs.len(), 10);

    let mut s = LstmState {
        h: arr(&vec_of(&e["h0"])),
        c: arr(&vec_of(&e["c0"])),
    };
    let mut gates: Gates<NH> = [[0.0; NH]; 4];
    for t in 0..inputs.len() {
        lstm.step_in_place(&arr(&inputs[t]), &mut s, &mut gates);
        assert_close(&format!("h[{t}]"), &s.h, &want_h[t]);
        assert_close(&format!("c[{t}]"), &s.c, &want_c[t]);
        // The head from PyTorch's own h_t, so errors do not compound.
        assert_close(
            &format!("head[{t}]"),
            &head(&p, &arr(&want_h[t])),
            &want_head[t],
        );
    }
}
