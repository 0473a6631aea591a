//! Sharded `simulate` and `merge`: the merge of N shards equals one unsharded run (timings
//! aside) for N below, at and above the trial count; incomplete, mixed, overlapping or cut
//! shard sets are refused with one line and exit 2; the worst trials' replay commands
//! reproduce their runs bit for bit.

mod common;

use common::{Tmp, TmpDir, fails, mlp_blob, stderr, stdout, tfstl};
use serde_json::Value;
use std::path::Path;

/// Removes what depends on the clock or the machine, and the shard count.
fn strip(v: &mut Value) {
    match v {
        Value::Object(m) => {
            for k in ["timing", "seconds", "threads", "shards", "plots"] {
                m.remove(k);
            }
            m.values_mut().for_each(strip);
        }
        Value::Array(a) => a.iter_mut().for_each(strip),
        _ => {}
    }
}

fn json_of(args: &[&str]) -> Value {
    let o = tfstl(args);
    assert_eq!(o.status.code(), Some(0), "{args:?}: {}", stderr(&o));
    serde_json::from_str(&stdout(&o)).unwrap_or_else(|e| panic!("{args:?}: not JSON: {e}"))
}

const TRIALS: &str = "5";
const STRATEGIES: &str = "open-loop,tf,tfstar1";

fn sim_args<'a>(w: &'a str, seed: &'a str) -> Vec<&'a str> {
    vec![
        "simulate",
        "--weights",
        w,
        "--trials",
        TRIALS,
        "--seed",
        seed,
        "--strategies",
        STRATEGIES,
        "--worst",
        "2",
    ]
}

fn run_shards(w: &str, seed: &str, n: usize, dir: &Path) {
    for i in 0..n {
        let shard = format!("{i}/{n}");
        let mut a = sim_args(w, seed);
        a.extend(["--shard", &shard, "--out", dir.to_str().unwrap()]);
        let o = tfstl(&a);
        assert_eq!(o.status.code(), Some(0), "{a:?}: {}", stderr(&o));
        assert!(
            stdout(&o).contains(&format!("shard {i}/{n}")),
            "{}",
            stdout(&o)
        );
    }
}

#[test]
fn merged_shards_equal_one_run() {
    let w = Tmp::with("shard.tfw", mlp_blob(4));
    let mut whole = json_of(&[&sim_args(w.path(), "7")[..], &["--json"]].concat());
    assert_eq!(whole["verification"][1]["trials"], 5);
    strip(&mut whole);
    for n in [1, 2, 3, 7] {
        let d = TmpDir::new(&format!("shards{n}"));
        run_shards(w.path(), "7", n, &d.0);
        let mut merged = json_of(&["merge", d.path(), "--json"]);
        assert_eq!(merged["shards"], n, "shards {n}");
        assert!(merged["summary"][0]["timing"]["wall"]["p99_ms"].is_number());
        strip(&mut merged);
        assert_eq!(merged, whole, "{n} shards");
        // The text merge prints is the unsharded table's, step times aside.
        let text = stdout(&tfstl(&["merge", d.path()]));
        assert!(
            text.contains(&format!("merged from {n} shard(s)")),
            "{text}"
        );
        assert!(text.contains("Clopper–Pearson"), "{text}");
    }
    // The comparison can tell runs apart.
    let mut other = json_of(&[&sim_args(w.path(), "8")[..], &["--json"]].concat());
    strip(&mut other);
    assert_ne!(other, whole);
}

#[test]
fn bad_shard_sets_are_refused() {
    let w = Tmp::with("shardbad.tfw", mlp_blob(5));
    let d = TmpDir::new("bad");
    run_shards(w.path(), "1", 3, &d.0);
    let file = |i: usize| d.join(&format!("shard-{i}-of-3.jsonl"));
    // Missing shard.
    let one = std::fs::read(file(1)).unwrap();
    std::fs::remove_file(file(1)).unwrap();
    fails(&["merge", d.path()], "2 of 3 shards present; missing 1");
    // A shard of another run (another seed) in its place.
    let other = TmpDir::new("other");
    run_shards(w.path(), "2", 3, &other.0);
    std::fs::copy(other.join("shard-1-of-3.jsonl"), file(1)).unwrap();
    fails(&["merge", d.path()], "not of the same run");
    // A shard cut short (its end line lost) or cut mid-line.
    let text = String::from_utf8(one.clone()).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    std::fs::write(file(1), lines[..lines.len() - 1].join("\n") + "\n").unwrap();
    fails(&["merge", d.path()], "no end line");
    std::fs::write(file(1), &one[..one.len() - 5]).unwrap();
    fails(&["merge", d.path()], "cut short");
    // Overlap: a record of shard 0 where shard 1's trial belongs.
    let zero = std::fs::read_to_string(file(0)).unwrap();
    let forged = text.replacen(lines[1], zero.lines().nth(1).unwrap(), 1);
    std::fs::write(file(1), forged).unwrap();
    fails(&["merge", d.path()], "trial 0 where trial 1 belongs");
    // Renamed into another shard's name.
    std::fs::write(file(1), &one).unwrap();
    std::fs::rename(file(2), d.join("shard-7-of-9.jsonl")).unwrap();
    fails(&["merge", d.path()], "renamed?");
    // Nothing there; not a shard.
    let empty = TmpDir::new("empty");
    fails(&["merge", empty.path()], "no shard files");
    std::fs::write(empty.join("shard-0-of-1.jsonl"), "hello\n").unwrap();
    fails(&["merge", empty.path()], "not a shard line");
    fails(&["merge", "/nonexistent/shards"], "/nonexistent/shards");
    // Arguments.
    let out = ["--out", d.path()];
    for (shard, want) in [
        ("3/3", "below the count"),
        ("1/0", "the count must be"),
        ("x/2", "not a whole number"),
        ("2", "I/N"),
    ] {
        fails(
            &[&sim_args(w.path(), "1")[..], &["--shard", shard], &out].concat(),
            want,
        );
    }
    fails(
        &[&sim_args(w.path(), "1")[..], &["--shard", "0/2"]].concat(),
        "--out",
    );
    fails(
        &[&sim_args(w.path(), "1")[..], &["--confidence", "1"]].concat(),
        "between 0 and 1",
    );
    fails(
        &[&sim_args(w.path(), "1")[..9], &["--worst", "1001"]].concat(),
        "0 to 1000",
    );
}

#[test]
fn the_worst_trials_replay_bit_for_bit() {
    let w = Tmp::with("replay.tfw", mlp_blob(6));
    let v = json_of(&[&sim_args(w.path(), "3")[..], &["--json"]].concat());
    let mut checked = 0;
    for s in v["verification"].as_array().unwrap() {
        let worst = s["worst"].as_array().unwrap();
        assert_eq!(worst.len(), 2);
        assert!(worst[0]["rho"].as_f64() <= worst[1]["rho"].as_f64());
        for c in worst {
            let cmd = c["replay"].as_str().unwrap();
            let words: Vec<&str> = cmd.split_whitespace().collect();
            assert_eq!(words[..2], ["tfstl", "rollout"], "{cmd}");
            let o = tfstl(&words[1..]);
            assert_eq!(o.status.code(), Some(0), "{cmd}: {}", stderr(&o));
            let out = stdout(&o);
            let rho: f32 = out
                .lines()
                .last()
                .and_then(|l| l.strip_prefix("rho,"))
                .and_then(|r| r.parse().ok())
                .unwrap_or_else(|| panic!("{cmd}: no rho line"));
            let want = c["rho"].as_f64().unwrap() as f32;
            assert_eq!(rho.to_bits(), want.to_bits(), "{cmd}");
            // And the trial's record gives the same robustness.
            let t = c["trial"].as_u64().unwrap() as usize;
            let run = v["results"][t]["runs"]
                .as_array()
                .unwrap()
                .iter()
                .find(|r| r["strategy"] == s["strategy"])
                .unwrap();
            assert_eq!(run["rho"].as_f64().unwrap() as f32, want);
            checked += 1;
        }
    }
    assert_eq!(checked, 6);
}
