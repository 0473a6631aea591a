//! `tfstl demos generate | import | plot` driven as a user would: files written, byte-identical
//! reruns, PNG output, and one stderr line with exit status 2 for every kind of bad input.

use std::path::Path;

mod common;
use common::{TmpDir, ok, s, stderr, stdout, tfstl};

/// Exit 2, exactly one `error: ` line on stderr containing every `want`, no panic.
fn fails(args: &[&str], want: &[&str]) -> String {
    let o = tfstl(args);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert_eq!(err.lines().count(), 1, "{err:?}");
    assert!(err.starts_with("error: ") && err.ends_with('\n'), "{err:?}");
    assert!(
        !err.contains("panicked") && !err.contains("internal error"),
        "{err}"
    );
    for w in want {
        assert!(err.contains(w), "{err:?} lacks {w:?}");
    }
    err
}

fn generate(dir: &Path, seed: &str, count: &str) -> String {
    ok(&[
        "demos",
        "generate",
        "--task",
        "coverage",
        "--count",
        count,
        "--seed",
        seed,
        "-o",
        s(dir),
    ])
}

fn read_dir_sorted(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .expect("list")
        .map(|e| {
            let e = e.expect("entry");
            let name = e.file_name().to_string_lossy().into_owned();
            (name, std::fs::read(e.path()).expect("read"))
        })
        .collect();
    v.sort();
    v
}

#[test]
fn generate_writes_32_runs_deterministically() {
    let t = TmpDir::new("gen");
    let (a, b) = (t.join("a"), t.join("b"));
    let out = generate(&a, "7", "32");
    assert_eq!(out.lines().count(), 33, "{out}");
    assert!(
        out.lines()
            .last()
            .expect("summary")
            .starts_with("wrote 32 demonstrations")
    );
    generate(&b, "7", "32");
    let (fa, fb) = (read_dir_sorted(&a), read_dir_sorted(&b));
    assert_eq!(fa.len(), 33);
    assert_eq!(fa, fb, "same seed, same bytes");
    assert_eq!(fa[0].0, "demo-000.csv");
    assert_eq!(fa[32].0, "index.json");
    let index: serde_json::Value = serde_json::from_slice(&fa[32].1).expect("json");
    assert_eq!(index["task"], "coverage");
    assert_eq!(index["horizon"], 55);
    assert_eq!(index["origin"]["generated"]["seed"], 7);
    let demos = index["demos"].as_array().expect("demos");
    assert_eq!(demos.len(), 32);
    assert!(demos.iter().all(|d| d["rho"].as_f64().expect("rho") > 0.0));
    // The default task is coverage; an existing folder needs --force.
    fails(
        &["demos", "generate", "--count", "2", "-o", s(&a)],
        &["already holds demonstrations", "--force"],
    );
    ok(&["demos", "generate", "--count", "2", "-o", s(&a), "--force"]);
    assert_eq!(read_dir_sorted(&a).len(), 3);
}

#[test]
fn plot_draws_a_png() {
    let t = TmpDir::new("plot");
    let dir = t.join("d");
    generate(&dir, "1", "10");
    let png = t.join("demos.png");
    let out = ok(&["demos", "plot", s(&dir), "-o", s(&png)]);
    assert!(out.contains("drew 10 demonstrations"), "{out}");
    let bytes = std::fs::read(&png).expect("png");
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    let w = u32::from_be_bytes(bytes[16..20].try_into().expect("width"));
    let h = u32::from_be_bytes(bytes[20..24].try_into().expect("height"));
    assert_eq!((w, h), (8 * 300, 2 * 324 + 44));
    fails(
        &["demos", "plot", s(&t.join("none")), "-o", s(&png)],
        &["index.json", "cannot read"],
    );
}

#[test]
fn import_canonicalises_and_reports() {
    let t = TmpDir::new("import");
    let src = t.join("src");
    generate(&src, "3", "3");
    // A recorded file in a looser layout: CRLF, spaces, a blank line.
    let text = std::fs::read_to_string(src.join("demo-001.csv")).expect("read");
    let loose = text
        .replace('\n', "\r\n")
        .replace(',', " ,")
        .replacen("\r\n", "\r\n\r\n", 1);
    let rec = t.join("recorded.csv");
    std::fs::write(&rec, loose).expect("write");
    let out_dir = t.join("out");
    let f0 = src.join("demo-000.csv");
    let out = ok(&["demos", "import", s(&f0), s(&rec), "-o", s(&out_dir)]);
    assert_eq!(out.lines().count(), 3, "{out}");
    assert!(
        out.contains("-> demo-001.csv") && out.contains("model residual 0e0"),
        "{out}"
    );
    assert_eq!(
        std::fs::read(out_dir.join("demo-001.csv")).expect("out"),
        text.as_bytes(),
        "canonical form"
    );
    assert_eq!(
        std::fs::read(out_dir.join("demo-000.csv")).expect("out"),
        std::fs::read(&f0).expect("in")
    );
    let index: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out_dir.join("index.json")).expect("index"))
            .expect("json");
    assert_eq!(index["origin"], "imported");
    assert_eq!(index["demos"][1]["source"], s(&rec));
    // A run through the obstacle is reported and fails the command unless allowed.
    let mut lines: Vec<String> = text.lines().map(str::to_owned).collect();
    let x_cov: f64 = lines[0]
        .split_whitespace()
        .find_map(|w| w.strip_prefix("x_cov="))
        .expect("x_cov")
        .parse()
        .expect("number");
    let row: Vec<String> = lines[20].split(',').map(str::to_owned).collect();
    lines[20] = format!(
        "{},{},9,{},{},{},{}",
        row[0],
        (x_cov + 5.0) / 2.0,
        row[3],
        row[4],
        row[5],
        row[6]
    );
    let crash = t.join("crash.csv");
    std::fs::write(&crash, lines.join("\n") + "\n").expect("write");
    let o = tfstl(&["demos", "import", s(&crash), "-o", s(&t.join("c"))]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stdout(&o).contains("VIOLATES") && stdout(&o).contains("nothing written"));
    assert!(!t.join("c").join("index.json").exists());
    ok(&[
        "demos",
        "import",
        s(&crash),
        "-o",
        s(&t.join("c")),
        "--allow-violating",
    ]);
    assert!(t.join("c").join("index.json").exists());
}

#[test]
fn malformed_imports_fail_with_one_line() {
    let t = TmpDir::new("bad");
    let src = t.join("src");
    generate(&src, "2", "1");
    let good = std::fs::read_to_string(src.join("demo-000.csv")).expect("read");
    let lines: Vec<&str> = good.lines().collect();
    let edit = |n: usize, new: &str| {
        let mut l = lines.clone();
        l[n - 1] = new;
        l.join("\n") + "\n"
    };
    let cases: Vec<(&str, String, &[&str])> = vec![
        (
            "no-header.csv",
            [&lines[..1], &lines[2..]].concat().join("\n"),
            &[":2:", "expected the header"],
        ),
        (
            "ragged.csv",
            edit(9, "6,1,2"),
            &[":9:", "expected 7 fields (t,x,y,psi,V,a,delta), found 3"],
        ),
        (
            "text.csv",
            edit(10, "7,1,2,three,0.5,0.1,0.1"),
            &[":10:", "`three` is not a number"],
        ),
        (
            "nan.csv",
            edit(11, "8,1,NaN,1,0.5,0.1,0.1"),
            &[":11:", "`NaN` is not finite"],
        ),
        (
            "short.csv",
            lines[..30].join("\n"),
            &[":30:", "wrong length: 28 rows, the task needs 56"],
        ),
        (
            "no-env.csv",
            lines[1..].join("\n"),
            &[":1:", "expected the comment line"],
        ),
        (
            "no-x.csv",
            edit(1, "# tfstl-demo v1 task=coverage rho=1"),
            &[":1:", "missing the environment parameter x_cov="],
        ),
        (
            "speed.csv",
            edit(12, "9,1,2,1,7,0.1,0.1"),
            &[":12:", "invalid state", "above the maximum"],
        ),
    ];
    for (name, text, want) in cases {
        let f = t.join(name);
        std::fs::write(&f, text).expect("write");
        let mut w = vec![name];
        w.extend_from_slice(want);
        fails(&["demos", "import", s(&f), "-o", s(&t.join("out"))], &w);
        assert!(!t.join("out").join("index.json").exists());
    }
    fails(
        &[
            "demos",
            "import",
            s(&t.join("missing.csv")),
            "-o",
            s(&t.join("out")),
        ],
        &["missing.csv", "cannot read"],
    );
    let o = tfstl(&["demos", "import", "-o", s(&t.join("out"))]);
    assert_eq!(o.status.code(), Some(2));
    assert_eq!(stderr(&o).lines().count(), 1, "{}", stderr(&o));
}

#[test]
fn bad_tasks_fail_with_one_line() {
    let t = TmpDir::new("task");
    let out = t.join("o");
    fails(
        &["demos", "generate", "--task", "parking", "-o", s(&out)],
        &["parking", "unknown task", "coverage"],
    );
    let toml = t.join("t.toml");
    std::fs::write(&toml, "name = \"x\"\nhorizon = 10\n").expect("write");
    fails(
        &["demos", "generate", "--task", s(&toml), "-o", s(&out)],
        &["t.toml:1:1", "missing field"],
    );
    let edited = tfstl_tools::task::COVERAGE_TOML.replace("radius = 1.0", "radius = -1.0");
    std::fs::write(&toml, edited).expect("write");
    fails(
        &["demos", "generate", "--task", s(&toml), "-o", s(&out)],
        &["t.toml: regions[2]", "negative radius"],
    );
    let no_driver = tfstl_tools::task::COVERAGE_TOML.replace("[driver]", "[unused]");
    std::fs::write(&toml, no_driver).expect("write");
    fails(
        &["demos", "generate", "--task", s(&toml), "-o", s(&out)],
        &["unknown field `unused`"],
    );
    // A task file without [driver] loads, but cannot be driven.
    let text = tfstl_tools::task::COVERAGE_TOML;
    let start = text.find("[driver]").expect("driver");
    let end = text[start..].find("[[regions]]").expect("regions") + start;
    std::fs::write(&toml, format!("{}{}", &text[..start], &text[end..])).expect("write");
    fails(
        &["demos", "generate", "--task", s(&toml), "-o", s(&out)],
        &["has no [driver] section"],
    );
}
