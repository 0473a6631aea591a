//! The coverage task as data: the shipped file, round trips, rejections with one clear line,
//! hand-computed signals and robustness, and environment images.

use tfstl::dynamics::Bicycle;
use tfstl::rng::Rng;
use tfstl::stl::SignalMap;
use tfstl_tools::spec::{SignalNames, parse_host, print};
use tfstl_tools::task::{COVERAGE_TOML, Channel, Env, NX, Shape, Task, TaskError};

/// Absolute tolerance for f32 signals against f64 hand values (a few ulp at |d| ≈ 10).
const SIGNAL_TOL: f64 = 1e-5;

fn coverage() -> Task {
    Task::coverage()
}

fn env(x_cov: f32) -> Env {
    coverage().env(&[x_cov]).expect("env")
}

#[test]
fn shipped_file_is_the_built_in_one_and_matches_design() {
    let on_disk = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../tasks/coverage.toml"
    ))
    .expect("tasks/coverage.toml");
    assert_eq!(on_disk, COVERAGE_TOML);
    let t = coverage();
    assert_eq!(t.name(), "coverage");
    assert_eq!((t.horizon(), t.n_states()), (55, 56));
    assert_eq!(t.dynamics(), Bicycle::PAPER);
    assert_eq!(t.env_names(), ["x_cov"]);
    assert_eq!(t.env_range(), (&[1.0f32][..], &[10.0f32][..]));
    assert_eq!(t.ood_env(), Some(Env::new(vec![11.0])));
    let (lo, hi) = t.initial_set();
    assert_eq!(lo, [2.0, -4.0, std::f32::consts::FRAC_PI_4, 0.0]);
    assert_eq!(hi, [8.0, -2.0, 3.0 * std::f32::consts::FRAC_PI_4, 2.0]);
    assert_eq!(t.signal_names(), ["d_cov", "d_goal", "d_obs", "V"]);
    assert_eq!(
        t.spec_text(),
        "cov = d_cov < 0 & V < 2; goal = d_goal < 0 & V < 0.5; obs = d_obs < 0; \
         ((F G[0,8] cov) U (F G goal)) & G !obs"
    );
    // The formula is the paper's coverage spec over these signal names.
    let mut names = SignalNames::fixed(t.signal_names().iter().cloned());
    let want = parse_host(t.spec_text(), &mut names).expect("spec");
    assert_eq!(
        print(&t.formula(), names.names()),
        print(&want, names.names())
    );
    assert_eq!(t.formula().len(), 15);
    assert_eq!(
        t.channels(),
        [
            Channel::Initial,
            Channel::Region(2),
            Channel::Region(0),
            Channel::Region(1)
        ]
    );
    let w = t.world();
    assert_eq!((w.x, w.y), ([-4.0, 16.0], [-5.0, 15.0]));
}

#[test]
fn toml_round_trips() {
    let t = coverage();
    let text = t.to_toml();
    let back = Task::from_toml(&text, "round trip").expect("re-parse");
    assert_eq!(back, t);
    assert_eq!(back.file(), t.file());
    assert_eq!(back.to_toml(), text);
    assert_eq!(back.signals_template(), t.signals_template());
    assert_eq!(back.formula(), t.formula());
}

#[test]
fn load_by_name_and_by_path() {
    assert_eq!(Task::load("coverage").expect("built in"), coverage());
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../tasks/coverage.toml");
    assert_eq!(Task::load(path).expect("path"), coverage());
    let e = Task::load("parking").unwrap_err().to_string();
    assert!(e.contains("unknown task") && e.contains("coverage"), "{e}");
    let e = Task::load("/nonexistent/x.toml").unwrap_err().to_string();
    assert!(e.starts_with("/nonexistent/x.toml: cannot read"), "{e}");
}

/// `COVERAGE_TOML` with `from` replaced by `to` (which must occur).
fn edited(from: &str, to: &str) -> String {
    assert!(COVERAGE_TOML.contains(from), "{from}");
    COVERAGE_TOML.replacen(from, to, 1)
}

fn rejects(src: &str, want: &[&str]) -> TaskError {
    let e = Task::from_toml(src, "t.toml").expect_err("should be rejected");
    let line = e.to_string();
    assert_eq!(line.lines().count(), 1, "{line:?}");
    assert!(line.starts_with("t.toml"), "{line}");
    for w in want {
        assert!(line.contains(w), "{line:?} lacks {w:?}");
    }
    e
}

#[test]
fn bad_toml_is_rejected_with_one_clear_line() {
    // Syntax and schema errors carry line:column.
    let e = rejects(&edited("horizon = 55", "horizon = 55 55"), &["t.toml:"]);
    assert!(e.at.is_some(), "{e:?}");
    let e = rejects(
        &edited("l_r = 0.7", "l_rr = 0.7"),
        &["unknown field `l_rr`"],
    );
    assert_eq!(e.at.map(|a| a.0), Some(17), "{e}");
    rejects(
        &edited("radius = 2.0\n", ""),
        &["regions[0].radius", "needs `radius`"],
    );
    rejects(&edited("horizon = 55", "horizon = -1"), &["t.toml:"]);
    rejects(
        &edited("horizon = 55", "horizon = 0"),
        &["horizon", "outside"],
    );
    // Semantic errors name the key.
    rejects(
        &edited("l_f = 0.5", "l_f = -0.5"),
        &["dynamics", "l_f must be > 0"],
    );
    rejects(
        &edited("lo = [1.0]", "lo = [12.0]"),
        &["env.lo[0]", "above env.hi[0]"],
    );
    rejects(
        &edited("ood = [11.0]", "ood = [11.0, 2.0]"),
        &["env.ood", "expected 1"],
    );
    rejects(
        &edited(
            "hi = [8.0, -2.0, 2.356194490192345, 2.0]",
            "hi = [8.0, -2.0, 2.4, 6.0]",
        ),
        &["initial", "speed range"],
    );
    rejects(
        &edited("y = [-5.0, 15.0]", "y = [-5.0, 14.0]"),
        &["world", "square"],
    );
    rejects(
        &edited("radius = 1.5", "radius = -1.5"),
        &["regions[1]", "negative radius"],
    );
    rejects(
        &edited("shape = \"disc\"", "shape = \"blob\""),
        &["regions[0].shape", "blob"],
    );
    rejects(
        &edited("field = \"centre_x\"", "field = \"lo_x\""),
        &["regions[0].moves[0].field", "not a field of a disc"],
    );
    rejects(
        &edited("param = \"x_cov\"", "param = \"y_cov\""),
        &["regions[0].moves[0].param", "y_cov"],
    );
    rejects(
        &edited(
            "channels = [\"initial\", \"goal\"",
            "channels = [\"initial\", \"gaol\"",
        ),
        &["image.channels[1]", "gaol"],
    );
    rejects(
        &edited("distance_to = \"goal\"", "distance_to = \"home\""),
        &["signals[1].distance_to"],
    );
    rejects(
        &edited("component = 3", "component = 4"),
        &["signals[3].component", "outside 0..4"],
    );
    rejects(
        &edited("name = \"V\"", "name = \"d_cov\""),
        &["signals[3].name", "d_cov"],
    );
    rejects(
        &edited("V < 0.5", "W < 0.5"),
        &["spec", "unknown signal `W`", "d_cov, d_goal, d_obs, V"],
    );
    rejects(
        &edited("avoid = \"obstacle\"", "avoid = \"rock\""),
        &["driver.avoid", "rock"],
    );
    rejects(
        &edited("name = \"coverage\"", "name = \"a b\""),
        &["name", "`a b`"],
    );
}

#[test]
fn template_for_an_environment_gives_hand_distances() {
    let t = coverage();
    let tpl = t.signals_template();
    assert_eq!(tpl.terms.len(), 2);
    for x_cov in [1.0f32, 3.7, 10.0, 11.0] {
        let set = t.signals(&env(x_cov)).expect("signals");
        assert_eq!(set.len(), 4);
        let xc = x_cov as f64;
        let hand = |x: f64, y: f64, v: f64| {
            [
                (x - xc).hypot(y - 3.5) - 2.0,
                (x - 5.0).hypot(y - 13.0) - 1.0,
                (x - (xc + 5.0) / 2.0).hypot(y - 9.0) - 1.5,
                v,
            ]
        };
        for &(x, y, v) in &[
            (1.0, 2.0, 0.3),
            (5.0, 13.0, 0.0),
            (4.0, 9.5, 1.9),
            (-3.0, 14.0, 4.0),
        ] {
            let state = [x as f32, y as f32, 0.4, v as f32];
            let want = hand(x, y, v);
            for i in 0..4 {
                let got = set.map(i).expect("map").eval(&state) as f64;
                assert!(
                    (got - want[i]).abs() <= SIGNAL_TOL,
                    "x_cov {x_cov} signal {i} at {state:?}: {got} vs {}",
                    want[i]
                );
            }
        }
        assert_eq!(
            set.map(2),
            Some(&SignalMap::Circle {
                x: 0,
                y: 1,
                centre: [2.5 + 0.5 * x_cov, 9.0],
                radius: 1.5
            })
        );
    }
}

#[test]
fn robustness_of_a_hand_trajectory() {
    let t = coverage();
    let e = env(5.0);
    // Ten samples at the coverage centre at 1 m/s, then the goal centre at 0.2 m/s:
    // cover margin min(2, 2 − 1) = 1, goal margin min(1, 0.5 − 0.2) = 0.3, obstacle
    // clearance min(5.5, 4) − 1.5 = 2.5; ρ = 0.3.
    let mut states = vec![[5.0f32, 3.5, 1.57, 1.0]; 10];
    states.extend(vec![[5.0f32, 13.0, 1.57, 0.2]; 46]);
    let rho = t.robustness(&e, &states).expect("rho");
    assert!((rho - 0.3).abs() < 1e-6, "{rho}");
    // Eight samples in coverage are one too few: every 9-sample window holds a goal sample,
    // where cov's ρ is −d_cov = −(9.5 − 2).
    let mut short = vec![[5.0f32, 3.5, 1.57, 1.0]; 8];
    short.extend(vec![[5.0f32, 13.0, 1.57, 0.2]; 48]);
    let rho = t.robustness(&e, &short).expect("rho");
    assert!((rho + 7.5).abs() < 1e-5, "{rho}");
    // Through the obstacle centre: −1.5.
    let mut hit = states.clone();
    hit[20] = [5.0, 9.0, 1.57, 1.0];
    let rho = t.robustness(&e, &hit).expect("rho");
    assert!((rho + 1.5).abs() < 1e-6, "{rho}");
    assert!(t.robustness(&e, &[]).is_err());
}

#[test]
fn sampling_stays_in_range_and_is_seeded() {
    let t = coverage();
    let mut a = Rng::new(3);
    let mut b = Rng::new(3);
    let (lo, hi) = t.initial_set();
    for _ in 0..500 {
        let e = t.sample_env(&mut a);
        assert_eq!(e, t.sample_env(&mut b));
        let x = e.params()[0];
        assert!((1.0..10.0).contains(&x), "{x}");
        assert_eq!(t.env_params(&e), vec![x]);
        let x0 = t.sample_x0(&mut a);
        assert_eq!(x0, t.sample_x0(&mut b));
        assert!((0..NX).all(|i| x0[i] >= lo[i] && x0[i] <= hi[i]), "{x0:?}");
        assert!(t.in_initial_set(&x0));
    }
    assert!(t.env(&[1.0, 2.0]).is_err());
    assert!(t.env(&[f32::NAN]).is_err());
}

/// The pixel whose cell holds `(x, y)` in a `side`-pixel image of the coverage world.
fn pixel(t: &Task, side: usize, x: f64, y: f64) -> (usize, usize) {
    t.world().pixel_of(side, [x, y]).expect("inside the window")
}

#[test]
fn rendering_puts_regions_in_their_channels() {
    let t = coverage();
    let e = env(3.0); // coverage (3, 3.5), obstacle (4, 9), goal (5, 13)
    for side in [1usize, 7, 48, 100, 480] {
        let img = t.render(&e, side).expect("render");
        assert_eq!((img.channels, img.side), (4, side));
        assert_eq!(img.data.len(), 4 * side * side);
        assert!(img.data.iter().all(|&p| p <= 1));
    }
    let side = 480;
    let img = t.render(&e, side).expect("render");
    let centres = [
        (5.0, -3.0), // initial set
        (5.0, 13.0), // goal
        (3.0, 3.5),  // coverage
        (4.0, 9.0),  // obstacle
    ];
    for (c, &(x, y)) in centres.iter().enumerate() {
        let (r, col) = pixel(&t, side, x, y);
        for k in 0..4 {
            let want = if k == c { 0 } else { 1 };
            assert_eq!(img.get(k, r, col), Some(want), "channel {k} at ({x}, {y})");
        }
    }
    // Row 0 is the top (max y): the goal lies in the upper part, the initial set in the lower.
    let (goal_row, _) = pixel(&t, side, 5.0, 13.0);
    let (init_row, _) = pixel(&t, side, 5.0, -3.0);
    assert!(
        goal_row < side / 4 && init_row > 3 * side / 4,
        "{goal_row} {init_row}"
    );
    assert_eq!(pixel(&t, side, -3.99, 14.99), (0, 0));
    // Region areas: pixel counts match π r² and the box area to within the boundary pixels.
    let px = 20.0 / side as f64;
    let area = |c: usize| {
        img.data[c * side * side..(c + 1) * side * side]
            .iter()
            .filter(|&&p| p == 0)
            .count() as f64
            * px
            * px
    };
    let boundary = |perimeter: f64| perimeter * px;
    let pi = std::f64::consts::PI;
    assert!((area(0) - 12.0).abs() <= boundary(16.0), "{}", area(0));
    assert!((area(1) - pi).abs() <= boundary(2.0 * pi), "{}", area(1));
    assert!(
        (area(2) - 4.0 * pi).abs() <= boundary(4.0 * pi),
        "{}",
        area(2)
    );
    assert!(
        (area(3) - 2.25 * pi).abs() <= boundary(3.0 * pi),
        "{}",
        area(3)
    );
    // A pixel just outside the goal's edge is free, one just inside is the goal.
    let (r, c) = pixel(&t, side, 6.0 + 2.0 * px, 13.0);
    assert_eq!(img.get(1, r, c), Some(1));
    let (r, c) = pixel(&t, side, 6.0 - 2.0 * px, 13.0);
    assert_eq!(img.get(1, r, c), Some(0));
    // The nested-array forms agree with the flat one.
    let arr = img.to_array::<4, 480>().expect("shape");
    let mut own = vec![[[7u8; 48]; 48]; 4];
    let own: &mut [[[u8; 48]; 48]; 4] = (&mut own[..]).try_into().expect("4 channels");
    t.render_into(&e, own).expect("render_into");
    let small = t.render(&e, 48).expect("render");
    for k in 0..4 {
        for r in 0..480 {
            for c in 0..480 {
                assert_eq!(Some(arr[k][r][c]), img.get(k, r, c));
            }
        }
        for r in 0..48 {
            for c in 0..48 {
                assert_eq!(Some(own[k][r][c]), small.get(k, r, c));
            }
        }
    }
    assert!(img.to_array::<3, 480>().is_none());
    assert!(t.render(&e, 0).is_err());
}

#[test]
fn every_region_fits_the_window_for_every_environment() {
    let t = coverage();
    let w = t.world();
    for k in 0..=100 {
        let e = env(1.0 + 10.0 * k as f32 / 100.0); // 1 ..= 11 (OOD included)
        for s in t.channel_shapes(&e) {
            let (lo, hi) = match s {
                Shape::Disc { centre, radius } => (
                    [centre[0] - radius, centre[1] - radius],
                    [centre[0] + radius, centre[1] + radius],
                ),
                Shape::Box { lo, hi } => (lo, hi),
            };
            assert!(
                lo[0] as f64 >= w.x[0]
                    && hi[0] as f64 <= w.x[1]
                    && lo[1] as f64 >= w.y[0]
                    && hi[1] as f64 <= w.y[1],
                "{s:?} leaves the window"
            );
        }
    }
}
