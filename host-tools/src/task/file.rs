//! The task TOML schema, exactly as written in a file (numbers as `f64`, names as strings).
//!
//! [`TaskFile`] is only the shape; [`super::Task::from_file`] checks it and builds the runtime
//! objects. Unknown keys are rejected so a typo cannot silently fall back to a default.

use serde::{Deserialize, Serialize};

/// A whole task file.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TaskFile {
    /// Task name (letters, digits, `_`, `-`): written into demonstration files.
    pub name: String,
    /// Control steps `T`; a trajectory has `T + 1` states.
    pub horizon: u32,
    /// STL spec text (docs/spec.md syntax, definitions allowed) over the signal names.
    pub spec: String,
    /// Bicycle parameters.
    pub dynamics: DynamicsFile,
    /// Environment parameters and their sampling.
    pub env: EnvFile,
    /// The initial-state box.
    pub initial: BoxFile,
    /// The square window environment images cover.
    pub world: WorldFile,
    /// Environment image channels.
    pub image: ImageFile,
    /// Roles for the scripted demonstration driver (optional).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub driver: Option<DriverFile>,
    /// Named regions.
    pub regions: Vec<RegionFile>,
    /// Signals the spec reads, in signal-index order.
    pub signals: Vec<SignalFile>,
}

/// `[dynamics]`: the kinematic bicycle.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DynamicsFile {
    /// Rear axle to centre of mass (m).
    pub l_r: f64,
    /// Front axle to centre of mass (m).
    pub l_f: f64,
    /// Sampling period (s).
    pub dt: f64,
    /// Lowest speed (m/s).
    pub v_min: f64,
    /// Highest speed (m/s).
    pub v_max: f64,
    /// Lower control bounds `[a, δ]`.
    pub u_min: [f64; 2],
    /// Upper control bounds `[a, δ]`.
    pub u_max: [f64; 2],
    /// Disturbance standard deviation on `[a, δ]`.
    pub disturbance_std: [f64; 2],
}

/// `[env]`: parameter names, the training range and the out-of-distribution value.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvFile {
    /// Parameter names (identifiers).
    pub names: Vec<String>,
    /// Lower end of each parameter's uniform range.
    pub lo: Vec<f64>,
    /// Upper end of each parameter's uniform range.
    pub hi: Vec<f64>,
    /// The out-of-distribution test environment (optional).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ood: Option<Vec<f64>>,
}

/// An axis-aligned box `[lo, hi]` over the state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxFile {
    /// Lower corner.
    pub lo: Vec<f64>,
    /// Upper corner.
    pub hi: Vec<f64>,
}

/// `[world]`: `x = [lo, hi]`, `y = [lo, hi]` (equal extents).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldFile {
    /// Horizontal range (m).
    pub x: [f64; 2],
    /// Vertical range (m).
    pub y: [f64; 2],
}

/// `[image]`: channel order.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImageFile {
    /// `"initial"` or a region name, per channel.
    pub channels: Vec<String>,
}

/// `[driver]`: which regions the scripted driver covers, avoids and stops in.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DriverFile {
    /// Disc to stay in.
    pub cover: String,
    /// Consecutive samples to stay there.
    pub cover_samples: u32,
    /// Speed to stay below there (m/s).
    pub cover_speed: f64,
    /// Disc to pass around.
    pub avoid: String,
    /// Disc to stop in.
    pub goal: String,
    /// Speed to stay below in the goal (m/s).
    pub goal_speed: f64,
}

/// `[[regions]]`: a disc (`centre`, `radius`) or a box (`lo`, `hi`), and how it moves.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RegionFile {
    /// Region name.
    pub name: String,
    /// `"disc"` or `"box"`.
    pub shape: String,
    /// Disc centre at the zero environment.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub centre: Option<[f64; 2]>,
    /// Disc radius at the zero environment.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub radius: Option<f64>,
    /// Box lower corner at the zero environment.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lo: Option<[f64; 2]>,
    /// Box upper corner at the zero environment.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hi: Option<[f64; 2]>,
    /// Affine dependences on the environment.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub moves: Vec<MoveFile>,
}

/// `field += coeff · env[param]`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MoveFile {
    /// `centre_x`, `centre_y`, `radius` (discs); `lo_x`, `lo_y`, `hi_x`, `hi_y` (boxes).
    pub field: String,
    /// Environment parameter name.
    pub param: String,
    /// Coefficient.
    pub coeff: f64,
}

/// `[[signals]]`: either `distance_to` a region over `xy`, or a state `component`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SignalFile {
    /// Signal name, as the spec uses it.
    pub name: String,
    /// Region whose signed distance this signal is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distance_to: Option<String>,
    /// State components of the position `[x, y]` (for `distance_to`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub xy: Option<[u8; 2]>,
    /// State component (instead of `distance_to`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub component: Option<u8>,
}
