//! Generated demonstrations: every run satisfies the spec and is consistent with the bicycle,
//! the files are deterministic and round-trip bit for bit, malformed files are rejected with
//! the file, line and reason, and the standardisation matches an independent computation.

use std::path::{Path, PathBuf};
use tfstl::dynamics::Dynamics;
use tfstl::rng::Rng;
use tfstl_tools::demos::driver::Scene;
use tfstl_tools::demos::index::{Meta, Origin, read_index, write_dir};
use tfstl_tools::demos::{Demo, DemoError, GenerateOptions, csv, generate, load, stats};
use tfstl_tools::task::{NU, NX, Task};

mod common;
use common::TmpDir;

/// Relative tolerance of the f64-accumulated standardisation against a two-pass reference.
const STATS_TOL: f64 = 1e-5;

fn opts(seed: u64, count: usize) -> GenerateOptions {
    GenerateOptions {
        count,
        seed,
        ..GenerateOptions::default()
    }
}

fn check_run(task: &Task, d: &Demo) {
    let bike = task.dynamics();
    let (lo, hi) = bike.control_bounds();
    assert_eq!(d.states.len(), 56);
    assert_eq!(d.controls.len(), 55);
    let x_cov = d.env.params()[0];
    assert!((1.0..10.0).contains(&x_cov), "{x_cov}");
    assert!(task.in_initial_set(&d.states[0]), "{:?}", d.states[0]);
    // The stored ρ is the exact robustness of the stored states, and positive.
    let rho = task.robustness(&d.env, &d.states).expect("rho");
    assert_eq!(rho.to_bits(), d.rho.to_bits());
    assert!(rho > 0.0, "rho {rho}");
    for t in 0..55 {
        let u = d.controls[t];
        assert!((0..NU).all(|j| u[j] >= lo[j] && u[j] <= hi[j]), "{u:?}");
        // Controls are the applied ones: the next state is exactly the model's step.
        assert_eq!(bike.step(&d.states[t], &u), d.states[t + 1], "t = {t}");
        assert!(bike.check_state(&d.states[t + 1]).is_ok());
        // A joystick with rate limits: no jumps (|Δδ| ≤ 0.8 rad/s · Δt, |Δa| ≤ 4 m/s³ · Δt).
        if t > 0 {
            let p = d.controls[t - 1];
            assert!(
                (u[1] - p[1]).abs() <= 0.4 + 1e-6,
                "δ jump at {t}: {p:?} → {u:?}"
            );
            assert!(
                (u[0] - p[0]).abs() <= 2.0 + 1e-6,
                "a jump at {t}: {p:?} → {u:?}"
            );
        }
    }
    // It ends standing still inside the goal.
    let last = d.states[55];
    assert_eq!(last[3], 0.0);
    assert!(((last[0] - 5.0).hypot(last[1] - 13.0)) < 1.0, "{last:?}");
    // Round the obstacle on the natural side.
    let roles = task.driver().expect("driver roles");
    let scene = Scene::new(task, roles, &d.env).expect("scene");
    assert_eq!(scene.passed_side(&d.states), Some(scene.natural_side()));
}

#[test]
fn every_generated_run_satisfies_the_spec() {
    let task = Task::coverage();
    for seed in [0, 1, 2, 7, 42, 2024] {
        let g = generate(&task, &opts(seed, 32)).expect("generate");
        assert_eq!(g.demos.len(), 32);
        assert_eq!((g.tries.len(), g.starts.len()), (32, 32));
        for d in &g.demos {
            check_run(&task, d);
        }
        // Trial-to-trial variation: different environments, starts and paths.
        let x0s: Vec<_> = g.demos.iter().map(|d| d.states[0]).collect();
        assert!(x0s.windows(2).all(|w| w[0] != w[1]));
    }
}

#[test]
fn natural_side_follows_the_environment() {
    // The obstacle sits right of the straight line coverage → goal for x_cov > 5 (so the
    // shorter way passes it on the left, the disc on the right: clockwise), left for x_cov < 5.
    use tfstl_tools::demos::path::Side;
    let task = Task::coverage();
    let roles = task.driver().expect("roles");
    for (x, want) in [
        (1.0, Side::Ccw),
        (4.0, Side::Ccw),
        (6.0, Side::Cw),
        (10.0, Side::Cw),
    ] {
        let env = task.env(&[x]).expect("env");
        let s = Scene::new(&task, roles, &env).expect("scene");
        assert_eq!(s.natural_side(), want, "x_cov {x}");
    }
}

#[test]
fn demonstration_i_does_not_depend_on_the_count() {
    let task = Task::coverage();
    let a = generate(&task, &opts(5, 4)).expect("generate");
    let b = generate(&task, &opts(5, 6)).expect("generate");
    assert_eq!(a.demos[..], b.demos[..4]);
    let c = generate(&task, &opts(6, 4)).expect("generate");
    assert_ne!(a.demos, c.demos);
}

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .expect("list")
        .map(|e| {
            let e = e.expect("entry");
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).expect("read"),
            )
        })
        .collect();
    v.sort();
    v
}

fn write(task: &Task, dir: &Path, demos: &[Demo], force: bool) -> Result<Vec<PathBuf>, DemoError> {
    write_dir(
        dir,
        task,
        demos,
        Origin::Generated {
            driver: "test".into(),
            seed: 0,
            count: demos.len(),
        },
        &[Meta::default()],
        force,
    )
}

#[test]
fn same_seed_same_bytes() {
    let task = Task::coverage();
    let (a, b, c) = (TmpDir::new("a"), TmpDir::new("b"), TmpDir::new("c"));
    for (dir, seed) in [(&a, 11), (&b, 11), (&c, 12)] {
        let g = generate(&task, &opts(seed, 8)).expect("generate");
        write(&task, &dir.0, &g.demos, false).expect("write");
    }
    let (fa, fb, fc) = (files(&a.0), files(&b.0), files(&c.0));
    assert_eq!(fa.len(), 9);
    assert_eq!(fa, fb);
    assert_ne!(fa, fc);
    // A folder with demonstrations is not overwritten unless forced; forcing removes stale
    // runs.
    let g = generate(&task, &opts(11, 3)).expect("generate");
    let e = write(&task, &a.0, &g.demos, false).unwrap_err().to_string();
    assert!(
        e.contains("already holds demonstrations") && e.contains("--force"),
        "{e}"
    );
    write(&task, &a.0, &g.demos, true).expect("forced");
    assert_eq!(files(&a.0).len(), 4);
}

#[test]
fn csv_round_trips_bit_for_bit() {
    let task = Task::coverage();
    let g = generate(&task, &opts(3, 4)).expect("generate");
    for d in &g.demos {
        let text = csv::write(&task, d);
        let r = csv::read("demo.csv", &text, &task).expect("read");
        assert_eq!(r.env, d.env);
        assert_eq!(r.rho.map(f32::to_bits), Some(d.rho.to_bits()));
        let bits = |s: &[[f32; NX]]| s.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&r.states), bits(&d.states));
        let cbits = |s: &[[f32; NU]]| s.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(cbits(&r.controls), cbits(&d.controls));
        let first = text.lines().next().expect("comment");
        assert_eq!(
            first,
            format!(
                "# tfstl-demo v1 task=coverage x_cov={} rho={}",
                d.env.params()[0],
                d.rho
            )
        );
        assert_eq!(text.lines().nth(1), Some("t,x,y,psi,V,a,delta"));
        assert!(text.lines().last().expect("rows").ends_with(",,"));
        assert_eq!(text.lines().count(), 58);
    }
    // Arbitrary values a state may hold (subnormals, −0, up to the plant's limit) survive too.
    let mut rng = Rng::new(9);
    let bike = task.dynamics();
    let (lo, hi) = bike.control_bounds();
    let mut any = || loop {
        let v = f32::from_bits(rng.next_u32());
        if v.abs() <= tfstl::dynamics::Bicycle::LIMIT {
            return v;
        }
    };
    for _ in 0..50 {
        let mut states = Vec::new();
        for k in 0..56 {
            let v = [0.0, -0.0, 5.0, f32::from_bits(1), 2.5e-3][k % 5];
            states.push([any(), any(), any(), v]);
        }
        let controls = (0..55usize)
            .map(|k| {
                let f = (k as f32) / 55.0;
                [
                    lo[0] + f * (hi[0] - lo[0]),
                    if k.is_multiple_of(2) { -0.0 } else { hi[1] },
                ]
            })
            .collect();
        let d = Demo {
            env: task.env(&[any()]).expect("env"),
            states,
            controls,
            rho: any(),
        };
        let text = csv::write(&task, &d);
        let r = csv::read("x.csv", &text, &task).expect("read");
        let back = Demo {
            env: r.env,
            states: r.states,
            controls: r.controls,
            rho: r.rho.expect("rho"),
        };
        assert_eq!(csv::write(&task, &back), text);
        assert!(
            back.states
                .iter()
                .flatten()
                .zip(d.states.iter().flatten())
                .all(|(a, b)| a.to_bits() == b.to_bits())
        );
    }
}

#[test]
fn load_gives_the_runs_and_their_standardisation() {
    let task = Task::coverage();
    let dir = TmpDir::new("load");
    let g = generate(&task, &opts(4, 6)).expect("generate");
    write(&task, &dir.0, &g.demos, false).expect("write");
    let set = load(&dir.0, &task).expect("load");
    assert_eq!(set.demos, g.demos);
    assert_eq!(set.stats, stats(&g.demos));
    // Two-pass f64 reference: states over all 56 samples, controls over all 55.
    let mut cols: Vec<Vec<f64>> = vec![Vec::new(); NX + NU];
    for d in &g.demos {
        for s in &d.states {
            for i in 0..NX {
                cols[i].push(s[i] as f64);
            }
        }
        for u in &d.controls {
            for j in 0..NU {
                cols[NX + j].push(u[j] as f64);
            }
        }
    }
    assert_eq!((cols[0].len(), cols[NX].len()), (6 * 56, 6 * 55));
    for (i, c) in cols.iter().enumerate() {
        let n = c.len() as f64;
        let mean = c.iter().sum::<f64>() / n;
        let var = c.iter().map(|v| (v - mean) * (v - mean)).sum::<f64>() / n;
        let (m, s) = (set.stats.mean[i] as f64, set.stats.std[i] as f64);
        assert!(
            (m - mean).abs() <= STATS_TOL * mean.abs().max(1.0),
            "{i}: {m} vs {mean}"
        );
        assert!(
            (s - var.sqrt()).abs() <= STATS_TOL * var.sqrt().max(1.0),
            "{i}: {s}"
        );
        assert!(s > 0.0);
    }
    let index = read_index(&dir.0).expect("index");
    assert_eq!(index.demos.len(), 6);
    assert_eq!(index.demos[2].file, "demo-002.csv");
    assert_eq!(index.stats.mean, set.stats.mean.to_vec());
    // A folder of another task's runs is refused.
    let other = Task::from_toml(
        &tfstl_tools::task::COVERAGE_TOML.replacen("name = \"coverage\"", "name = \"other\"", 1),
        "other.toml",
    )
    .expect("task");
    let e = load(&dir.0, &other).unwrap_err().to_string();
    assert!(e.contains("task `coverage`, not `other`"), "{e}");
}

/// A valid demonstration file, one line of which `edit` may replace.
fn valid_text() -> String {
    let task = Task::coverage();
    let g = generate(&task, &opts(8, 1)).expect("generate");
    csv::write(&task, &g.demos[0])
}

fn bad(text: &str, line: Option<usize>, want: &str) {
    let task = Task::coverage();
    match csv::read("f.csv", text, &task) {
        Ok(_) => panic!("accepted; wanted {want}"),
        Err(DemoError::Csv {
            file,
            line: l,
            message,
        }) => {
            assert_eq!(file, "f.csv");
            assert_eq!(l, line, "{message}");
            assert!(message.contains(want), "{message:?} lacks {want:?}");
            let full = DemoError::Csv {
                file,
                line: l,
                message,
            }
            .to_string();
            assert_eq!(full.lines().count(), 1, "{full}");
        }
        Err(e) => panic!("{e}"),
    }
}

fn with_line(text: &str, n: usize, new: &str) -> String {
    let mut lines: Vec<&str> = text.lines().collect();
    lines[n - 1] = new;
    lines.join("\n") + "\n"
}

#[test]
fn malformed_csv_is_rejected_with_file_line_and_reason() {
    let ok = valid_text();
    let task = Task::coverage();
    assert!(csv::read("f.csv", &ok, &task).is_ok());
    // Lenient about line ends, blank lines and spaces around fields.
    let loose = ok
        .replace('\n', "\r\n")
        .replace(",", " , ")
        .replacen("\r\n", "\r\n\r\n", 2);
    let r = csv::read("f.csv", &loose, &task).expect("loose");
    assert_eq!(r, csv::read("f.csv", &ok, &task).expect("ok"));

    let lines: Vec<&str> = ok.lines().collect();
    let no_comment = lines[1..].join("\n");
    bad(&no_comment, Some(1), "expected the comment line");
    bad(
        &with_line(&ok, 1, "# tfstl-demo v1 task=coverage"),
        Some(1),
        "missing the environment parameter x_cov=",
    );
    bad(
        &with_line(&ok, 1, "# tfstl-demo v2 task=coverage x_cov=3"),
        Some(1),
        "unsupported version `v2`",
    );
    bad(
        &with_line(&ok, 1, "# tfstl-demo v1 task=parking x_cov=3"),
        Some(1),
        "task=parking",
    );
    bad(
        &with_line(&ok, 1, "# tfstl-demo v1 task=coverage x_cov=abc"),
        Some(1),
        "not a finite number",
    );
    bad(
        &with_line(&ok, 1, "# tfstl-demo v1 task=coverage x_cov=3 y_cov=1"),
        Some(1),
        "unknown key `y_cov`",
    );
    let no_header = [&lines[..1], &lines[2..]].concat().join("\n");
    bad(
        &no_header,
        Some(2),
        "expected the header `t,x,y,psi,V,a,delta`",
    );
    bad(&with_line(&ok, 5, "2,1,2,3"), Some(5), "expected 7 fields");
    bad(
        &with_line(&ok, 5, "2,1,2,3,0.5,0.1,0.1,9"),
        Some(5),
        "expected 7 fields",
    );
    bad(
        &with_line(&ok, 6, "3,1,two,3,0.5,0.1,0.1"),
        Some(6),
        "column y: `two` is not a number",
    );
    bad(
        &with_line(&ok, 7, "4,1,2,NaN,0.5,0.1,0.1"),
        Some(7),
        "column psi: `NaN` is not finite",
    );
    bad(
        &with_line(&ok, 7, "4,inf,2,1,0.5,0.1,0.1"),
        Some(7),
        "column x: `inf` is not finite",
    );
    bad(
        &with_line(&ok, 8, "9,1,2,1,0.5,0.1,0.1"),
        Some(8),
        "column t: expected 5",
    );
    bad(
        &with_line(&ok, 8, "5,1,2,1,6,0.1,0.1"),
        Some(8),
        "invalid state",
    );
    bad(
        &with_line(&ok, 8, "5,1,2,1,0.5,,0.1"),
        Some(8),
        "column a is empty",
    );
    bad(
        &with_line(&ok, 8, "5,1,2,1,0.5,0.1,0.5"),
        Some(8),
        "outside the control bounds",
    );
    bad(
        &with_line(&ok, 58, "55,1,2,1,0,0.1,0.1"),
        Some(58),
        "must leave a and delta empty",
    );
    let short = lines[..40].join("\n");
    bad(&short, Some(40), "wrong length: 38 rows, the task needs 56");
    let long = format!("{ok}56,1,2,1,0,,\n");
    bad(&long, Some(59), "wrong length: more than 56 rows");
    match csv::read("f.csv", "", &task) {
        Err(e) => assert_eq!(e.to_string(), "f.csv: empty file"),
        Ok(_) => panic!("empty accepted"),
    }
}
