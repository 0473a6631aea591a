//! `tfstl train` driven as a user would: a tiny configuration trains in seconds with the loss
//! falling and the robustness rising; the same config and seed give the same blob bytes on
//! any number of threads; an interrupted run resumed from its checkpoint gives the blob of an
//! uninterrupted one; bad configs and bad demonstrations give one stderr line and exit 2.

use std::path::{Path, PathBuf};

mod common;
use common::{TmpDir, s, tfstl};

fn demos_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../weights/demos/coverage")
}

/// A tiny recipe: NH = 8, 8 samples, 14 + 1 × 3 epochs, constant β and γ (so a falling loss
/// means learning, not annealing), a larger step size than the paper's.
fn tiny(demos: &Path) -> String {
    format!(
        r#"seed = 7
created = "2026-01-01"
[model]
encoder = "mlp"
nh = 8
code = 4
[demos]
dir = "{}"
[data]
envs = 4
per_env = 2
batch = 4
valid_envs = 4
valid_per_env = 4
[optim]
lr = 0.01
weight_decay = 0.0
[schedule]
full_epochs = 14
rounds = 1
round_epochs = 3
[adversarial]
n_adv = 4
envs = 4
per_env = 4
passes = 1
[loss]
beta = {{ start = 10.0, end = 10.0 }}
beta_adv = {{ start = 10.0, end = 10.0 }}
gamma = {{ start = 1.0, end = 1.0 }}
gamma_adv = {{ start = 1.0, end = 1.0 }}
[eval]
episodes = 4
strategies = ["tf", "tf*1"]
plot = 2
"#,
        demos.display()
    )
}

/// Writes `text` as `dir/NAME.toml` and returns the path.
fn config(dir: &TmpDir, name: &str, text: &str) -> PathBuf {
    let p = dir.join(&format!("{name}.toml"));
    std::fs::write(&p, text).expect("write config");
    p
}

/// Runs `tfstl train` successfully and returns the blob bytes.
fn train(cfg: &Path, out: &Path, extra: &[&str]) -> Vec<u8> {
    let mut args = vec!["train", "--config", s(cfg), "-o", s(out), "--quiet"];
    args.extend_from_slice(extra);
    let o = tfstl(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{args:?}: {err}");
    let stem = cfg.file_stem().unwrap().to_str().unwrap();
    std::fs::read(out.join(format!("{stem}.tfw"))).expect("blob written")
}

/// Exit 2, exactly one `error: ` line on stderr containing every `want`, no panic.
fn fails(args: &[&str], want: &[&str]) {
    let o = tfstl(args);
    let err = String::from_utf8(o.stderr.clone()).expect("utf-8");
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert_eq!(err.lines().count(), 1, "{args:?}: {err:?}");
    assert!(err.starts_with("error: "), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    for w in want {
        assert!(err.contains(w), "{args:?}: `{w}` not in {err:?}");
    }
}

fn report(out: &Path, name: &str) -> serde_json::Value {
    let text = std::fs::read_to_string(out.join(format!("{name}.report.json"))).expect("report");
    serde_json::from_str(&text).expect("report JSON")
}

#[test]
fn tiny_config_trains_loss_falls_robustness_rises() {
    let dir = TmpDir::new("learn");
    let cfg = config(&dir, "tiny", &tiny(&demos_dir()));
    let blob = train(&cfg, &dir.0, &[]);
    assert_eq!(&blob[..4], b"\x89TFW");
    for f in ["tiny.report.json", "tiny.metrics.json", "tiny.png"] {
        assert!(dir.join(f).exists(), "{f} missing");
    }
    assert!(!dir.join("tiny.ckpt").exists(), "checkpoint left behind");
    let r = report(&dir.0, "tiny");
    let epochs = r["epochs"].as_array().expect("epochs");
    assert_eq!(epochs.len(), 17);
    let loss = |e: &serde_json::Value| e["loss"].as_f64().expect("loss");
    let first = loss(&epochs[0]);
    let last = epochs[11..14].iter().map(loss).sum::<f64>() / 3.0;
    assert!(last < 0.7 * first, "loss {first} -> {last}");
    let rounds = r["rounds"].as_array().expect("rounds");
    let mean = |k: usize| rounds[k]["validation"]["mean"].as_f64().expect("mean");
    assert_eq!(rounds[0]["when"], "initial");
    assert_eq!(rounds[1]["when"], "full");
    assert!(
        mean(1) > mean(0) + 1.0,
        "validation mean {} -> {}",
        mean(0),
        mean(1)
    );
    assert_eq!(rounds[2]["when"], "round");
    assert!(rounds[2]["candidates"].as_u64().unwrap() == 16);
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("tiny.metrics.json")).unwrap())
            .unwrap();
    let results = m["results"].as_array().expect("results");
    assert_eq!(results.len(), 2);
    assert_eq!(results[0]["strategy"], "tf");
    assert_eq!(results[1]["strategy"], "tf*1");
}

#[test]
fn same_seed_same_blob_on_any_thread_count() {
    let dir = TmpDir::new("threads");
    let cfg = config(&dir, "tiny", &tiny(&demos_dir()));
    let (a, b) = (dir.join("one"), dir.join("three"));
    let one = train(&cfg, &a, &["--threads", "1"]);
    let three = train(&cfg, &b, &["--threads", "3"]);
    assert!(one == three, "blobs differ between 1 and 3 threads");
    let other = config(
        &dir,
        "tiny",
        &tiny(&demos_dir()).replace("seed = 7", "seed = 8"),
    );
    let c = dir.join("seed8");
    assert!(
        train(&other, &c, &["--threads", "2"]) != one,
        "the seed changes nothing"
    );
}

#[test]
fn resumed_run_gives_the_uninterrupted_blob() {
    let dir = TmpDir::new("resume");
    let cfg = config(&dir, "tiny", &tiny(&demos_dir()));
    let (full, part) = (dir.join("full"), dir.join("part"));
    let whole = train(&cfg, &full, &[]);
    // Stop inside the full phase, then again right after the adversarial search's epoch.
    let o = tfstl(&[
        "train",
        "--config",
        s(&cfg),
        "-o",
        s(&part),
        "--quiet",
        "--stop-after",
        "5",
    ]);
    assert_eq!(o.status.code(), Some(0));
    assert!(String::from_utf8_lossy(&o.stdout).contains("stopped after 5 epochs"));
    assert!(part.join("tiny.ckpt").exists() && !part.join("tiny.tfw").exists());
    let o = tfstl(&[
        "train",
        "--config",
        s(&cfg),
        "-o",
        s(&part),
        "--quiet",
        "--resume",
        "--stop-after",
        "15",
    ]);
    assert_eq!(o.status.code(), Some(0));
    let resumed = train(&cfg, &part, &["--resume", "--threads", "1"]);
    assert!(resumed == whole, "resumed blob differs");
    let r = report(&part, "tiny");
    assert_eq!(r["epochs"].as_array().unwrap().len(), 17);

    // A checkpoint belongs to its config.
    let o = tfstl(&[
        "train",
        "--config",
        s(&cfg),
        "-o",
        s(&part),
        "--stop-after",
        "2",
    ]);
    assert_eq!(o.status.code(), Some(0));
    let changed = config(
        &dir,
        "tiny",
        &tiny(&demos_dir()).replace("lr = 0.01", "lr = 0.02"),
    );
    fails(
        &["train", "--config", s(&changed), "-o", s(&part), "--resume"],
        &["checkpoint", "different config"],
    );
}

#[test]
fn bad_configs_and_demos_exit_2_with_one_line() {
    let dir = TmpDir::new("bad");
    let good = tiny(&demos_dir());
    let run = |name: &str, text: &str, want: &[&str]| {
        let p = config(&dir, name, text);
        fails(&["train", "--config", s(&p), "-o", s(&dir.0)], want);
    };
    run(
        "unknown-top",
        &format!("colour = 1\n{good}"),
        &["unknown-top.toml:1:1", "colour"],
    );
    run(
        "unknown-nested",
        &good.replace("batch = 4", "batch = 4\nbatchsize = 4"),
        &["unknown-nested.toml", "batchsize"],
    );
    run(
        "bad-type",
        &good.replace("nh = 8", "nh = \"eight\""),
        &["bad-type.toml", "nh"],
    );
    run(
        "no-model",
        &good.replace("[model]", "[modell]"),
        &["no-model.toml"],
    );
    run(
        "bad-encoder",
        &good.replace("\"mlp\"", "\"rnn\""),
        &["bad-encoder.toml", "rnn"],
    );
    run(
        "unsupported",
        &good.replace("nh = 8", "nh = 9"),
        &["unsupported", "nh=9"],
    );
    run(
        "zero-batch",
        &good.replace("batch = 4", "batch = 0"),
        &["data", "batch"],
    );
    run(
        "bad-beta",
        &good.replace(
            "start = 10.0, end = 10.0 }\nbeta_adv",
            "start = -1.0, end = 10.0 }\nbeta_adv",
        ),
        &["loss.beta"],
    );
    run(
        "bad-strategy",
        &good.replace("\"tf*1\"", "\"tf*x\""),
        &["eval.strategies", "tf*x"],
    );
    run(
        "both-demos",
        &good.replace("[demos]", "[demos]\ngenerate = 3"),
        &["demos", "either"],
    );
    run("no-demos", &tiny(&dir.join("missing")), &["missing"]);
    run("syntax", "[model\n", &["syntax.toml:1"]);
    fails(
        &["train", "--config", s(&dir.join("absent.toml"))],
        &["absent.toml", "cannot read"],
    );

    // A demonstration folder with one corrupted CSV.
    let demos = dir.join("demos");
    std::fs::create_dir_all(&demos).unwrap();
    for e in std::fs::read_dir(demos_dir()).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), demos.join(e.file_name())).unwrap();
    }
    let csv = demos.join("demo-003.csv");
    let text = std::fs::read_to_string(&csv).unwrap();
    std::fs::write(&csv, text.replacen(",-", ",x", 1)).unwrap();
    run("bad-csv", &tiny(&demos), &["demo-003.csv"]);

    // Nothing to resume.
    let p = config(&dir, "fresh", &good);
    fails(
        &[
            "train",
            "--config",
            s(&p),
            "-o",
            s(&dir.join("empty")),
            "--resume",
        ],
        &["nothing to resume"],
    );
}

/// `--set` gives the blob of a config file with the field edited; `--set-from-index` trains the
/// sweep's run of the array index under the run's name with its overrides; bad overrides are
/// one line and exit 2.
#[test]
fn overrides_and_sweeps_are_the_edited_config() {
    let (da, db, dc) = (
        TmpDir::new("ov-a"),
        TmpDir::new("ov-b"),
        TmpDir::new("ov-c"),
    );
    let base = tiny(&demos_dir());
    let edited_text = base.replace("seed = 7", "seed = 8");
    // The provenance names the config's stem, so the configs compared share it.
    let plain = config(&da, "m", &base);
    let edited = config(&db, "m", &edited_text);
    let out = TmpDir::new("ov-out");
    let want = train(&edited, &out.0, &[]);
    assert_ne!(train(&plain, &out.0, &[]), want);
    let got = train(&plain, &out.0, &["--set", "seed=8"]);
    assert_eq!(got, want, "--set seed=8 trains the config with seed = 8");

    let sweep = da.join("sweep.toml");
    std::fs::write(
        &sweep,
        "[set]\n\"schedule.rounds\" = 1\n[[run]]\nname = \"first\"\n[[run]]\nname = \"second\"\n[run.set]\n\"seed\" = 8\n",
    )
    .unwrap();
    let want = train(&config(&dc, "second", &edited_text), &out.0, &[]);
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_tfstl"))
        .args(["train", "--config", s(&plain), "-o", s(&out.0), "--quiet"])
        .args(["--set-from-index", s(&sweep)])
        .env("SLURM_ARRAY_TASK_ID", "1")
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(std::fs::read(out.join("second.tfw")).unwrap(), want);
    let written = std::fs::read_to_string(out.join("second.toml")).unwrap();
    assert!(written.contains("seed = 8"), "{written}");
    // With overrides and no -o, the config as trained would replace the config file: refused.
    fails(
        &["train", "--config", s(&plain), "--set", "seed=8"],
        &["give -o DIR"],
    );

    let c = s(&plain);
    fails(
        &["train", "--config", c, "--set", "nosuchkey=1"],
        &["nosuchkey"],
    );
    fails(&["train", "--config", c, "--set", "seed=\"x\""], &["seed"]);
    fails(&["train", "--config", c, "--set", "seed"], &["key=value"]);
    fails(
        &["train", "--config", c, "--set", "seed.x=1"],
        &["not a table"],
    );
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_tfstl"))
        .args(["train", "--config", c, "--set-from-index", s(&sweep)])
        .env("SLURM_ARRAY_TASK_ID", "2")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("outside its 2 runs"), "{err}");
}
