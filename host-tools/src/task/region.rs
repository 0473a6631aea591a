//! Regions: a disc or a box at the zero environment, plus affine moves with the environment.

use tfstl::stl::{MapField, SignalMap};

/// A placed region in the plane.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// Disc `|p − centre| ≤ radius`.
    Disc {
        /// Centre (m).
        centre: [f32; 2],
        /// Radius (m).
        radius: f32,
    },
    /// Axis-aligned box `lo ≤ p ≤ hi`.
    Box {
        /// Lower corner (m).
        lo: [f32; 2],
        /// Upper corner (m).
        hi: [f32; 2],
    },
}

impl Shape {
    /// Signed distance from `p` (negative inside), in `f64`.
    pub fn distance(&self, p: [f64; 2]) -> f64 {
        match *self {
            Shape::Disc { centre, radius } => {
                libm::hypot(p[0] - centre[0] as f64, p[1] - centre[1] as f64) - radius as f64
            }
            Shape::Box { lo, hi } => {
                let d = |k: usize| (lo[k] as f64 - p[k]).max(p[k] - hi[k] as f64);
                let (dx, dy) = (d(0), d(1));
                if dx > 0.0 || dy > 0.0 {
                    libm::hypot(dx.max(0.0), dy.max(0.0))
                } else {
                    dx.max(dy)
                }
            }
        }
    }

    /// Whether `p` lies in the closed region.
    pub fn contains(&self, p: [f64; 2]) -> bool {
        self.distance(p) <= 0.0
    }

    /// Whether the parameters are finite with `radius ≥ 0` / `lo ≤ hi`.
    pub fn is_valid(&self) -> bool {
        match *self {
            Shape::Disc { centre, radius } => {
                centre.iter().all(|v| v.is_finite()) && radius.is_finite() && radius >= 0.0
            }
            Shape::Box { lo, hi } => {
                lo.iter().chain(&hi).all(|v| v.is_finite()) && lo[0] <= hi[0] && lo[1] <= hi[1]
            }
        }
    }

    /// The signal map of the signed distance from state components `(x, y)`.
    pub fn signal_map(&self, x: u8, y: u8) -> SignalMap {
        match *self {
            Shape::Disc { centre, radius } => SignalMap::Circle {
                x,
                y,
                centre,
                radius,
            },
            Shape::Box { lo, hi } => SignalMap::Box { x, y, lo, hi },
        }
    }

    /// The parameter `field`, if this shape has it.
    fn field_mut(&mut self, field: MapField) -> Option<&mut f32> {
        match (self, field) {
            (Shape::Disc { centre, .. }, MapField::CentreX) => Some(&mut centre[0]),
            (Shape::Disc { centre, .. }, MapField::CentreY) => Some(&mut centre[1]),
            (Shape::Disc { radius, .. }, MapField::Radius) => Some(radius),
            (Shape::Box { lo, .. }, MapField::LoX) => Some(&mut lo[0]),
            (Shape::Box { lo, .. }, MapField::LoY) => Some(&mut lo[1]),
            (Shape::Box { hi, .. }, MapField::HiX) => Some(&mut hi[0]),
            (Shape::Box { hi, .. }, MapField::HiY) => Some(&mut hi[1]),
            _ => None,
        }
    }

    /// Whether this shape has the parameter `field`.
    pub fn has_field(&self, field: MapField) -> bool {
        let mut s = *self;
        s.field_mut(field).is_some()
    }
}

/// The TOML name of a map field, and back.
pub fn field_name(field: MapField) -> &'static str {
    match field {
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

/// Parses a field name written in a task file (`bias` is not a region field).
pub fn parse_field(name: &str) -> Option<MapField> {
    [
        MapField::CentreX,
        MapField::CentreY,
        MapField::Radius,
        MapField::LoX,
        MapField::LoY,
        MapField::HiX,
        MapField::HiY,
    ]
    .into_iter()
    .find(|f| field_name(*f) == name)
}

/// `field += coeff · env[param]`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Move {
    /// Which parameter of the shape.
    pub field: MapField,
    /// Which environment parameter.
    pub param: usize,
    /// Coefficient.
    pub coeff: f32,
}

/// A named region: its shape at the zero environment and how it moves.
#[derive(Clone, Debug, PartialEq)]
pub struct Region {
    /// Name.
    pub name: String,
    /// Shape at the zero environment.
    pub base: Shape,
    /// Moves, applied in order.
    pub moves: Vec<Move>,
}

impl Region {
    /// The shape in environment `env`, with the same `f32` arithmetic (in the same order) as
    /// [`tfstl::stl::SignalTemplate::instantiate`], so signals and pictures agree to the bit.
    /// A move whose parameter is missing from `env` reads 0.
    pub fn place(&self, env: &[f32]) -> Shape {
        let mut s = self.base;
        for m in &self.moves {
            let v = env.get(m.param).copied().unwrap_or(0.0);
            if let Some(f) = s.field_mut(m.field) {
                *f += m.coeff * v;
            }
        }
        s
    }
}
