//! `tfstl report --quick`: runs end to end (tiny models trained in seconds), writes report.md
//! whose tables are well-formed (header, separator, rows as wide as the header, the expected
//! row counts, numeric cells that parse) and the PNGs it links to.

mod common;

use common::{Tmp, TmpDir, fails, stderr, stdout, tfstl};
use std::path::Path;

/// A markdown table: header and rows of trimmed cells.
#[derive(Debug)]
struct Md {
    header: Vec<String>,
    rows: Vec<Vec<String>>,
}

fn cells(line: &str) -> Option<Vec<String>> {
    let l = line.trim();
    let inner = l.strip_prefix('|')?.strip_suffix('|')?;
    // Split on `|` not preceded by a backslash.
    let mut out = vec![String::new()];
    let mut prev = ' ';
    for ch in inner.chars() {
        if ch == '|' && prev != '\\' {
            out.push(String::new());
        } else {
            out.last_mut().unwrap().push(ch);
        }
        prev = ch;
    }
    Some(out.into_iter().map(|c| c.trim().to_owned()).collect())
}

fn is_separator(c: &[String]) -> bool {
    c.iter().all(|x| {
        let t = x.trim_start_matches(':').trim_end_matches(':');
        t.len() >= 3 && t.chars().all(|ch| ch == '-')
    })
}

/// Every table of `md`; panics on a malformed one.
fn tables(md: &str) -> Vec<Md> {
    let lines: Vec<&str> = md.lines().collect();
    let mut out = Vec::new();
    let mut i = 0;
    while i < lines.len() {
        let Some(header) = cells(lines[i]) else {
            i += 1;
            continue;
        };
        let sep = cells(lines.get(i + 1).copied().unwrap_or("")).expect("a separator row");
        assert!(
            is_separator(&sep),
            "bad separator under {header:?}: {sep:?}"
        );
        assert_eq!(sep.len(), header.len(), "separator width {header:?}");
        let mut rows = Vec::new();
        i += 2;
        while let Some(r) = lines.get(i).and_then(|l| cells(l)) {
            assert_eq!(r.len(), header.len(), "row width in {header:?}: {r:?}");
            rows.push(r);
            i += 1;
        }
        out.push(Md { header, rows });
    }
    out
}

/// The number in a cell: `+0.123`, `12.5`, `3/16 (19 %)` (the count), `48 %`.
fn number(cell: &str) -> Option<f64> {
    let head = cell
        .split(['/', ' ', '%'])
        .next()
        .unwrap_or("")
        .trim_start_matches('+');
    head.parse::<f64>().ok().filter(|v| v.is_finite())
}

fn column(t: &Md, name: &str) -> usize {
    t.header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column `{name}` in {:?}", t.header))
}

fn numeric(t: &Md, names: &[&str]) {
    for n in names {
        let c = column(t, n);
        for r in &t.rows {
            assert!(number(&r[c]).is_some(), "`{n}` cell `{}` in {r:?}", r[c]);
        }
    }
}

#[test]
fn quick_report_is_complete_and_well_formed() {
    let dir = TmpDir::new("report");
    let o = tfstl(&["report", "--out", dir.path(), "--quick", "--threads", "2"]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stdout(&o).contains("report.md"));
    let md = std::fs::read_to_string(dir.0.join("report.md")).expect("report.md");
    let t = tables(&md);
    assert_eq!(t.len(), 5, "γ, K, x_cov = 11, trials, run time: {t:#?}");
    let (gamma, k, ood, trials, time) = (&t[0], &t[1], &t[2], &t[3], &t[4]);

    assert_eq!(gamma.rows.len(), 5);
    assert_eq!(k.rows.len(), 6);
    for a in [gamma, k] {
        numeric(a, &["success (ρ > 0)", "mean ρ", "median ρ", "p10 ρ"]);
        let c = column(a, "obstacle left / right / never");
        for r in &a.rows {
            let n: Vec<usize> = r[c].split(" / ").map(|x| x.parse().unwrap()).collect();
            assert_eq!(n.iter().sum::<usize>(), 16, "{r:?}");
        }
    }
    assert!(gamma.rows[0][column(gamma, "paper")].contains("one side"));

    assert_eq!(ood.rows.len(), 5);
    numeric(
        ood,
        &[
            "paper ρ (one run)",
            "ours ρ (run from the centre)",
            "ours success (random x0)",
            "median ρ",
        ],
    );
    let labels: Vec<&str> = ood.rows.iter().map(|r| r[0].as_str()).collect();
    assert_eq!(labels, ["open-loop", "TF", "TF*-1", "TF*-3", "baseline"]);
    let paper = column(ood, "paper ρ (one run)");
    assert_eq!(number(&ood.rows[3][paper]), Some(0.42));

    assert_eq!(trials.rows.len(), 5);
    numeric(
        trials,
        &[
            "paper success",
            "ours success",
            "mean ρ",
            "wall median ms",
            "wall p99 ms",
            "wall max ms",
            "CPU p99 ms",
            "steps > 300 ms",
        ],
    );
    assert_eq!(
        number(&trials.rows[0][column(trials, "paper success")]),
        Some(48.0)
    );

    assert!(time.rows.len() >= 5, "{time:?}");
    numeric(time, &["seconds"]);
    assert_eq!(time.rows.last().unwrap()[0], "total");

    // Every linked figure exists and is a PNG.
    let links: Vec<&str> = md
        .lines()
        .filter_map(|l| l.strip_prefix("!["))
        .filter_map(|l| l.split_once("](").map(|(_, r)| r.trim_end_matches(')')))
        .collect();
    assert_eq!(links.len(), 6, "{links:?}");
    for l in links {
        let bytes = std::fs::read(Path::new(&dir.0).join(l)).expect(l);
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n", "{l}");
    }
    std::fs::remove_dir_all(&dir.0).unwrap();
}

#[test]
fn report_bad_input_is_one_line_and_exit_2() {
    fails(&["report"], "--out");
    let dir = Tmp::new("report-bad");
    let junk = Tmp::with(
        "junk.tfw",
        b"junk junk junk junk junk junk junk junk junk junk",
    );
    fails(
        &[
            "report",
            "--out",
            dir.path(),
            "--quick",
            "--weights",
            junk.path(),
        ],
        "bad magic",
    );
    fails(
        &["report", "--out", dir.path(), "--quick", "--threads", "0"],
        "--threads",
    );
    let _ = std::fs::remove_dir_all(&dir.0);
}
