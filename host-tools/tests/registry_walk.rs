//! Every model shape the registry lists goes through every command as a user runs them:
//! `tfstl init` writes a blob of it, and `inspect`, `rollout`, `simulate` and
//! `verify-latency` (host) run that blob. A shape one command makes, the others accept.

mod common;

use common::{TmpDir, ok, s};
use tfstl_tools::registry::SHAPES;
use tfstl_tools::tfw::EncoderShape;

#[test]
fn every_registered_shape_runs_through_every_command() {
    let dir = TmpDir::new("registry-walk");
    for shape in SHAPES {
        let nh = shape.nh.to_string();
        let (kind, ne, side) = match shape.encoder {
            EncoderShape::Mlp { np, ne } => {
                assert_eq!(np, 1, "the coverage task has one environment parameter");
                ("mlp", ne, None)
            }
            EncoderShape::Cnn { side, ne, .. } => ("cnn", ne, Some(side.to_string())),
        };
        let ne_s = ne.to_string();
        let name = format!(
            "{kind}-ne{ne}-nh{nh}-{}.tfw",
            side.as_deref().unwrap_or("p")
        );
        let blob = dir.join(&name);
        let blob = s(&blob);
        let what = format!("{shape:?}");

        let mut init = vec![
            "init",
            "--nh",
            &nh,
            "--encoder",
            kind,
            "--ne",
            &ne_s,
            "--seed",
            "3",
            "--created",
            "2026-01-01",
            "-o",
            blob,
        ];
        if let Some(side) = &side {
            init.extend(["--image-side", side]);
        }
        ok(&init);

        let text = ok(&["inspect", blob]);
        assert!(
            text.contains(&format!("NH {nh}, horizon T 55, code NE {ne}")),
            "{what}: {text}"
        );
        assert!(text.contains("typed decode  ok"), "{what}: {text}");

        let csv = ok(&[
            "rollout",
            "--weights",
            blob,
            "--x0",
            "4.5,-2,1.5,1",
            "--env",
            "x_cov=5",
            "--strategy",
            "tfstar1",
            "--steps",
            "4",
        ]);
        let lines: Vec<&str> = csv.lines().collect();
        // Header, x_0 ..= x_4, then `rho,<value>`.
        assert_eq!(lines.len(), 7, "{what}: {csv}");
        let rho: f32 = lines[6]
            .strip_prefix("rho,")
            .and_then(|r| r.parse().ok())
            .unwrap_or_else(|| panic!("{what}: {csv}"));
        assert!(rho.is_finite(), "{what}: {csv}");

        let sim = ok(&[
            "simulate",
            "--weights",
            blob,
            "--trials",
            "1",
            "--strategies",
            "open-loop,tf",
            "--json",
        ]);
        let sim: serde_json::Value = serde_json::from_str(&sim).expect("simulate JSON");
        let runs = sim["results"][0]["runs"]
            .as_array()
            .unwrap_or_else(|| panic!("{what}: {sim}"));
        assert_eq!(runs.len(), 2, "{what}: {sim}");
        for r in runs {
            assert!(r["rho"].as_f64().is_some_and(f64::is_finite), "{what}: {r}");
        }

        let lat = ok(&[
            "verify-latency",
            "--weights",
            blob,
            "--episodes",
            "1",
            "--strategies",
            "tf",
            "--cores",
            "1",
            "--deadline",
            "10s",
            "--json",
        ]);
        let lat: serde_json::Value = serde_json::from_str(&lat).expect("latency JSON");
        assert_eq!(lat["pass"], serde_json::Value::Bool(true), "{what}: {lat}");
    }
}
