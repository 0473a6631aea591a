//! The PyTorch fixture through the CLI: `tfstl convert --from pytorch
//! policy.safetensors --task coverage`, then `tfstl rollout` with the fixture's x0 and image
//! (`--image`), TF, zero disturbance — every state of the recorded 55-step run within 1e-4;
//! and the recorded disturbance, given as a CSV file, likewise.

mod common;

use common::*;
use serde_json::Value;

// Tolerance table (absolute; states O(10), controls O(1)).
/// A printed state or control against the recorded float32 value.
const TOL: f64 = 1e-4;

fn rows(v: &Value) -> Vec<Vec<f64>> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|r| {
            r.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        })
        .collect()
}

/// `(states, controls)` of a rollout's CSV.
fn parse(out: &str) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let (mut xs, mut us) = (vec![], vec![]);
    for l in out.lines().skip(1).filter(|l| !l.starts_with("rho,")) {
        let f: Vec<&str> = l.split(',').collect();
        xs.push(f[1..5].iter().map(|v| v.parse().unwrap()).collect());
        if !f[5].is_empty() {
            us.push(f[5..7].iter().map(|v| v.parse().unwrap()).collect());
        }
    }
    (xs, us)
}

fn worst(got: &[Vec<f64>], want: &[Vec<f64>]) -> f64 {
    assert_eq!(got.len(), want.len());
    got.iter()
        .zip(want)
        .flat_map(|(g, w)| {
            assert_eq!(g.len(), w.len());
            g.iter().zip(w).map(|(a, b)| (a - b).abs())
        })
        .fold(0.0, f64::max)
}

#[test]
fn converted_fixture_rolls_out_like_pytorch() {
    let blob = Tmp::new("paper.tfw");
    let policy = fixture("policy.safetensors");
    let image = fixture("image.safetensors");
    let (policy, image) = (policy.to_str().unwrap(), image.to_str().unwrap());
    ok(&[
        "convert",
        "--from",
        "pytorch",
        policy,
        "--task",
        "coverage",
        "-o",
        blob.path(),
    ]);
    let e: Value =
        serde_json::from_slice(&std::fs::read(fixture("expected.json")).unwrap()).unwrap();
    let x0: Vec<String> = e["rollout"]["x0"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.to_string())
        .collect();
    let x0 = x0.join(",");
    let base = [
        "rollout",
        "--weights",
        blob.path(),
        "--x0",
        &x0,
        "--env",
        "x_cov=5.0",
        "--image",
        image,
        "--strategy",
        "tf",
    ];
    let nominal = &e["rollout"]["nominal"];
    let (xs, us) = parse(&ok(&[&base[..], &["--disturbance", "zero"]].concat()));
    let (dx, du) = (
        worst(&xs, &rows(&nominal["states"])),
        worst(&us, &rows(&nominal["controls"])),
    );
    eprintln!("zero disturbance: max |Δ| states {dx:e}, controls {du:e}");
    assert!(dx <= TOL && du <= TOL, "states {dx:e}, controls {du:e}");

    let disturbed = &e["rollout"]["disturbed"];
    let mut csv = String::from("a,delta\n");
    for w in rows(&disturbed["w"]) {
        csv.push_str(&format!("{},{}\n", w[0] as f32, w[1] as f32));
    }
    let w = Tmp::with("w.csv", csv);
    let file = format!("file={}", w.path());
    let (xs, us) = parse(&ok(&[&base[..], &["--disturbance", &file]].concat()));
    let (dx, du) = (
        worst(&xs, &rows(&disturbed["states"])),
        worst(&us, &rows(&disturbed["controls"])),
    );
    eprintln!("recorded disturbance: max |Δ| states {dx:e}, controls {du:e}");
    assert!(dx <= TOL && du <= TOL, "states {dx:e}, controls {du:e}");
}
