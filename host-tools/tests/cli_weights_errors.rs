//! Bad files and arguments for `convert`, `export`, `inspect` and `rollout`: every one is a
//! single `error: ` line on stderr, exit status 2, nothing on stdout, never a panic.

mod common;

use common::*;
use safetensors::Dtype;
use safetensors::tensor::TensorView;

/// A safetensors file of float32 tensors `(name, shape, value)` (every element `value`).
fn st_file(name: &str, tensors: &[(&str, Vec<usize>, f32)]) -> Tmp {
    let data: Vec<Vec<u8>> = tensors
        .iter()
        .map(|(_, s, v)| {
            let n: usize = s.iter().product();
            (0..n).flat_map(|_| v.to_le_bytes()).collect()
        })
        .collect();
    let views: Vec<(String, TensorView)> = tensors
        .iter()
        .zip(&data)
        .map(|((n, s, _), d)| {
            (
                (*n).to_owned(),
                TensorView::new(Dtype::F32, s.clone(), d).unwrap(),
            )
        })
        .collect();
    Tmp::with(name, safetensors::serialize(views, None).unwrap())
}

/// The paper-layout keys of an NH-`nh` CNN model with NE 64, all 0.1.
fn paper_keys(nh: usize) -> Vec<(&'static str, Vec<usize>, f32)> {
    let mut v: Vec<(&'static str, Vec<usize>, f32)> = vec![
        ("cnn.0.weight", vec![4, 4, 8, 8], 0.1),
        ("cnn.0.bias", vec![4], 0.1),
        ("cnn.1.weight", vec![4], 0.1),
        ("cnn.1.bias", vec![4], 0.1),
        ("cnn.1.running_mean", vec![4], 0.1),
        ("cnn.1.running_var", vec![4], 0.1),
        ("cnn.4.weight", vec![1, 4, 8, 8], 0.1),
        ("cnn.4.bias", vec![1], 0.1),
        ("lstm.weight_ih_l0", vec![4 * nh, 4], 0.1),
        ("lstm.weight_hh_l0", vec![4 * nh, nh], 0.1),
        ("lstm.bias_ih_l0", vec![4 * nh], 0.1),
        ("lstm.bias_hh_l0", vec![4 * nh], 0.1),
        ("proj.0.weight", vec![2, nh], 0.1),
        ("proj.0.bias", vec![2], 0.1),
        ("stats.mean", vec![6], 0.0),
        ("stats.std", vec![6], 1.0),
    ];
    for net in ["initialize_rnn_h", "initialize_rnn_c"] {
        let leak = |s: String| -> &'static str { Box::leak(s.into_boxed_str()) };
        v.push((leak(format!("{net}.0.weight")), vec![nh, 68], 0.1));
        v.push((leak(format!("{net}.0.bias")), vec![nh], 0.1));
        for i in [2, 4] {
            v.push((leak(format!("{net}.{i}.weight")), vec![nh, nh], 0.1));
            v.push((leak(format!("{net}.{i}.bias")), vec![nh], 0.1));
        }
    }
    v
}

#[test]
fn bad_blobs() {
    let good = mlp_blob(1);
    let missing = "/nonexistent/w.tfw";
    let empty = Tmp::with("empty.tfw", b"");
    let noise = Tmp::with("noise.tfw", vec![0x5a; 300]);
    let short = Tmp::with("short.tfw", &good[..good.len() - 7]);
    let mut flipped = good.clone();
    flipped[1000] ^= 4;
    let flipped = Tmp::with("flipped.tfw", flipped);
    let long = Tmp::with("long.tfw", [&good[..], b"xyz"].concat());
    let cases: [(&str, &str); 6] = [
        (missing, "cannot read"),
        (empty.path(), "truncated blob: 48 bytes needed, 0 present"),
        (noise.path(), "not a tfstl weights blob (bad magic)"),
        (short.path(), "truncated blob"),
        (flipped.path(), "blob body checksum mismatch"),
        (long.path(), "3 unexpected bytes after the blob body"),
    ];
    for (path, want) in cases {
        let e = fails(&["inspect", path], want);
        assert!(e.contains(path), "{e}");
        fails(
            &[
                "export",
                path,
                "--to",
                "json",
                "-o",
                "/tmp/never-written.json",
            ],
            want,
        );
        fails(
            &["rollout", "--weights", path, "--x0", "4.5,-3,1.3,0.8"],
            want,
        );
    }
}

#[test]
fn pytorch_shape_mismatches_are_all_named_at_once() {
    let mut keys = paper_keys(128);
    for k in keys.iter_mut() {
        if k.0 == "lstm.weight_hh_l0" {
            k.1 = vec![512, 64];
        }
        if k.0 == "initialize_rnn_c.2.bias" {
            k.1 = vec![100];
        }
    }
    keys.retain(|k| k.0 != "proj.0.bias");
    keys.push(("optimizer.step", vec![1], 0.0));
    let f = st_file("model.safetensors", &keys);
    let e = fails(
        &[
            "convert",
            "--from",
            "pytorch",
            f.path(),
            "-o",
            "/tmp/never.tfw",
        ],
        "lstm.weight_hh_l0",
    );
    for want in [
        "model.safetensors: ",
        "lstm.weight_hh_l0 has shape [512, 64], expected [512, 128] (NH = 128 from lstm.weight_ih_l0)",
        "initialize_rnn_c.2.bias has shape [100], expected [128] (NH = 128 from lstm.weight_ih_l0)",
        "proj.0.bias is missing (expected shape [2])",
        "unexpected tensor optimizer.step",
    ] {
        assert!(e.contains(want), "`{e}` lacks `{want}`");
    }
    // The init nets' width names where NE came from.
    let mut keys = paper_keys(64);
    for k in keys.iter_mut() {
        if k.0 == "initialize_rnn_h.0.weight" {
            k.1 = vec![64, 20];
        }
    }
    let f = st_file("m2.safetensors", &keys);
    fails(
        &[
            "convert",
            "--from",
            "pytorch",
            f.path(),
            "-o",
            "/tmp/never.tfw",
        ],
        "initialize_rnn_h.0.weight has shape [64, 20], expected [64, 68] (NH = 64 from lstm.weight_ih_l0, NE = 64 from the CNN on 480-pixel images)",
    );
    // Unsupported hidden size: a clear message naming what is supported.
    let f = st_file("m3.safetensors", &paper_keys(48));
    let conv = |extra: &[&str], want: &str| {
        let mut a = vec![
            "convert",
            "--from",
            "pytorch",
            f.path(),
            "-o",
            "/tmp/never.tfw",
        ];
        a.extend_from_slice(extra);
        fails(&a, want);
    };
    conv(
        &["--task", "coverage"],
        "unsupported model shape (NH = 48, encoder CNN 4×480×480",
    );
    conv(&[], "no task: pass --task NAME|FILE.toml");
    conv(
        &["--task", "nosuch.toml"],
        "--task: nosuch.toml: cannot read",
    );
    // A task file whose spec does not parse.
    let toml = tfstl_tools::task::COVERAGE_TOML.replace("G !obs\"", "G !obs &\"");
    assert_ne!(toml, tfstl_tools::task::COVERAGE_TOML);
    let task = Tmp::with("bad-spec.toml", toml);
    let f32s = st_file("m4.safetensors", &paper_keys(32));
    fails(
        &[
            "convert",
            "--from",
            "pytorch",
            f32s.path(),
            "--task",
            task.path(),
            "-o",
            "/tmp/never.tfw",
        ],
        "bad-spec.toml",
    );
    // Statistics: required with --task when the file has none; --stats supplies them.
    let mut keys = paper_keys(32);
    keys.retain(|k| !k.0.starts_with("stats."));
    let f = st_file("nostats.safetensors", &keys);
    let base = [
        "convert",
        "--from",
        "pytorch",
        f.path(),
        "--task",
        "coverage",
    ];
    fails(
        &[&base[..], &["-o", "/tmp/never.tfw"]].concat(),
        "no standardisation statistics",
    );
    let stats = Tmp::with(
        "stats.json",
        r#"{"mean": [5, 4.5, 1.57, 1.6, 0, 0], "std": [2.5, 5, 0.9, 1.1, 1.2, 0.15]}"#,
    );
    let out = Tmp::new("withstats.tfw");
    ok(&[&base[..], &["--stats", stats.path(), "-o", out.path()]].concat());
    assert!(
        ok(&["inspect", out.path()])
            .contains("state mean [5, 4.5, 1.57, 1.6] std [2.5, 5, 0.9, 1.1]")
    );
}

#[test]
fn bad_tensor_files() {
    let garbage = Tmp::with(
        "g.safetensors",
        b"\x10\x00\x00\x00\x00\x00\x00\x00{not json}      ",
    );
    fails(
        &[
            "convert",
            "--from",
            "pytorch",
            garbage.path(),
            "-o",
            "/tmp/never.tfw",
        ],
        "not a safetensors file",
    );
    let half: Vec<u8> = vec![0; 8];
    let view = TensorView::new(Dtype::F16, vec![4], &half).unwrap();
    let f16 = Tmp::with(
        "h.safetensors",
        safetensors::serialize([("lstm.weight_ih_l0", view)], None).unwrap(),
    );
    fails(
        &[
            "convert",
            "--from",
            "pytorch",
            f16.path(),
            "-o",
            "/tmp/never.tfw",
        ],
        "lstm.weight_ih_l0 is f16, expected float32",
    );
    let none = st_file("none.safetensors", &[("x", vec![1], 0.0)]);
    fails(
        &[
            "convert",
            "--from",
            "safetensors",
            none.path(),
            "-o",
            "/tmp/never.tfw",
        ],
        "cannot infer NH",
    );
    // Our names, one tensor misshapen and one missing: both named.
    let blob = Tmp::with("b.tfw", mlp_blob(2));
    let st = Tmp::new("ours.safetensors");
    ok(&[
        "export",
        blob.path(),
        "--to",
        "safetensors",
        "-o",
        st.path(),
    ]);
    let bytes = st.read();
    let parsed = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let (_, meta) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
    let mut views: Vec<(String, TensorView)> = parsed
        .tensors()
        .into_iter()
        .filter(|(n, _)| n != "head.b")
        .collect();
    let wrong = vec![0u8; 4 * 5];
    for v in views.iter_mut() {
        if v.0 == "enc.l1.b" {
            v.1 = TensorView::new(Dtype::F32, vec![5], &wrong).unwrap();
        }
    }
    let edited = Tmp::with(
        "edited.safetensors",
        safetensors::serialize(views, meta.metadata().clone()).unwrap(),
    );
    let e = fails(
        &[
            "convert",
            "--from",
            "safetensors",
            edited.path(),
            "-o",
            "/tmp/never.tfw",
        ],
        "head.b is missing",
    );
    assert!(
        e.contains(
            "enc.l1.b has shape [5], expected [16] (NH = 32 from lstm.w_hh, NE = 16 from enc.l0.w)"
        ),
        "{e}"
    );
}

#[test]
fn bad_json_documents_and_specs() {
    let blob = Tmp::with("j.tfw", mlp_blob(3));
    let js = Tmp::new("j.json");
    ok(&["export", blob.path(), "--to", "json", "-o", js.path()]);
    let text = String::from_utf8(js.read()).unwrap();
    let conv = |name: &str, body: &str, want: &str| {
        let f = Tmp::with(name, body);
        fails(
            &[
                "convert",
                "--from",
                "json",
                f.path(),
                "-o",
                "/tmp/never.tfw",
            ],
            want,
        );
    };
    conv(
        "syntax.json",
        &text[..text.len() / 2],
        "not a tfstl JSON weights document",
    );
    conv(
        "fmt.json",
        &text.replacen("\"tfstl-weights\"", "\"other\"", 1),
        "`format` is \"other\"",
    );
    conv(
        "ver.json",
        &text.replacen("\"version\": 1", "\"version\": 2", 1),
        "document version 2 is not supported",
    );
    conv(
        "field.json",
        &text.replacen("\"horizon\"", "\"horizont\"", 1),
        "unknown field `horizont`",
    );
    conv(
        "spec.json",
        &text.replacen("\"spec\": \"F G[0,8]", "\"spec\": \"F G[8,0]", 1),
        "spec:",
    );
    conv(
        "spec2.json",
        &text.replacen("\"spec\": \"F G[0,8]", "\"spec\": \"F G[0,9]", 1),
        "`spec` and `config.formula` disagree",
    );
    conv(
        "unknown.json",
        &text.replacen(
            "\"spec\": \"F G[0,8] (d_cov",
            "\"spec\": \"F G[0,8] (d_cav",
            1,
        ),
        "spec:",
    );
    conv(
        "inf.json",
        &text.replacen("\"dt\": 0.5", "\"dt\": 1e999", 1),
        "",
    );
    conv(
        "nan.json",
        &text.replacen("\"lr\": 0.001", "\"lr\": -1", 1),
        "config: adaptation",
    );
    conv(
        "data.json",
        &text.replacen(
            "\"name\":\"head.b\",\"shape\":[2]",
            "\"name\":\"head.b\",\"shape\":[3]",
            1,
        ),
        "head.b has shape [3], expected [2]",
    );
    let bad_stats = Tmp::with("s.json", r#"{"mean": [1, 2], "std": []}"#);
    let f = Tmp::with("ok.json", &text);
    fails(
        &[
            "convert",
            "--from",
            "json",
            f.path(),
            "--stats",
            bad_stats.path(),
            "-o",
            "/tmp/never.tfw",
        ],
        "not a stats file",
    );
    let zero_std = Tmp::with("z.json", r#"{"mean": [0,0,0,0,0,0], "std": [1,1,0,1,1,1]}"#);
    fails(
        &[
            "convert",
            "--from",
            "json",
            f.path(),
            "--stats",
            zero_std.path(),
            "-o",
            "/tmp/never.tfw",
        ],
        "configuration: input.std is out of range",
    );
}

#[test]
fn bad_rollout_inputs() {
    let mlp = Tmp::with("m.tfw", mlp_blob(4));
    let custom = Tmp::with("u.tfw", custom_mlp_blob(4));
    let cnn = Tmp::with("c.tfw", cnn_blob(5));
    let custom_cnn = Tmp::with("uc.tfw", cnn_blob_for(5, &custom_config()));
    let r = |w: &Tmp, extra: &[&str], want: &str| {
        let mut a = vec!["rollout", "--weights", w.path(), "--x0", "4.5,-3,1.3,0.8"];
        a.extend_from_slice(extra);
        fails(&a, want);
    };
    r(
        &mlp,
        &["--env", "foo=5"],
        "--env: unknown parameter `foo` (this blob's: x_cov)",
    );
    r(
        &mlp,
        &[],
        "--env: the environment has 1 parameter(s) (x_cov), 0 given",
    );
    r(
        &mlp,
        &["--env", "x_cov=5,x_cov=6"],
        "--env: `x_cov` given twice",
    );
    r(
        &mlp,
        &["--env", "x_cov=5,7"],
        "--env: give every value as NAME=VALUE, or none",
    );
    // A blob whose task is not built in: generic names, or the names of --task.
    r(
        &custom,
        &["--env", "x_cov=5"],
        "--env: unknown parameter `x_cov` (this blob's: env0)",
    );
    let custom_ok = [
        "rollout",
        "--weights",
        custom.path(),
        "--x0",
        "4.5,-3,1.3,0.8",
    ];
    ok(&[&custom_ok[..], &["--env", "env0=5"]].concat());
    ok(&[&custom_ok[..], &["--env", "x_cov=5", "--task", "coverage"]].concat());
    r(
        &custom,
        &["--env", "x_cov=5", "--task", "nosuchtask"],
        "--task: nosuchtask: unknown task",
    );
    r(
        &mlp,
        &["--env", "x_cov=5", "--steps", "0"],
        "--steps 0: must be between 1 and the blob's horizon 55",
    );
    r(&mlp, &["--env", "x_cov=5", "--steps", "56"], "--steps 56");
    r(
        &mlp,
        &["--env", "x_cov=5", "--strategy", "tfstar0"],
        "expected open-loop, tf or tfstarN",
    );
    r(
        &mlp,
        &["--env", "x_cov=5", "--disturbance", "seed=-1"],
        "is not a seed",
    );
    r(&mlp, &["--env", "x_cov=nan"], "expected NAME=VALUE");
    let bad_x0 = [
        "rollout",
        "--weights",
        mlp.path(),
        "--x0",
        "1,2,3",
        "--env",
        "5",
    ];
    fails(&bad_x0, "expected four finite numbers");
    let out_of_range = [
        "rollout",
        "--weights",
        mlp.path(),
        "--x0",
        "4.5,-3,1.3,9",
        "--env",
        "5",
    ];
    fails(&out_of_range, "cannot start the episode: initial state");
    // Disturbance CSV.
    let w = |name: &str, text: &str| Tmp::with(name, text);
    let short = w("short.csv", "a,delta\n0,0\n");
    r(
        &mlp,
        &[
            "--env",
            "5",
            "--disturbance",
            &format!("file={}", short.path()),
        ],
        "1 rows, the rollout needs 55",
    );
    let cols = w("cols.csv", "a,b\n0,0\n");
    r(
        &mlp,
        &[
            "--env",
            "5",
            "--disturbance",
            &format!("file={}", cols.path()),
        ],
        "needs columns `a` and `delta`",
    );
    let nan = w("nan.csv", "a,delta\n0,x\n");
    r(
        &mlp,
        &[
            "--env",
            "5",
            "--disturbance",
            &format!("file={}", nan.path()),
        ],
        ":2: column `delta`: expected a number, found `x`",
    );
    // Images.
    let img = Tmp::with(
        "img.safetensors",
        safetensors::serialize(
            [(
                "image",
                TensorView::new(Dtype::U8, vec![4, 32, 32], &[0u8; 4096]).unwrap(),
            )],
            None,
        )
        .unwrap(),
    );
    r(
        &cnn,
        &["--env", "5", "--image", img.path()],
        "image has shape [4, 32, 32], the blob's CNN reads [4, 64, 64]",
    );
    let other = Tmp::with(
        "other.safetensors",
        safetensors::serialize(
            [(
                "picture",
                TensorView::new(Dtype::U8, vec![1], &[0u8]).unwrap(),
            )],
            None,
        )
        .unwrap(),
    );
    r(
        &cnn,
        &["--env", "5", "--image", other.path()],
        "has no tensor named `image`",
    );
    let junk = Tmp::with("junk.safetensors", b"junk");
    r(
        &cnn,
        &["--env", "5", "--image", junk.path()],
        "not a safetensors file",
    );
    r(
        &custom_cnn,
        &["--env", "5"],
        "pass --image IMG.safetensors or --task FILE.toml",
    );
    r(
        &mlp,
        &["--env", "5", "--image", img.path()],
        "--image is for CNN blobs",
    );
    // A blob whose shapes this build lacks (the golden tiny model, NH 4).
    let tiny = fixture("../../golden/tiny.tfw");
    let tiny = tiny.to_str().unwrap();
    fails(
        &[
            "rollout",
            "--weights",
            tiny,
            "--x0",
            "4.5,-3,1.3,0.8",
            "--env",
            "5",
        ],
        "unsupported model shape (NH = 4",
    );
    assert!(ok(&["inspect", tiny]).contains("typed decode  unsupported model shape"));
}
