//! `tfstl export` / `convert` / `inspect` / `rollout` on blobs of both encoder kinds:
//! byte-exact round trips through every export format, inspect's numbers, and rollout's CSV
//! against an independent f64 robustness of the coverage spec.

mod common;

use common::*;
use serde_json::Value;
use tfstl::controller::{ControllerState, controller_state_bytes};
use tfstl::footprint::{Abi, Shape};

// Tolerance table (absolute).
/// Robustness printed by `rollout` (f32 engine) vs the f64 brute force on the same states.
const RHO_TOL: f64 = 1e-4;

#[test]
fn export_then_convert_gives_the_same_bytes() {
    for (kind, bytes) in [("mlp", mlp_blob(1)), ("cnn", cnn_blob(2))] {
        let blob = Tmp::with(&format!("{kind}.tfw"), &bytes);
        for (to, layout, from, ext) in [
            ("safetensors", "tfstl", "safetensors", "safetensors"),
            ("safetensors", "pytorch", "pytorch", "safetensors"),
            ("json", "tfstl", "json", "json"),
        ] {
            let out = Tmp::new(&format!("{kind}-{layout}.{ext}"));
            ok(&[
                "export",
                blob.path(),
                "--to",
                to,
                "--layout",
                layout,
                "-o",
                out.path(),
            ]);
            let back = Tmp::new(&format!("{kind}-{layout}-back.tfw"));
            let msg = ok(&["convert", "--from", from, out.path(), "-o", back.path()]);
            assert!(msg.starts_with("wrote "), "{msg}");
            assert!(
                back.read() == bytes,
                "{kind} via {to}/{layout}: blob differs"
            );
        }
    }
}

#[test]
fn pytorch_export_uses_the_papers_keys_and_layouts() {
    let blob = Tmp::with("p.tfw", cnn_blob(3));
    let out = Tmp::new("p.safetensors");
    ok(&[
        "export",
        blob.path(),
        "--to",
        "safetensors",
        "--layout",
        "pytorch",
        "-o",
        out.path(),
    ]);
    let bytes = out.read();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let mut names = st.names();
    names.sort_unstable();
    assert!(names.contains(&"initialize_rnn_c.4.bias") && names.contains(&"cnn.1.running_var"));
    let shape = |n: &str| st.tensor(n).unwrap().shape().to_vec();
    assert_eq!(shape("lstm.weight_ih_l0"), [128, 4]);
    assert_eq!(shape("lstm.weight_hh_l0"), [128, 32]);
    assert_eq!(shape("initialize_rnn_h.0.weight"), [32, 8]);
    assert_eq!(shape("proj.0.weight"), [2, 32]);
    assert_eq!(shape("cnn.4.weight"), [1, 4, 8, 8]);
    assert_eq!(shape("stats.std"), [6]);
    let f = |n: &str| -> Vec<f32> {
        st.tensor(n)
            .unwrap()
            .data()
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
            .collect()
    };
    assert_eq!(f("stats.std"), [2.5, 5.0, 0.9, 1.1, 1.2, 0.15]);
    // PyTorch's weight_hh[gate * NH + j][k] is our w_hh[k][gate][j]: compare one entry
    // through the decoded model.
    let a = tfstl::weights::AlignedBlob::new(&blob.read());
    let d = tfstl::weights::decode::<
        tfstl::encoder::Cnn<4, 64, 4, 8, 17, 4, 2, 4>,
        32,
        4,
        256,
        16,
        16,
    >(a.bytes())
    .unwrap();
    let (gate, j, k) = (2, 5, 7);
    assert_eq!(
        f("lstm.weight_hh_l0")[(gate * 32 + j) * 32 + k],
        d.model.policy.lstm.w_hh[k][gate][j]
    );
    assert_eq!(f("proj.0.weight")[32 + 3], d.model.policy.head.w[3][1]);
    // initialize_rnn_h.0.weight[j] = [code weights (NE = 4), x0 weights (4)].
    let w0 = f("initialize_rnn_h.0.weight");
    assert_eq!(w0[3 * 8 + 1], d.model.init.h.l0.wa[1][3]);
    assert_eq!(w0[3 * 8 + 4 + 2], d.model.init.h.l0.wb[2][3]);
}

#[test]
fn inspect_shows_shapes_crcs_spec_parameters_and_memory() {
    let bytes = mlp_blob(4);
    let blob = Tmp::with("i.tfw", &bytes);
    let text = ok(&["inspect", blob.path()]);
    let hcrc = u32::from_le_bytes(bytes[40..44].try_into().unwrap());
    let bcrc = u32::from_le_bytes(bytes[36..40].try_into().unwrap());
    assert!(
        text.contains(&format!("header CRC    {hcrc:08x} ok")),
        "{text}"
    );
    assert!(
        text.contains(&format!("body CRC      {bcrc:08x} ok")),
        "{text}"
    );
    assert!(text.contains("NH 32, horizon T 55, code NE 16"), "{text}");
    assert!(
        text.contains(
            "spec          F G[0,8] (d_cov < 0 & V < 2) U F G (d_goal < 0 & V < 0.5) & G !(d_obs < 0)"
        ),
        "{text}"
    );
    assert!(text.contains("d_obs.centre_x += 0.5 · env[0]"), "{text}");
    // 1·16 + 16 + 16·16 + 16; (16 + 4)·32 + 32 + 2·(32·32 + 32); 4·128 + 32·128 + 2·128; 32·2 + 2.
    assert!(
        text.contains(
            "parameters    10802 total: encoder 304, init h 2784, init c 2784, lstm 4864, head 66"
        ),
        "{text}"
    );
    assert!(text.contains("typed decode  ok"), "{text}");

    let j: Value =
        serde_json::from_str(&ok(&["inspect", blob.path(), "--json", "--samples", "7"])).unwrap();
    assert_eq!(j["bytes"], bytes.len());
    assert_eq!(j["header_crc"]["ok"], true);
    assert_eq!(j["body_crc"]["stored"], format!("{bcrc:08x}"));
    assert_eq!(j["provenance"]["seed"], 11);
    assert_eq!(j["ram"]["samples"], 7);
    // The runtime's footprint of this blob's states (NH 32, T 55, M 7, 4 signals, 15 nodes)
    // on a 32-bit target, with the full tape and with the firmware's 7 checkpoints of 8; at
    // the host's width the same functions give the types' sizes.
    let shape = Shape::new(4, 2, 32, 55, 7, 4, 15);
    let ckpt = shape.with_checkpoints(7, 8);
    assert_eq!(
        j["ram"]["full_tape"]["controller_state"],
        controller_state_bytes(Abi::BITS32, &shape)
    );
    assert_eq!(j["ram"]["checkpointed_tape"]["checkpoints"], 7);
    assert_eq!(j["ram"]["checkpointed_tape"]["segment"], 8);
    assert_eq!(
        j["ram"]["checkpointed_tape"]["controller_state"],
        controller_state_bytes(Abi::BITS32, &ckpt)
    );
    assert_eq!(
        controller_state_bytes(Abi::NATIVE, &shape),
        size_of::<ControllerState<4, 2, 32, 55, 56, 7, 4, 15>>()
    );
    assert_eq!(
        controller_state_bytes(Abi::NATIVE, &ckpt),
        size_of::<ControllerState<4, 2, 32, 55, 56, 7, 4, 15, 7, 8>>()
    );
    assert_eq!(j["flash"]["blob"], bytes.len());
}

/// The coverage spec's exact robustness in f64 by brute force.
fn coverage_rho(states: &[[f64; 4]], x_cov: f64) -> f64 {
    let n = states.len();
    let dist = |s: &[f64; 4], c: (f64, f64), r: f64| (s[0] - c.0).hypot(s[1] - c.1) - r;
    let cov: Vec<f64> = states
        .iter()
        .map(|s| (-dist(s, (x_cov, 3.5), 2.0)).min(2.0 - s[3]))
        .collect();
    let goal: Vec<f64> = states
        .iter()
        .map(|s| (-dist(s, (5.0, 13.0), 1.0)).min(0.5 - s[3]))
        .collect();
    let obs: Vec<f64> = states
        .iter()
        .map(|s| dist(s, ((x_cov + 5.0) / 2.0, 9.0), 1.5))
        .collect();
    let min_over =
        |v: &[f64], a: usize, b: usize| v[a..=b].iter().copied().fold(f64::INFINITY, f64::min);
    let g8: Vec<f64> = (0..n)
        .map(|t| min_over(&cov, t, (t + 8).min(n - 1)))
        .collect();
    let fg8: Vec<f64> = (0..n)
        .map(|t| g8[t..].iter().copied().fold(f64::NEG_INFINITY, f64::max))
        .collect();
    let gg: Vec<f64> = (0..n).map(|t| min_over(&goal, t, n - 1)).collect();
    let fgg: Vec<f64> = (0..n)
        .map(|t| gg[t..].iter().copied().fold(f64::NEG_INFINITY, f64::max))
        .collect();
    let until = (0..n)
        .map(|t| fgg[t].min(min_over(&fg8, 0, t)))
        .fold(f64::NEG_INFINITY, f64::max);
    until.min(min_over(&obs, 0, n - 1))
}

/// States (f64) and controls of a rollout's CSV, and its rho.
fn parse_csv(out: &str) -> (Vec<[f64; 4]>, Vec<[f64; 2]>, f64) {
    let mut lines = out.lines();
    assert_eq!(lines.next(), Some("t,x,y,psi,V,a,delta"));
    let (mut xs, mut us, mut rho) = (vec![], vec![], None);
    for (i, l) in lines.enumerate() {
        let f: Vec<&str> = l.split(',').collect();
        if f[0] == "rho" {
            assert_eq!(f.len(), 2, "{l}");
            rho = Some(f[1].parse().unwrap());
            continue;
        }
        assert!(rho.is_none(), "rows after rho");
        assert_eq!((f.len(), f[0].parse::<usize>().unwrap()), (7, i), "{l}");
        let n = |k: usize| f[k].parse::<f64>().unwrap();
        xs.push([n(1), n(2), n(3), n(4)]);
        if f[5].is_empty() {
            assert!(f[6].is_empty(), "{l}");
        } else {
            us.push([n(5), n(6)]);
        }
    }
    assert_eq!(
        us.len() + 1,
        xs.len(),
        "the last row, and only it, has no controls"
    );
    (xs, us, rho.expect("rho line"))
}

#[test]
fn rollout_prints_the_episode_and_its_exact_robustness() {
    let blob = Tmp::with("r.tfw", mlp_blob(5));
    let w = blob.path();
    let base = [
        "rollout",
        "--weights",
        w,
        "--x0",
        "4.5,-3,1.3,0.8",
        "--env",
        "x_cov=5",
    ];
    let run = |extra: &[&str]| ok(&[&base[..], extra].concat());
    let tf = run(&[]);
    let (xs, us, rho) = parse_csv(&tf);
    assert_eq!((xs.len(), us.len()), (56, 55));
    assert_eq!(xs[0], [4.5, -3.0, 1.3, 0.8]);
    assert!(
        (rho - coverage_rho(&xs, 5.0)).abs() <= RHO_TOL,
        "{rho} vs {}",
        coverage_rho(&xs, 5.0)
    );
    for u in &us {
        assert!(
            (-3.0..=3.0).contains(&u[0]) && (-0.344..=0.344).contains(&(u[1] as f32)),
            "{u:?}"
        );
    }
    // Without disturbance the open-loop plan is what the closed loop does.
    assert_eq!(parse_csv(&run(&["--strategy", "open-loop"])).0, xs);
    // A seeded disturbance is reproducible and changes the trajectory; a file of zeros is zero.
    let s1 = run(&["--disturbance", "seed=3"]);
    assert_eq!(s1, run(&["--disturbance", "seed=3"]));
    assert_ne!(parse_csv(&s1).0, xs);
    let zeros = Tmp::with("w.csv", format!("a,delta\n{}", "0,0\n".repeat(55)));
    assert_eq!(
        run(&["--disturbance", &format!("file={}", zeros.path())]),
        tf
    );
    let (xs1, _, rho1) = parse_csv(&s1);
    assert!((rho1 - coverage_rho(&xs1, 5.0)).abs() <= RHO_TOL);
    // Fewer steps: a prefix of the same episode.
    let (xs10, us10, _) = parse_csv(&run(&["--steps", "10"]));
    assert_eq!((xs10.len(), us10.len()), (11, 10));
    assert_eq!(xs10[..], xs[..11]);
    // TF*-1 runs (adaptation on), from the same start.
    let (xa, _, rho_a) = parse_csv(&run(&["--strategy", "tfstar1", "--disturbance", "seed=3"]));
    assert_eq!(xa[0], xs[0]);
    assert!((rho_a - coverage_rho(&xa, 5.0)).abs() <= RHO_TOL);
    // The environment moves the regions, hence ρ, not the MLP-encoded controls alone.
    let (x7, _, rho7) = parse_csv(&ok(&[
        "rollout",
        "--weights",
        w,
        "--x0",
        "4.5,-3,1.3,0.8",
        "--env",
        "7",
    ]));
    assert!((rho7 - coverage_rho(&x7, 7.0)).abs() <= RHO_TOL);
}

#[test]
fn rollout_of_a_cnn_blob_reads_the_image_file() {
    let blob = Tmp::with("c.tfw", cnn_blob(6));
    let mut px = vec![1u8; 4 * 64 * 64];
    for (i, p) in px.iter_mut().enumerate() {
        if (i / 64 + i % 64) % 5 == 0 {
            *p = 0;
        }
    }
    let view =
        safetensors::tensor::TensorView::new(safetensors::Dtype::U8, vec![4, 64, 64], &px).unwrap();
    let img = Tmp::with(
        "img.safetensors",
        safetensors::serialize([("image", view)], None).unwrap(),
    );
    let args = [
        "rollout",
        "--weights",
        blob.path(),
        "--x0",
        "4.5,-3,1.3,0.8",
        "--env",
        "x_cov=5",
        "--image",
        img.path(),
    ];
    let (xs, _, rho) = parse_csv(&ok(&args));
    assert_eq!(xs.len(), 56);
    assert!((rho - coverage_rho(&xs, 5.0)).abs() <= RHO_TOL);
    // The same image as float32 gives the same episode.
    let f: Vec<u8> = px
        .iter()
        .flat_map(|&p| f32::from(p).to_le_bytes())
        .collect();
    let view =
        safetensors::tensor::TensorView::new(safetensors::Dtype::F32, vec![4, 64, 64], &f).unwrap();
    let img32 = Tmp::with(
        "img32.safetensors",
        safetensors::serialize([("image", view)], None).unwrap(),
    );
    let mut args32 = args;
    args32[8] = img32.path();
    assert_eq!(ok(&args32), ok(&args));
}
