//! `tfstl simulate`: the same seed gives the same JSON (timing aside) whatever the thread
//! count; the table has a row per strategy; every strategy of a trial sees the same draws;
//! bad arguments and bad blobs are one error line with exit status 2.

mod common;

use common::{Tmp, cnn_blob, fails, mlp_blob, stderr, stdout, tfstl};
use serde_json::Value;

/// Removes every key named `timing`, plus the run's wall time and thread count.
fn strip_timing(v: &mut Value) {
    match v {
        Value::Object(m) => {
            m.remove("timing");
            m.remove("seconds");
            m.remove("threads");
            for x in m.values_mut() {
                strip_timing(x);
            }
        }
        Value::Array(a) => a.iter_mut().for_each(strip_timing),
        _ => {}
    }
}

fn json(args: &[&str]) -> Value {
    let o = tfstl(args);
    assert_eq!(o.status.code(), Some(0), "{args:?}: {}", stderr(&o));
    serde_json::from_str(&stdout(&o)).expect("simulate --json prints JSON")
}

#[test]
fn same_seed_same_json_whatever_the_threads() {
    let w = Tmp::with("sim.tfw", mlp_blob(3));
    let args = [
        "simulate",
        "--weights",
        w.path(),
        "--trials",
        "3",
        "--seed",
        "9",
        "--strategies",
        "open-loop,tf,tfstar1,baseline",
        "--json",
    ];
    let mut a = json(&args);
    let mut b = json(&[&args[..], &["--threads", "2"]].concat());
    assert!(a["summary"][0]["timing"]["wall"]["p99_ms"].is_number());
    assert!(
        a["results"][0]["runs"][2]["timing"]["cpu"]["max_ms"]
            .as_f64()
            .unwrap()
            > 0.0
    );
    strip_timing(&mut a);
    strip_timing(&mut b);
    assert_eq!(a, b);
    // A different seed draws different trials.
    let mut c = json(&[&args[..6], &["10"], &args[7..]].concat());
    strip_timing(&mut c);
    assert_ne!(a["results"], c["results"]);

    let results = a["results"].as_array().unwrap();
    assert_eq!(results.len(), 3);
    let summary = a["summary"].as_array().unwrap();
    let names: Vec<&str> = summary
        .iter()
        .map(|s| s["strategy"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["open-loop", "tf", "tfstar1", "baseline"]);
    for (k, s) in summary.iter().enumerate() {
        let rhos: Vec<f64> = results
            .iter()
            .map(|r| r["runs"][k]["rho"].as_f64().unwrap())
            .collect();
        let ok = rhos.iter().filter(|&&r| r > 0.0).count();
        assert_eq!(s["successes"].as_u64().unwrap() as usize, ok);
        let mean = rhos.iter().sum::<f64>() / rhos.len() as f64;
        assert!((s["mean_rho"].as_f64().unwrap() - mean).abs() < 1e-5);
        assert_eq!(s["steps"].as_u64(), Some(3 * 55));
    }
    // Without adaptation nothing adapts.
    assert_eq!(summary[1]["adapted_steps"].as_u64(), Some(0));
}

#[test]
fn strategies_of_a_trial_share_environment_and_start() {
    let w = Tmp::with("share.tfw", mlp_blob(4));
    let v = json(&[
        "simulate",
        "--weights",
        w.path(),
        "--trials",
        "2",
        "--strategies",
        "tf,open-loop",
        "--x-cov",
        "11",
        "--json",
    ]);
    for r in v["results"].as_array().unwrap() {
        assert_eq!(r["env"][0].as_f64(), Some(11.0));
        assert_eq!(r["runs"].as_array().unwrap().len(), 2);
    }
    // The same trials in another strategy order: the same robustness per strategy.
    let u = json(&[
        "simulate",
        "--weights",
        w.path(),
        "--trials",
        "2",
        "--strategies",
        "open-loop,tf",
        "--x-cov",
        "11",
        "--json",
    ]);
    for (a, b) in v["results"]
        .as_array()
        .unwrap()
        .iter()
        .zip(u["results"].as_array().unwrap())
    {
        assert_eq!(a["x0"], b["x0"]);
        assert_eq!(a["runs"][0]["hash"], b["runs"][1]["hash"]);
        assert_eq!(a["runs"][1]["hash"], b["runs"][0]["hash"]);
    }
}

#[test]
fn table_and_plots() {
    let w = Tmp::with("table.tfw", cnn_blob(5));
    let dir = Tmp::new("plots");
    let o = tfstl(&[
        "simulate",
        "--weights",
        w.path(),
        "--trials",
        "2",
        "--strategies",
        "tf,tfstar1,baseline",
        "--plots",
        dir.path(),
    ]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    let text = stdout(&o);
    // The table's rows (the verification block below it has a row per strategy too).
    let (table, verification) = text
        .split_once("violation probability")
        .expect("a verification block");
    assert_eq!(
        verification
            .lines()
            .filter(|l| l.starts_with("tf "))
            .count(),
        1,
        "{text}"
    );
    let rows: Vec<&str> = table
        .lines()
        .filter(|l| {
            ["tf ", "tfstar1 ", "baseline "]
                .iter()
                .any(|s| l.starts_with(s))
        })
        .collect();
    assert_eq!(rows.len(), 3, "{text}");
    assert!(
        text.contains("strategy") && text.contains("CPU p99 ms"),
        "{text}"
    );
    for f in ["trajectories.png", "robustness.png", "step_times.png"] {
        let bytes = std::fs::read(dir.0.join(f)).expect(f);
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{f}");
    }
    std::fs::remove_dir_all(&dir.0).unwrap();
}

#[test]
fn bad_input_is_one_line_and_exit_2() {
    let w = Tmp::with("bad.tfw", mlp_blob(6));
    let junk = Tmp::with("junk.tfw", b"not a blob at all, just bytes".repeat(4));
    let mut cut = mlp_blob(6);
    cut.truncate(cut.len() / 2);
    let cut = Tmp::with("cut.tfw", cut);
    fails(
        &["simulate", "--weights", w.path(), "--trials", "0"],
        "--trials",
    );
    fails(
        &["simulate", "--weights", w.path(), "--strategies", "tf,fast"],
        "unknown strategy `fast`",
    );
    fails(
        &["simulate", "--weights", w.path(), "--strategies", "tf,tf"],
        "twice",
    );
    fails(
        &["simulate", "--weights", w.path(), "--x-cov", "nan"],
        "finite",
    );
    fails(
        &["simulate", "--weights", w.path(), "--threads", "0"],
        "--threads",
    );
    fails(
        &["simulate", "--weights", "/nonexistent/w.tfw"],
        "cannot read",
    );
    fails(&["simulate", "--weights", junk.path()], "bad magic");
    fails(&["simulate", "--weights", cut.path()], "truncated");
    fails(
        &[
            "simulate",
            "--weights",
            w.path(),
            "--task",
            "/nonexistent/t.toml",
        ],
        "cannot read",
    );
}
