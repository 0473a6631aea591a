//! `tfstl spec check` / `tfstl spec eval` driven as a user would: exact output, hand-computed
//! robustness values, and one stderr line with exit status 2 for every kind of bad input.

use std::path::PathBuf;
use std::process::{Command, Output};
use std::sync::atomic::{AtomicUsize, Ordering};

/// Absolute tolerance for smooth-mode values (log-sum-exp in f32).
const SMOOTH_TOL: f64 = 1e-6;

fn tfstl(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tfstl"))
        .args(args)
        .output()
        .expect("run tfstl")
}

/// A temporary file, removed on drop.
struct Tmp(PathBuf);

impl Tmp {
    fn new(name: &str, contents: impl AsRef<[u8]>) -> Tmp {
        static N: AtomicUsize = AtomicUsize::new(0);
        let k = N.fetch_add(1, Ordering::Relaxed);
        let p = std::env::temp_dir().join(format!("tfstl-cli-{}-{k}-{name}", std::process::id()));
        std::fs::write(&p, contents).expect("write temp file");
        Tmp(p)
    }

    fn path(&self) -> &str {
        self.0.to_str().expect("utf-8 temp path")
    }
}

impl Drop for Tmp {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

fn stdout(o: &Output) -> String {
    String::from_utf8(o.stdout.clone()).expect("utf-8 stdout")
}

fn stderr(o: &Output) -> String {
    String::from_utf8(o.stderr.clone()).expect("utf-8 stderr")
}

/// Runs and expects success with empty stderr; returns stdout.
fn ok(args: &[&str]) -> String {
    let o = tfstl(args);
    assert_eq!(o.status.code(), Some(0), "{args:?}: {}", stderr(&o));
    assert_eq!(stderr(&o), "", "{args:?}");
    stdout(&o)
}

/// Runs and expects exit 2, nothing on stdout, and exactly one `error: ` line on stderr that
/// contains `want`; returns that line.
fn fails(args: &[&str], want: &str) -> String {
    let o = tfstl(args);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert_eq!(stdout(&o), "", "{args:?}");
    assert_eq!(err.lines().count(), 1, "{args:?}: {err:?}");
    assert!(err.ends_with('\n'), "{err:?}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(err.starts_with("error: "), "{err}");
    assert!(err.contains(want), "{args:?}: {err:?} lacks {want:?}");
    err.trim_end().to_owned()
}

fn json(out: &str) -> serde_json::Value {
    assert_eq!(out.lines().count(), 1, "one JSON object on one line: {out}");
    serde_json::from_str(out).unwrap_or_else(|e| panic!("{e}: {out}"))
}

const PAPER: &str = "cov = d_cov < 0 & V < 2; goal = d_goal < 0 & V < 0.5; obs = d_obs < 0; \
                     ((F G[0,8] cov) U (F G goal)) & G !obs";

#[test]
fn check_prints_canonical_form_depth_horizon_signals() {
    let out = ok(&["spec", "check", "--spec", PAPER]);
    assert_eq!(
        out,
        "formula: F G[0,8] (d_cov < 0 & V < 2) U F G (d_goal < 0 & V < 0.5) & G !(d_obs < 0)\n\
         nodes: 15\n\
         depth: 6\n\
         horizon: inf\n\
         signals: d_cov, V, d_goal, d_obs\n"
    );
    let out = ok(&[
        "spec",
        "check",
        "--spec",
        "G[0,8] (v < 2) & F[2,6] G[0,3] d > 0",
    ]);
    assert_eq!(
        out,
        "formula: G[0,8] (v < 2) & F[2,6] G[0,3] (d > 0)\nnodes: 6\ndepth: 4\nhorizon: 9\n\
         signals: v, d\n"
    );
}

#[test]
fn check_reads_spec_files_with_comments_and_lines() {
    let f = Tmp::new(
        "paper.stl",
        "# coverage task\ncov = d_cov < 0 & V < 2\ngoal = d_goal < 0 & V < 0.5\n\
         obs = d_obs < 0\n((F G[0,8] cov) U (F G goal))\n  & G !obs\n",
    );
    let from_file = ok(&["spec", "check", "--spec-file", f.path()]);
    assert_eq!(from_file, ok(&["spec", "check", "--spec", PAPER]));
}

#[test]
fn eval_plain_json_and_explain_for_a_violated_always() {
    // G V < 2 on V = [1, 2.75, 1]: ρ(t) = min over [t, 2] of 2 − V.
    let csv = Tmp::new("g.csv", "x, V\n0, 1\n1, 2.75\n2, 1\n");
    let args = ["spec", "eval", "--spec", "G V < 2", "--signals", csv.path()];
    assert_eq!(ok(&args), "-0.75\n");

    let v = json(&ok(&[&args[..], &["--json"]].concat()));
    assert_eq!(
        v,
        serde_json::json!({
            "rho": -0.75,
            "trace": [-0.75, -0.75, 1.0],
            "grad": {"x": [0.0, 0.0, 0.0], "V": [0.0, -1.0, 0.0]}
        })
    );
    // Column order is kept in "grad".
    let raw = ok(&[&args[..], &["--json"]].concat());
    assert!(
        raw.find("\"x\"").unwrap() < raw.find("\"V\"").unwrap(),
        "{raw}"
    );

    let out = ok(&[&args[..], &["--explain"]].concat());
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines[0], "-0.75");
    assert_eq!(
        *lines.last().unwrap(),
        "decided by: V < 2 at t=1 (V = 2.75, margin -0.75)"
    );
    assert!(out.contains("t=0 rho=-0.75: G (V < 2)"), "{out}");
}

#[test]
fn eval_empty_window_gives_minus_inf_for_f_and_inf_for_g() {
    let csv = Tmp::new("e.csv", "x\n1\n2\n3\n");
    let v = json(&ok(&[
        "spec",
        "eval",
        "--spec",
        "F[5,10] x > 0",
        "--signals",
        csv.path(),
        "--json",
    ]));
    assert_eq!(
        v,
        serde_json::json!({
            "rho": "-inf",
            "trace": ["-inf", "-inf", "-inf"],
            "grad": {"x": [0.0, 0.0, 0.0]}
        })
    );
    let out = ok(&[
        "spec",
        "eval",
        "--spec",
        "G[3,inf] x > 0",
        "--signals",
        csv.path(),
    ]);
    assert_eq!(out, "inf\n");
    let out = ok(&[
        "spec",
        "eval",
        "--spec",
        "F[5,10] x > 0",
        "--signals",
        csv.path(),
        "--explain",
    ]);
    assert!(out.starts_with("-inf\n"), "{out}");
    assert!(
        out.contains("decided by: empty window of F[5,10] (x > 0) at t=0"),
        "{out}"
    );
}

#[test]
fn eval_ties_go_to_the_first_sample_and_the_left_operand() {
    // F x > 0 on x = [1, 3, 3]: ρ(0) = 3, reached at t = 1 and t = 2; the first wins.
    let csv = Tmp::new("tie.csv", "x,y\n1,1\n3,0\n3,5\n");
    let v = json(&ok(&[
        "spec",
        "eval",
        "--spec",
        "F x > 0",
        "--signals",
        csv.path(),
        "--json",
    ]));
    assert_eq!(v["rho"], 3.0);
    assert_eq!(v["trace"], serde_json::json!([3.0, 3.0, 3.0]));
    assert_eq!(v["grad"]["x"], serde_json::json!([0.0, 1.0, 0.0]));
    // x > 0 & y > 0 at t = 0: both margins 1; the left operand wins.
    let v = json(&ok(&[
        "spec",
        "eval",
        "--spec",
        "x > 0 & y > 0",
        "--signals",
        csv.path(),
        "--json",
    ]));
    assert_eq!(v["rho"], 1.0);
    assert_eq!(v["grad"]["x"], serde_json::json!([1.0, 0.0, 0.0]));
    assert_eq!(v["grad"]["y"], serde_json::json!([0.0, 0.0, 0.0]));
    let out = ok(&[
        "spec",
        "eval",
        "--spec",
        "F x > 0",
        "--signals",
        csv.path(),
        "--explain",
    ]);
    assert!(
        out.ends_with("decided by: x > 0 at t=1 (x = 3, margin 3)\n"),
        "{out}"
    );
}

#[test]
fn eval_bounded_until_by_hand() {
    // x > 0 U[1,2] y > 0, x = [1, 2, -1, 5], y = [-5, -3, 4, 6]:
    // ρ(0) = max(min(y1, x0, x1), min(y2, x0, x1, x2)) = max(-3, -1) = -1, decided by x2;
    // ρ(1) = max(min(y2, x1, x2), min(y3, x1, x2, x3)) = max(-1, -1) = -1;
    // ρ(2) = min(y3, x2, x3) = -1; ρ(3): the window [4, 5] is empty, -inf.
    let csv = Tmp::new("u.csv", "x,y\n1,-5\n2,-3\n-1,4\n5,6\n");
    let spec = "x > 0 U[1,2] y > 0";
    let v = json(&ok(&[
        "spec",
        "eval",
        "--spec",
        spec,
        "--signals",
        csv.path(),
        "--json",
    ]));
    assert_eq!(
        v,
        serde_json::json!({
            "rho": -1.0,
            "trace": [-1.0, -1.0, -1.0, "-inf"],
            "grad": {"x": [0.0, 0.0, 1.0, 0.0], "y": [0.0, 0.0, 0.0, 0.0]}
        })
    );
    let out = ok(&[
        "spec",
        "eval",
        "--spec",
        spec,
        "--signals",
        csv.path(),
        "--explain",
    ]);
    assert!(
        out.ends_with("decided by: x > 0 at t=2 (x = -1, margin -1)\n"),
        "{out}"
    );
}

#[test]
fn eval_negation_is_reported_on_the_way_up() {
    let csv = Tmp::new("n.csv", "d_obs\n1\n-0.5\n2\n");
    let out = ok(&[
        "spec",
        "eval",
        "--spec",
        "obs = d_obs < 0; G !obs",
        "--signals",
        csv.path(),
        "--explain",
    ]);
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines[0], "-0.5");
    assert_eq!(
        *lines.last().unwrap(),
        "decided by: d_obs < 0 at t=1 (d_obs = -0.5, margin 0.5), negated on the way to the root"
    );
}

#[test]
fn eval_smooth_is_log_sum_exp() {
    // F x > 0 with β = 2 on x = [0, 0.5]: ρ = ln(e^0 + e^1) / 2, ∂ρ/∂x = softmax(2x).
    let csv = Tmp::new("s.csv", "x\n0\n0.5\n");
    let v = json(&ok(&[
        "spec",
        "eval",
        "--spec",
        "F x > 0",
        "--signals",
        csv.path(),
        "--smooth",
        "2",
        "--json",
    ]));
    let rho = (1.0f64 + 1f64.exp()).ln() / 2.0;
    let w1 = 1f64.exp() / (1.0 + 1f64.exp());
    assert!((v["rho"].as_f64().unwrap() - rho).abs() < SMOOTH_TOL, "{v}");
    let g = v["grad"]["x"].as_array().unwrap();
    assert!(
        (g[0].as_f64().unwrap() - (1.0 - w1)).abs() < SMOOTH_TOL,
        "{v}"
    );
    assert!((g[1].as_f64().unwrap() - w1).abs() < SMOOTH_TOL, "{v}");
    let plain = ok(&[
        "spec",
        "eval",
        "--spec",
        "F x > 0",
        "--signals",
        csv.path(),
        "--smooth",
        "2",
    ]);
    assert!((plain.trim().parse::<f64>().unwrap() - rho).abs() < SMOOTH_TOL);
}

#[test]
fn eval_json_with_explain_adds_the_chain() {
    let csv = Tmp::new("je.csv", "x, V\n0, 1\n1, 2.75\n2, 1\n");
    let v = json(&ok(&[
        "spec",
        "eval",
        "--spec",
        "G V < 2",
        "--signals",
        csv.path(),
        "--json",
        "--explain",
    ]));
    assert_eq!(v["rho"], -0.75);
    assert_eq!(
        v["explain"]["decided_by"],
        "V < 2 at t=1 (V = 2.75, margin -0.75)"
    );
    assert_eq!(v["explain"]["steps"][1]["t"], 1);
}

#[test]
fn bad_spec_is_one_line_with_position() {
    let csv = Tmp::new("b.csv", "d_cov,V\n1,2\n");
    let e = fails(
        &[
            "spec",
            "eval",
            "--spec",
            "F[0,8] (d_cov & V < 2)",
            "--signals",
            csv.path(),
        ],
        "",
    );
    assert_eq!(
        e,
        "error: spec:1:15: expected a comparison (<, <=, >, >=) after signal `d_cov`, found `&`"
    );
    fails(
        &["spec", "check", "--spec", "F[5,2] x < 1"],
        "spec:1:2: bad interval",
    );
    fails(
        &["spec", "check", "--spec", "(x < 1"],
        "spec:1:7: expected `)`",
    );
    fails(
        &["spec", "check", "--spec", ""],
        "spec:1:1: expected a formula",
    );
    fails(
        &["spec", "check", "--spec", "x < 1e99"],
        "bad number `1e99`",
    );
    fails(
        &["spec", "check", "--spec", "a = x<1\na = x<2\na"],
        "spec:2:1: `a` is already defined",
    );
    let big = format!("{}x < 1", "!".repeat(300));
    fails(&["spec", "check", "--spec", &big], "spec:1:");
    // In a spec file, errors cite the file.
    let f = Tmp::new("bad.stl", "a = x < 1\nF[0,8] a &\n");
    let e = fails(
        &["spec", "check", "--spec-file", f.path()],
        "expected a formula",
    );
    assert!(e.starts_with(&format!("error: {}:3:1: ", f.path())), "{e}");
}

#[test]
fn missing_column_lists_the_available_ones() {
    let csv = Tmp::new("m.csv", "x,y,V\n1,2,3\n");
    fails(
        &[
            "spec",
            "eval",
            "--spec",
            "x > 0 & speed < 3",
            "--signals",
            csv.path(),
        ],
        "spec:1:9: unknown signal `speed`; available: x, y, V",
    );
}

#[test]
fn bad_csv_is_one_line_naming_file_and_line() {
    let spec = ["spec", "eval", "--spec", "x > 0", "--signals"];
    let cases: [(&str, &[u8], &str); 9] = [
        (
            "ragged.csv",
            b"x,y,z\n1,2,3\n4,5,6\n7,8\n",
            ":4: expected 3 fields, found 2",
        ),
        (
            "empty.csv",
            b"",
            ": empty file; expected a header row of signal names",
        ),
        ("header.csv", b"x,y\n", ": no samples (only a header row)"),
        (
            "text.csv",
            b"x,y\n1,2\n3,abc\n",
            ":3: column `y`: expected a number, found `abc`",
        ),
        (
            "blank.csv",
            b"x,y\n1,\n",
            ":2: column `y`: expected a number, found an empty field",
        ),
        (
            "nan.csv",
            b"x\n1\nNaN\n",
            ":3: column `x`: expected a finite number, found `NaN`",
        ),
        ("dup.csv", b"x,y,x\n1,2,3\n", ":1: duplicate column `x`"),
        ("noname.csv", b"x,,y\n1,2,3\n", ":1: column 2 has no name"),
        ("utf8.csv", b"x\n\xff\xfe\n", "not valid UTF-8"),
    ];
    for (name, contents, want) in cases {
        let csv = Tmp::new(name, contents);
        let e = fails(&[&spec[..], &[csv.path()]].concat(), want);
        assert!(e.starts_with(&format!("error: {}", csv.path())), "{e}");
    }
}

#[test]
fn unreadable_files() {
    let missing =
        std::env::temp_dir().join(format!("tfstl-cli-{}-missing.csv", std::process::id()));
    let missing = missing.to_str().unwrap();
    fails(
        &["spec", "eval", "--spec", "x > 0", "--signals", missing],
        "cannot read",
    );
    fails(
        &["spec", "check", "--spec-file", missing],
        "cannot read spec file",
    );
    let dir = std::env::temp_dir();
    fails(
        &[
            "spec",
            "eval",
            "--spec",
            "x > 0",
            "--signals",
            dir.to_str().unwrap(),
        ],
        "cannot read",
    );
    let bad = Tmp::new("bin.stl", b"x < 1 \xff");
    fails(
        &["spec", "check", "--spec-file", bad.path()],
        "cannot read spec file",
    );
}

#[test]
fn usage_errors_are_one_line_too() {
    fails(&["spec", "check"], "--spec");
    fails(
        &["spec", "check", "--spec", "x<1", "--spec-file", "f"],
        "cannot be used with",
    );
    fails(&["spec", "eval", "--spec", "x<1"], "--signals");
    fails(
        &[
            "spec",
            "eval",
            "--spec",
            "x<1",
            "--signals",
            "s.csv",
            "--smooth",
            "0",
        ],
        "--smooth",
    );
    fails(
        &[
            "spec",
            "eval",
            "--spec",
            "x<1",
            "--signals",
            "s.csv",
            "--smooth",
            "abc",
        ],
        "abc",
    );
    fails(&["spec", "frobnicate"], "frobnicate");
    fails(&["--no-such-flag"], "--no-such-flag");
}

#[test]
fn a_panic_is_one_line_and_exit_2() {
    fails(&["internal-panic"], "internal error");
}

#[test]
fn help_and_version_succeed() {
    assert!(ok(&["--help"]).contains("spec"));
    assert!(ok(&["spec", "eval", "--help"]).contains("--signals"));
    assert!(ok(&["--version"]).starts_with("tfstl "));
}
