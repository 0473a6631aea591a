//! `tfstl init` and `tfstl verify-latency` (host mode) as a user runs them: the blob decodes
//! with the right shapes, every tensor follows PyTorch's default initialisation, the committed
//! development blobs are what `tfstl init` makes, and bad input is one line with exit status 2.

use std::path::PathBuf;
use std::process::{Command, Output};
use tfstl::encoder::{CnnParams, MlpEncoder, MlpEncoderParams};
use tfstl::model::ModelParams;
use tfstl::nn::ParamSet;
use tfstl::weights::{AlignedBlob, decode};
use tfstl_tools::init::{EncoderChoice, InitOptions, init_blob, init_params};

fn tfstl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tfstl"))
        .args(args)
        .output()
        .expect("run tfstl")
}

fn repo(p: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..").join(p)
}

fn opts(nh: usize, encoder: EncoderChoice, seed: u64) -> InitOptions {
    InitOptions {
        task: "coverage".into(),
        nh,
        encoder,
        ne: None,
        image_side: None,
        seed,
        created: "2026-01-01".into(),
    }
}

#[test]
fn mlp_blob_decodes_with_its_shapes() {
    let bytes = init_blob(&opts(32, EncoderChoice::Mlp, 3)).unwrap();
    let blob = AlignedBlob::new(&bytes);
    let d = decode::<MlpEncoder<'_, 1, 16>, 32, 16, 16, 4, 2>(blob.bytes()).unwrap();
    assert_eq!(
        (d.header.key.nh, d.header.key.code, d.header.key.horizon),
        (32, 16, 55)
    );
    assert_eq!(d.model.config.formula.len(), 15);
    assert_eq!(d.model.config.adapt.samples, 4);
    assert_eq!(d.provenance.seed, 3);
    // Deterministic in the seed, different across seeds.
    assert_eq!(bytes, init_blob(&opts(32, EncoderChoice::Mlp, 3)).unwrap());
    assert_ne!(bytes, init_blob(&opts(32, EncoderChoice::Mlp, 4)).unwrap());
}

/// Every tensor is uniform within ±1/√fan_in (LSTM: ±1/√NH) and spreads over most of it.
#[test]
fn pytorch_default_bounds() {
    const NH: usize = 32;
    const NE: usize = 16;
    let p = init_params::<MlpEncoderParams<1, NE>, NH, NE>(MlpEncoderParams::zeros(), 9);
    let inv = |n: usize| 1.0 / (n as f32).sqrt();
    // In ParamSet order: enc.l0 (fan_in 1), enc.l1 (NE), init.{h,c}: l0 (NE + 4) ×3,
    // l1 (NH) ×2, l2 (NH) ×2; lstm ×4 (NH); head (NH) ×2.
    let mut bounds = vec![inv(1), inv(1), inv(NE), inv(NE)];
    for _ in 0..2 {
        bounds.extend([inv(NE + 4); 3]);
        bounds.extend([inv(NH); 4]);
    }
    bounds.extend([inv(NH); 6]);
    assert_eq!(
        bounds.len(),
        ModelParams::<MlpEncoderParams<1, NE>, NH, NE>::TENSORS
    );
    for (i, &b) in bounds.iter().enumerate() {
        let t = p.tensor(i);
        let max = t.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        assert!(max <= b, "tensor {i}: |v| up to {max} > bound {b}");
        if t.len() >= 32 {
            assert!(
                max > 0.8 * b,
                "tensor {i}: max {max} far below the bound {b}"
            );
        }
    }
}

#[test]
fn cnn_batchnorm_and_conv_bounds() {
    let p = init_params::<CnnParams<4, 4, 8>, 128, 64>(CnnParams::zeros(), 1);
    let e = &p.encoder;
    assert!(e.bn_weight.iter().all(|&v| v == 1.0) && e.bn_var.iter().all(|&v| v == 1.0));
    assert!(e.bn_bias.iter().all(|&v| v == 0.0) && e.bn_mean.iter().all(|&v| v == 0.0));
    let b1 = 1.0 / ((4 * 8 * 8) as f32).sqrt();
    assert!(
        e.conv1_w
            .as_flattened()
            .as_flattened()
            .as_flattened()
            .iter()
            .all(|v| v.abs() <= b1)
    );
    assert!(e.conv1_b.iter().all(|v| v.abs() <= b1));
    let b2 = 1.0 / ((4 * 8 * 8) as f32).sqrt();
    assert!(
        e.conv2_w
            .as_flattened()
            .as_flattened()
            .iter()
            .all(|v| v.abs() <= b2)
    );
}

/// The committed development blobs are exactly what `tfstl init` writes for them.
#[test]
fn dev_blobs_are_reproducible() {
    for nh in [32, 128] {
        let committed = std::fs::read(repo(&format!("weights/dev/coverage-h{nh}-init.tfw")))
            .expect("committed dev blob");
        assert_eq!(
            committed,
            init_blob(&opts(nh, EncoderChoice::Mlp, 1)).unwrap(),
            "NH {nh}"
        );
    }
}

#[test]
fn init_cli_bad_input_is_one_line_exit_2() {
    for args in [
        &["init", "--nh", "100", "-o", "/tmp/x.tfw"][..],
        &[
            "init",
            "--nh",
            "32",
            "--task",
            "parking",
            "-o",
            "/tmp/x.tfw",
        ],
        &["init", "--nh", "32", "--ne", "7", "-o", "/tmp/x.tfw"],
        &["init", "--nh", "32", "-o", "/nonexistent-dir/x.tfw"],
    ] {
        let out = tfstl(args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
    }
}

#[test]
fn verify_latency_host_runs_and_reports() {
    let w = repo("weights/dev/coverage-h32-init.tfw");
    let out = tfstl(&[
        "verify-latency",
        "--weights",
        w.to_str().unwrap(),
        "--episodes",
        "2",
        "--strategies",
        "tf,tfstar1",
        "--samples",
        "1",
        "--cores",
        "1",
        "--json",
    ]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["mode"], "host");
    assert_eq!(v["deadline_ms"], 500.0);
    let s = v["strategies"].as_array().unwrap();
    assert_eq!(s.len(), 2);
    assert_eq!(s[0]["step_us"]["n"], 110);
    assert_eq!(s[1]["strategy"], "tfstar1");
    assert_eq!(s[1]["samples"], 1);
    // An impossible deadline fails with exit status 1.
    let out = tfstl(&[
        "verify-latency",
        "--weights",
        w.to_str().unwrap(),
        "--episodes",
        "1",
        "--strategies",
        "tfstar1",
        "--samples",
        "1",
        "--deadline",
        "1us",
    ]);
    assert_eq!(out.status.code(), Some(1));
}

#[test]
fn verify_latency_bad_input_is_one_line_exit_2() {
    let w = repo("weights/dev/coverage-h32-init.tfw");
    let w = w.to_str().unwrap();
    for args in [
        &["verify-latency", "--weights", "/nonexistent.tfw"][..],
        &["verify-latency", "--weights", w, "--strategies", "fast"],
        &["verify-latency", "--weights", w, "--deadline", "-3ms"],
        &["verify-latency", "--weights", w, "--cores", "0"],
        &["verify-latency", "--weights", w, "--samples", "99"],
        &[
            "verify-latency",
            "--weights",
            w,
            "--qemu",
            "--firmware",
            "/nonexistent",
        ],
        &[
            "verify-latency",
            "--weights",
            w,
            "--qemu",
            "--firmware-features",
            "h128-full-gates,no such",
        ],
    ] {
        let out = tfstl(args);
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.lines().count(), 1, "{args:?}: {err}");
    }
}
