//! Every error message of `convert`, `export`, `inspect` and `rollout` for bad files and
//! arguments, as snapshot cases: `tests/cmd/errors.md` lists each command with its exit status
//! and the one `error: ` line it prints (a reviewer reads them all there). This test writes the
//! files those commands read into `tests/cmd/errors.in/` (git-ignored; made from the test
//! blobs of `common`), then runs the cases with trycmd. After a deliberate change of a message,
//! `TRYCMD=overwrite cargo test -p tfstl-tools --test cli_errors` rewrites the snapshots.

mod common;

use common::*;
use safetensors::Dtype;
use safetensors::tensor::TensorView;
use std::path::{Path, PathBuf};

/// A safetensors file of float32 tensors `(name, shape, value)` (every element `value`).
fn st_bytes(tensors: &[(&str, Vec<usize>, f32)]) -> Vec<u8> {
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
    safetensors::serialize(views, None).unwrap()
}

/// The paper-layout keys of an NH-`nh` CNN model with NE 64, all 0.1.
fn paper_keys(nh: usize) -> Vec<(String, Vec<usize>, f32)> {
    let mut v: Vec<(String, Vec<usize>, f32)> = [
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
    ]
    .into_iter()
    .map(|(n, s, x)| (n.to_owned(), s, x))
    .collect();
    for net in ["initialize_rnn_h", "initialize_rnn_c"] {
        v.push((format!("{net}.0.weight"), vec![nh, 68], 0.1));
        v.push((format!("{net}.0.bias"), vec![nh], 0.1));
        for i in [2, 4] {
            v.push((format!("{net}.{i}.weight"), vec![nh, nh], 0.1));
            v.push((format!("{net}.{i}.bias"), vec![nh], 0.1));
        }
    }
    v
}

fn paper_file(keys: &[(String, Vec<usize>, f32)]) -> Vec<u8> {
    let k: Vec<(&str, Vec<usize>, f32)> = keys
        .iter()
        .map(|(n, s, x)| (n.as_str(), s.clone(), *x))
        .collect();
    st_bytes(&k)
}

fn image_file(name: &str, dtype: Dtype, shape: Vec<usize>, data: &[u8]) -> Vec<u8> {
    safetensors::serialize([(name, TensorView::new(dtype, shape, data).unwrap())], None).unwrap()
}

/// Writes every file `tests/cmd/errors.md` reads into `dir`.
fn write_fixtures(dir: &Path) {
    let _ = std::fs::remove_dir_all(dir);
    std::fs::create_dir_all(dir).unwrap();
    let put = |name: &str, bytes: &[u8]| std::fs::write(dir.join(name), bytes).unwrap();
    let path = |name: &str| dir.join(name).to_str().unwrap().to_owned();

    // Blobs: damaged copies of a good one.
    let good = mlp_blob(1);
    put("empty.tfw", b"");
    put("noise.tfw", &[0x5a; 300]);
    put("short.tfw", &good[..good.len() - 7]);
    let mut flipped = good.clone();
    flipped[1000] ^= 4;
    put("flipped.tfw", &flipped);
    put("long.tfw", &[&good[..], b"xyz"].concat());

    // PyTorch files: misshapen, missing and unexpected tensors; an unsupported hidden size.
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
    keys.push(("optimizer.step".into(), vec![1], 0.0));
    put("model.safetensors", &paper_file(&keys));
    let mut keys = paper_keys(64);
    for k in keys.iter_mut() {
        if k.0 == "initialize_rnn_h.0.weight" {
            k.1 = vec![64, 20];
        }
    }
    put("m2.safetensors", &paper_file(&keys));
    put("m3.safetensors", &paper_file(&paper_keys(48)));
    put("m4.safetensors", &paper_file(&paper_keys(32)));
    let toml = tfstl_tools::task::COVERAGE_TOML.replace("G !obs\"", "G !obs &\"");
    assert_ne!(toml, tfstl_tools::task::COVERAGE_TOML);
    put("bad-spec.toml", toml.as_bytes());
    let mut keys = paper_keys(32);
    keys.retain(|k| !k.0.starts_with("stats."));
    put("nostats.safetensors", &paper_file(&keys));

    // Tensor files that are not what they claim.
    put(
        "g.safetensors",
        b"\x10\x00\x00\x00\x00\x00\x00\x00{not json}      ",
    );
    put(
        "h.safetensors",
        &image_file("lstm.weight_ih_l0", Dtype::F16, vec![4], &[0; 8]),
    );
    put("none.safetensors", &st_bytes(&[("x", vec![1], 0.0)]));
    // Our names, one tensor misshapen and one missing.
    put("b.tfw", &mlp_blob(2));
    ok(&[
        "export",
        &path("b.tfw"),
        "--to",
        "safetensors",
        "-o",
        &path("ours.safetensors"),
    ]);
    let bytes = std::fs::read(dir.join("ours.safetensors")).unwrap();
    let parsed = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    let (_, meta) = safetensors::SafeTensors::read_metadata(&bytes).unwrap();
    let wrong = vec![0u8; 4 * 5];
    let views: Vec<(String, TensorView)> = parsed
        .tensors()
        .into_iter()
        .filter(|(n, _)| n != "head.b")
        .map(|(n, v)| match n.as_str() {
            "enc.l1.b" => (n, TensorView::new(Dtype::F32, vec![5], &wrong).unwrap()),
            _ => (n, v),
        })
        .collect();
    put(
        "edited.safetensors",
        &safetensors::serialize(views, meta.metadata().clone()).unwrap(),
    );

    // JSON documents: one edit each of a good export.
    put("j.tfw", &mlp_blob(3));
    ok(&[
        "export",
        &path("j.tfw"),
        "--to",
        "json",
        "-o",
        &path("ok.json"),
    ]);
    let text = std::fs::read_to_string(dir.join("ok.json")).unwrap();
    let edits: [(&str, String); 10] = [
        ("syntax.json", text[..text.len() / 2].to_owned()),
        (
            "fmt.json",
            text.replacen("\"tfstl-weights\"", "\"other\"", 1),
        ),
        (
            "ver.json",
            text.replacen("\"version\": 1", "\"version\": 2", 1),
        ),
        (
            "field.json",
            text.replacen("\"horizon\"", "\"horizont\"", 1),
        ),
        (
            "spec.json",
            text.replacen("\"spec\": \"F G[0,8]", "\"spec\": \"F G[8,0]", 1),
        ),
        (
            "spec2.json",
            text.replacen("\"spec\": \"F G[0,8]", "\"spec\": \"F G[0,9]", 1),
        ),
        (
            "unknown.json",
            text.replacen(
                "\"spec\": \"F G[0,8] (d_cov",
                "\"spec\": \"F G[0,8] (d_cav",
                1,
            ),
        ),
        ("inf.json", text.replacen("\"dt\": 0.5", "\"dt\": 1e999", 1)),
        ("nan.json", text.replacen("\"lr\": 0.001", "\"lr\": -1", 1)),
        (
            "data.json",
            text.replacen(
                "\"name\":\"head.b\",\"shape\":[2]",
                "\"name\":\"head.b\",\"shape\":[3]",
                1,
            ),
        ),
    ];
    for (name, body) in &edits {
        assert_ne!(*body, text, "{name}: the edit did not apply");
        put(name, body.as_bytes());
    }
    put("s.json", br#"{"mean": [1, 2], "std": []}"#);
    put(
        "z.json",
        br#"{"mean": [0,0,0,0,0,0], "std": [1,1,0,1,1,1]}"#,
    );

    // Rollout inputs.
    put("m.tfw", &mlp_blob(4));
    put("u.tfw", &custom_mlp_blob(4));
    put("c.tfw", &cnn_blob(5));
    put("uc.tfw", &cnn_blob_for(5, &custom_config()));
    put("short.csv", b"a,delta\n0,0\n");
    put("cols.csv", b"a,b\n0,0\n");
    put("nan.csv", b"a,delta\n0,x\n");
    put(
        "img.safetensors",
        &image_file("image", Dtype::U8, vec![4, 32, 32], &[0; 4096]),
    );
    put(
        "other.safetensors",
        &image_file("picture", Dtype::U8, vec![1], &[0]),
    );
    put("junk.safetensors", b"junk");
    // The golden tiny model (NH 4): a shape this build lacks.
    std::fs::copy(fixture("../../golden/tiny.tfw"), dir.join("tiny.tfw")).unwrap();
}

fn cases_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/cmd")
}

#[test]
fn error_messages() {
    write_fixtures(&cases_dir().join("errors.in"));
    trycmd::TestCases::new()
        .register_bin("tfstl", PathBuf::from(env!("CARGO_BIN_EXE_tfstl")))
        .case(cases_dir().join("errors.md"));
}

/// What the error cases lack: the same inputs, corrected, work.
#[test]
fn corrected_inputs_work() {
    let dir = TmpDir::new("cli-errors-ok");
    let keys: Vec<(String, Vec<usize>, f32)> = paper_keys(32)
        .into_iter()
        .filter(|k| !k.0.starts_with("stats."))
        .collect();
    let nostats = dir.join("nostats.safetensors");
    std::fs::write(&nostats, paper_file(&keys)).unwrap();
    let stats = dir.join("stats.json");
    std::fs::write(
        &stats,
        r#"{"mean": [5, 4.5, 1.57, 1.6, 0, 0], "std": [2.5, 5, 0.9, 1.1, 1.2, 0.15]}"#,
    )
    .unwrap();
    let out = dir.join("withstats.tfw");
    ok(&[
        "convert",
        "--from",
        "pytorch",
        s(&nostats),
        "--task",
        "coverage",
        "--stats",
        s(&stats),
        "-o",
        s(&out),
    ]);
    assert!(
        ok(&["inspect", s(&out)]).contains("state mean [5, 4.5, 1.57, 1.6] std [2.5, 5, 0.9, 1.1]")
    );
    // A blob whose task is not built in: generic names, or the names of --task.
    let custom = dir.join("u.tfw");
    std::fs::write(&custom, custom_mlp_blob(4)).unwrap();
    let run = ["rollout", "--weights", s(&custom), "--x0", "4.5,-3,1.3,0.8"];
    ok(&[&run[..], &["--env", "env0=5"]].concat());
    ok(&[&run[..], &["--env", "x_cov=5", "--task", "coverage"]].concat());
    let tiny = fixture("../../golden/tiny.tfw");
    assert!(ok(&["inspect", s(&tiny)]).contains("typed decode  unsupported model shape"));
}
