//! Closed-loop parity with PyTorch: the fixture's `STLCNNPolicy` (NH 128, CNN on a
//! 4×480×480 image), converted by `tfstl_tools::convert`, decoded by the runtime and run for
//! the fixture's 55 steps — through the controller (`Model::reset`, `Controller::step`, plant
//! `step(x, actuate(u, w))`) and through `Rollout::forward` — with zero and with the recorded
//! disturbance. Every state, control and applied control must match within 1e-4.

use safetensors::{Dtype, SafeTensors};
use serde_json::Value;
use std::path::PathBuf;
use tfstl::controller::{ControllerState, Strategy};
use tfstl::dynamics::Dynamics;
use tfstl::encoder::{PaperCnn, PaperCnnScratch};
use tfstl::nn::LstmState;
use tfstl::rollout::{GateTape, Rollout, Start, Tape};
use tfstl::weights::{AlignedBlob, decode};
use tfstl_tools::caps::{HOST_CAP, HOST_NS, HOST_NT};
use tfstl_tools::convert::{ConvertOptions, InputFormat, convert};

// Tolerance table (absolute; states are O(10), controls O(1)).
/// Any state, control or applied control against the recorded float32 value.
const TOL: f32 = 1e-4;

const T: usize = 55;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/pytorch")
        .join(name)
}

fn rows(v: &Value) -> Vec<Vec<f32>> {
    v.as_array()
        .expect("rows")
        .iter()
        .map(|r| {
            r.as_array()
                .expect("row")
                .iter()
                .map(|x| x.as_f64().expect("number") as f32)
                .collect()
        })
        .collect()
}

#[track_caller]
fn close(what: &str, got: &[f32], want: &[f32]) {
    assert_eq!(got.len(), want.len(), "{what}");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= TOL,
            "{what}[{i}]: {g} vs {w} (|Δ| {:e})",
            (g - w).abs()
        );
    }
}

/// The fixture converted as `tfstl convert --from pytorch policy.safetensors --task coverage`.
fn blob() -> Vec<u8> {
    let o = ConvertOptions {
        from: Some(InputFormat::Safetensors),
        input: fixture("policy.safetensors"),
        task: Some("coverage".into()),
        ..ConvertOptions::default()
    };
    convert(&o).unwrap().bytes
}

fn image() -> Box<[[[f32; 480]; 480]; 4]> {
    let bytes = std::fs::read(fixture("image.safetensors")).unwrap();
    let st = SafeTensors::deserialize(&bytes).unwrap();
    let t = st.tensor("image").unwrap();
    assert_eq!((t.dtype(), t.shape()), (Dtype::U8, &[4, 480, 480][..]));
    let mut img: Box<[[[f32; 480]; 480]; 4]> = vec![[[0.0f32; 480]; 480]; 4]
        .into_boxed_slice()
        .try_into()
        .unwrap();
    for (d, &s) in img
        .as_flattened_mut()
        .as_flattened_mut()
        .iter_mut()
        .zip(t.data())
    {
        *d = f32::from(s);
    }
    img
}

fn expected() -> Value {
    serde_json::from_slice(&std::fs::read(fixture("expected.json")).unwrap()).unwrap()
}

#[test]
fn controller_loop_matches_pytorch_with_and_without_disturbance() {
    let bytes = AlignedBlob::new(&blob());
    let d = decode::<PaperCnn, 128, 64, HOST_CAP, HOST_NS, HOST_NT>(bytes.bytes()).unwrap();
    let m = &d.model;
    let img = image();
    let e = expected();
    let x0: [f32; 4] = rows(&Value::Array(vec![e["rollout"]["x0"].clone()]))[0][..]
        .try_into()
        .unwrap();
    for run in ["nominal", "disturbed"] {
        let r = &e["rollout"][run];
        let (w, want_x, want_u, want_ua) = (
            rows(&r["w"]),
            rows(&r["states"]),
            rows(&r["controls"]),
            rows(&r["applied"]),
        );
        assert_eq!((w.len(), want_x.len()), (T, T + 1));
        let ctl = m.controller(Strategy::Tf);
        let mut st = Box::new(ControllerState::<4, 2, 128, T, 56, 4, HOST_NS, HOST_CAP>::new());
        let mut scratch = Box::new(PaperCnnScratch::zeros());
        m.reset(&ctl, &mut st, &[5.0], &img, &x0, 0, &mut scratch)
            .unwrap();
        let mut x = x0;
        close(&format!("{run} x[0]"), &x, &want_x[0]);
        for t in 0..T {
            let (u, _) = ctl.step(&mut st, &x).unwrap();
            let ua = m.config.dynamics.actuate(&u, &[w[t][0], w[t][1]]);
            close(&format!("{run} u[{t}]"), &u, &want_u[t]);
            close(&format!("{run} applied[{t}]"), &ua, &want_ua[t]);
            x = m.config.dynamics.step(&x, &ua);
            close(&format!("{run} x[{}]", t + 1), &x, &want_x[t + 1]);
        }
    }
}

#[test]
fn rollout_forward_matches_pytorch_with_and_without_disturbance() {
    let bytes = AlignedBlob::new(&blob());
    let d = decode::<PaperCnn, 128, 64, HOST_CAP, HOST_NS, HOST_NT>(bytes.bytes()).unwrap();
    let m = &d.model;
    let img = image();
    let e = expected();
    let x0 = [4.5, -3.0, 1.3, 0.8];
    let mut scratch = Box::new(PaperCnnScratch::zeros());
    let mut tape0 = tfstl::encoder::InitStateTape::zeros();
    let mut init = LstmState::zeros();
    m.initial_state(&img, &x0, &mut scratch, &mut tape0, &mut init);
    let rollout = Rollout {
        policy: &m.policy,
        dynamics: &m.config.dynamics,
    };
    for run in ["nominal", "disturbed"] {
        let r = &e["rollout"][run];
        let w: Vec<[f32; 2]> = rows(&r["w"]).iter().map(|v| [v[0], v[1]]).collect();
        let (want_x, want_u) = (rows(&r["states"]), rows(&r["controls"]));
        let mut tape = Box::new(Tape::<4, 2, 128, T, 56>::new());
        rollout
            .forward(
                m.policy.head,
                Start::Initial { x: x0, init: &init },
                &w,
                None,
                &mut tape,
                None::<&mut GateTape<128, 0>>,
            )
            .unwrap();
        for (k, x) in tape.states().iter().enumerate() {
            close(&format!("{run} x[{k}]"), x, &want_x[k]);
        }
        for k in 0..T {
            close(
                &format!("{run} u[{k}]"),
                &tape.control(k).unwrap(),
                &want_u[k],
            );
        }
    }
}
