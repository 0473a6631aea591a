//! Offline synthesis (Algorithm 1 of the paper) on the host: `tfstl train`.
//!
//! - [`config`]: the TOML recipe (defaults are the paper's); [`schedule`]: logistic annealing
//!   of β, the imitation weight γ and the scheduled-sampling probability;
//! - [`data`]: the training set (environments × initial states, adversarial additions),
//!   minibatches and the seed-derived random streams;
//! - [`objective`]: the per-sample losses with exact gradients; [`batch`]: a minibatch's loss
//!   and gradient on every core, independent of the thread count;
//! - [`setup`]: what a run reads (config, task, demonstrations, the blob's configuration);
//!   [`run`]: the model shape through [`crate::registry`], then [`trainer`]: the training loop
//!   (Adam with L2 weight decay on the trainable tensors, epochs, adversarial rounds,
//!   checkpoints, progress, report), and [`finish`]: blob, metrics and PNG;
//! - [`eval`]: closed-loop evaluation (TF, TF*-n through `Model::controller`); [`plot`]: a
//!   PNG of closed-loop trajectories.

pub mod batch;
pub mod checkpoint;
pub mod config;
pub mod data;
pub mod eval;
pub mod finish;
pub mod objective;
pub mod overrides;
pub mod plot;
pub mod report;
pub mod run;
pub mod schedule;
pub mod setup;
pub mod trainer;

pub use config::TrainConfig;
pub use run::train;
pub use setup::TrainOptions;

use crate::caps::{TASK_CAP, TASK_NS, TASK_NT};
use crate::demos::DemoError;
use crate::registry::{Encoder, InputError};
use crate::task::TaskError;
use std::fmt;
use tfstl::model::Model;

/// The model type training and evaluation use for encoder kind `E`: the runtime view of the
/// trained weights, at the task capacities.
pub type TaskModel<'a, E, const NH: usize, const NE: usize> =
    Model<'a, <E as Encoder<NE>>::View<'a>, NH, NE, TASK_CAP, TASK_NS, TASK_NT>;

/// Why training could not run. Displays as one line.
#[derive(Clone, Debug, PartialEq)]
#[non_exhaustive]
pub enum TrainError {
    /// A bad config file: `SOURCE[:LINE:COL]: message`.
    Config {
        /// The file.
        source: String,
        /// 1-based line and column, where the TOML reader locates the error.
        at: Option<(usize, usize)>,
        /// What is wrong.
        message: String,
    },
    /// The task.
    Task(TaskError),
    /// The demonstrations.
    Demos(DemoError),
    /// A model shape or task this build cannot train.
    Unsupported(String),
    /// An objective failed (a bug or a corrupt state).
    Objective(objective::ObjectiveError),
    /// A file that cannot be read or written.
    Io {
        /// The path.
        path: String,
        /// What went wrong.
        message: String,
    },
    /// A checkpoint that cannot be resumed.
    Checkpoint(String),
    /// Writing the blob failed.
    Blob(tfstl::weights::BlobError),
    /// The closed-loop evaluation failed.
    Eval(String),
    /// Drawing failed.
    Plot(String),
}

impl TrainError {
    /// A config error.
    pub fn config(source: &str, at: Option<(usize, usize)>, message: impl Into<String>) -> Self {
        TrainError::Config {
            source: source.to_owned(),
            at,
            message: message.into(),
        }
    }
}

impl fmt::Display for TrainError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TrainError::Config {
                source,
                at: Some((l, c)),
                message,
            } => write!(f, "{source}:{l}:{c}: {message}"),
            TrainError::Config {
                source, message, ..
            } => write!(f, "{source}: {message}"),
            TrainError::Task(e) => write!(f, "{e}"),
            TrainError::Demos(e) => write!(f, "{e}"),
            TrainError::Unsupported(m) => write!(f, "unsupported: {m}"),
            TrainError::Objective(e) => write!(f, "training objective: {e}"),
            TrainError::Io { path, message } => write!(f, "{path}: {message}"),
            TrainError::Checkpoint(m) => write!(f, "checkpoint: {m}"),
            TrainError::Blob(e) => write!(f, "writing the blob: {e}"),
            TrainError::Eval(m) => write!(f, "evaluation: {m}"),
            TrainError::Plot(m) => write!(f, "plot: {m}"),
        }
    }
}

impl std::error::Error for TrainError {}

impl From<TaskError> for TrainError {
    fn from(e: TaskError) -> Self {
        TrainError::Task(e)
    }
}

impl From<InputError> for TrainError {
    fn from(e: InputError) -> Self {
        match e {
            InputError::Task(e) => TrainError::Task(e),
            InputError::Mismatch(m) => TrainError::Unsupported(m),
        }
    }
}

impl From<DemoError> for TrainError {
    fn from(e: DemoError) -> Self {
        TrainError::Demos(e)
    }
}

impl From<objective::ObjectiveError> for TrainError {
    fn from(e: objective::ObjectiveError) -> Self {
        TrainError::Objective(e)
    }
}

impl From<tfstl::weights::BlobError> for TrainError {
    fn from(e: tfstl::weights::BlobError) -> Self {
        TrainError::Blob(e)
    }
}
