//! `--task NAME|FILE`: the task half of a model configuration (plant, horizon, spec, signals).

use crate::tfw::{HOST_CAP, HOST_NS, HOST_NT, WeightsError};
use tfstl::dynamics::Bicycle;
use tfstl::stl::{Formula, SignalTemplate};

/// What a task contributes to a model's configuration.
#[derive(Clone, Debug, PartialEq)]
pub struct TaskPart {
    /// Task name.
    pub name: String,
    /// Plant.
    pub dynamics: Bicycle,
    /// Control steps per episode.
    pub horizon: u16,
    /// Environment parameter names.
    pub env_names: Vec<String>,
    /// The spec.
    pub formula: Formula<HOST_CAP>,
    /// Its signals.
    pub signals: SignalTemplate<HOST_NS, HOST_NT>,
}

/// Loads a task by built-in name or file path.
pub fn load_task(arg: &str) -> Result<TaskPart, WeightsError> {
    Err(WeightsError(format!(
        "--task {arg}: tasks are not available in this build yet"
    )))
}
