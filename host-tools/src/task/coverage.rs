//! The coverage task as a model configuration: the task (`tasks/coverage.toml` through
//! [`crate::task::Task`]: plant, horizon, spec, signal template with `x_cov` as environment
//! parameter 0) plus what a model adds — standardisation and adaptation defaults.

use super::Task;
use crate::caps::{TASK_CAP, TASK_NS, TASK_NT};
use tfstl::adapt::AdaptConfig;
use tfstl::model::ModelConfig;
use tfstl::policy::Standardise;

/// LSTM input standardisation: roughly the workspace's centre and spread (x ∈ [2, 8] and the
/// coverage discs span x ∈ [−1, 12]; y runs from −4 to the goal at 13; heading about π/2; V in
/// [0, 5] with most time below 3). Replaced by the demonstrations' statistics when trained.
pub const INPUT: Standardise<4> = Standardise {
    mean: [5.0, 4.5, core::f32::consts::FRAC_PI_2, 1.5],
    std: [3.0, 6.0, 0.8, 1.5],
};

/// Control statistics for imitation: zero mean, the standard deviation of a uniform over the
/// control box (`a ∈ [−3, 3]`: √3; `δ ∈ [−0.344, 0.344]`: 0.344/√3).
pub const CONTROLS: Standardise<2> = Standardise {
    mean: [0.0, 0.0],
    std: [1.732_050_8, 0.198_608_3],
};

/// The coverage model configuration. Adaptation defaults: `M = 4` disturbance samples,
/// `N_gd = 3`, Adam at lr 1e-3, exact semantics ([`AdaptConfig::default`]); TF*-n overrides
/// `N_gd` per controller and firmware may lower `M`.
pub fn config() -> ModelConfig<TASK_CAP, TASK_NS, TASK_NT> {
    let task = Task::coverage();
    ModelConfig {
        dynamics: task.dynamics(),
        input: INPUT,
        controls: CONTROLS,
        horizon: task.horizon() as u16,
        env_dim: task.env_names().len() as u16,
        formula: task.formula(),
        signals: task.signals_template(),
        adapt: AdaptConfig::default(),
    }
}
