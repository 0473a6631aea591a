//! Signal maps and template terms in words.

use tfstl::adapt::AdaptConfig;
use tfstl::optim::Optimizer;
use tfstl::stl::{EnvTerm, MapField, Mode, SignalMap};

const STATE: [&str; 4] = ["x", "y", "psi", "V"];

fn comp(i: u8) -> String {
    STATE
        .get(i as usize)
        .map_or_else(|| format!("x[{i}]"), |s| (*s).to_owned())
}

/// A signal map, e.g. `distance from (x, y) to the disc centre (0, 3.5) radius 2`.
pub fn describe_map(m: &SignalMap) -> String {
    match *m {
        SignalMap::Component { index } => format!("state {}", comp(index)),
        SignalMap::Circle {
            x,
            y,
            centre,
            radius,
        } => format!(
            "signed distance from ({}, {}) to the disc centre ({}, {}) radius {radius}",
            comp(x),
            comp(y),
            centre[0],
            centre[1]
        ),
        SignalMap::Box { x, y, lo, hi } => format!(
            "signed distance from ({}, {}) to the box [{}, {}] × [{}, {}]",
            comp(x),
            comp(y),
            lo[0],
            hi[0],
            lo[1],
            hi[1]
        ),
        SignalMap::Affine { weights, bias } => {
            let terms: Vec<String> = weights
                .iter()
                .enumerate()
                .filter(|(_, w)| **w != 0.0)
                .map(|(i, w)| format!("{w}·{}", comp(i as u8)))
                .collect();
            format!("affine {} + {bias}", terms.join(" + "))
        }
    }
}

fn field(f: MapField) -> &'static str {
    match f {
        MapField::CentreX => "centre_x",
        MapField::CentreY => "centre_y",
        MapField::Radius => "radius",
        MapField::LoX => "lo_x",
        MapField::LoY => "lo_y",
        MapField::HiX => "hi_x",
        MapField::HiY => "hi_y",
        MapField::Bias => "bias",
    }
}

/// A template term, e.g. `d_cov.centre_x += 1 · env[0]`.
pub fn describe_term(t: &EnvTerm, names: &[String]) -> String {
    let s = names
        .get(t.signal as usize)
        .map_or_else(|| format!("s{}", t.signal), Clone::clone);
    format!("{s}.{} += {} · env[{}]", field(t.field), t.coeff, t.env)
}

/// Adaptation defaults, e.g. `4 samples, up to 3 steps, Adam lr 0.001 …, exact robustness`.
pub fn describe_adapt(a: &AdaptConfig) -> String {
    let opt = match a.optimizer {
        Optimizer::Adam(o) => format!(
            "Adam lr {} β1 {} β2 {} ε {:e} weight decay {}{}",
            o.lr,
            o.beta1,
            o.beta2,
            o.eps,
            o.weight_decay,
            if o.decoupled_weight_decay {
                " (decoupled)"
            } else {
                ""
            }
        ),
        Optimizer::Sgd(o) => format!(
            "SGD lr {} momentum {} weight decay {}{}",
            o.lr,
            o.momentum,
            o.weight_decay,
            if o.nesterov { " (Nesterov)" } else { "" }
        ),
    };
    let mode = match a.mode {
        Mode::Exact => "exact robustness".to_owned(),
        Mode::Smooth { beta } => format!("smooth robustness β = {beta}"),
    };
    format!(
        "{} samples, up to {} steps, {opt}, {mode}",
        a.samples, a.max_steps
    )
}
