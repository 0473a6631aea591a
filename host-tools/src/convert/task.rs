//! `--task NAME|FILE`: the task half of a model configuration (plant, horizon, spec, signals),
//! from [`crate::task::Task`], and recognising the built-in task a blob was made for.

use crate::caps::{HOST_CAP, HOST_NS, HOST_NT};
use crate::task::{BUILT_IN, Task};
use crate::tfw::{HostConfig, WeightsError};
use tfstl::dynamics::Bicycle;
use tfstl::stl::{Formula, SignalSet, SignalTemplate};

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

/// A signal template at other capacities (`None` if it does not fit).
pub fn recap_template<const A: usize, const B: usize, const C: usize, const D: usize>(
    t: &SignalTemplate<A, B>,
) -> Option<SignalTemplate<C, D>> {
    let mut base = SignalSet::new();
    for i in 0..t.base.len() {
        base.push(t.base.name(i)?, *t.base.map(i)?).ok()?;
    }
    let mut out = SignalTemplate::fixed(base);
    for term in &t.terms {
        out.push_term(*term).ok()?;
    }
    Some(out)
}

/// The configuration part of `task`.
pub fn task_part(task: &Task) -> Result<TaskPart, WeightsError> {
    let at = |m: &str| WeightsError::at(task.source(), m);
    let horizon =
        u16::try_from(task.horizon()).map_err(|_| at("horizon does not fit a blob (≤ 65535)"))?;
    Ok(TaskPart {
        name: task.name().to_owned(),
        dynamics: task.dynamics(),
        horizon,
        env_names: task.env_names().to_vec(),
        formula: Formula::from_nodes(task.formula().nodes())
            .map_err(|e| at(&format!("spec: {e}")))?,
        signals: recap_template(&task.signals_template())
            .ok_or_else(|| at("signals exceed the host capacities"))?,
    })
}

/// Loads a task by built-in name or file path.
pub fn load_task(arg: &str) -> Result<TaskPart, WeightsError> {
    let task = Task::load(arg).map_err(|e| WeightsError(format!("--task: {e}")))?;
    task_part(&task)
}

/// Whether `config` carries exactly `task`'s plant, horizon, spec and signals.
pub fn config_is_task(config: &HostConfig, task: &Task) -> bool {
    task_part(task).is_ok_and(|t| {
        t.dynamics == config.dynamics
            && t.horizon == config.horizon
            && t.env_names.len() == config.env_dim as usize
            && t.formula.nodes() == config.formula.nodes()
            && t.signals == config.signals
    })
}

/// The built-in task whose configuration `config` carries, if any.
pub fn built_in_task_of(config: &HostConfig) -> Option<Task> {
    BUILT_IN
        .iter()
        .filter_map(|(name, src)| Task::from_toml(src, &format!("built-in {name}")).ok())
        .find(|t| config_is_task(config, t))
}
