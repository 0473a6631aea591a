//! Tasks as data: dynamics, horizon, environment sampling, regions, initial set, spec and
//! signal maps, read from a TOML file (the paper's coverage task ships as
//! `tasks/coverage.toml` and is built in as [`COVERAGE_TOML`]; `--task coverage` uses the
//! built-in copy, `--task PATH.toml` another file).
//!
//! # Task files
//!
//! `tasks/coverage.toml` is the commented reference. Keys (unknown keys are rejected; every
//! error names the key, or the line and column, and what is wrong):
//!
//! | key | meaning |
//! |---|---|
//! | `name` | letters, digits, `_`, `-`; written into demonstration files |
//! | `horizon` | control steps `T` (trajectories have `T + 1` states) |
//! | `spec` | STL text (docs/spec.md, definitions allowed) over the signal names |
//! | `[dynamics]` | bicycle `l_r`, `l_f`, `dt`, `v_min`, `v_max`, `u_min`/`u_max` = `[a, δ]`, `disturbance_std` |
//! | `[env]` | `names`, training range `lo`/`hi` (each `~ U[lo, hi)`), optional `ood` |
//! | `[initial]` | `lo`/`hi` of the initial-state box over `[x, y, ψ, V]` |
//! | `[world]` | square window `x = [lo, hi]`, `y = [lo, hi]` the images cover |
//! | `[image]` | `channels`: `"initial"` (the initial set's `(x, y)` box) or region names |
//! | `[driver]` | optional roles for `tfstl demos generate`: `cover`, `cover_samples`, `cover_speed`, `avoid`, `goal`, `goal_speed` |
//! | `[[regions]]` | `name`, `shape = "disc"` (`centre`, `radius`) or `"box"` (`lo`, `hi`), `moves = [{ field, param, coeff }]`: `field += coeff · env[param]` |
//! | `[[signals]]` | `name` and either `distance_to = REGION` with `xy = [x index, y index]` (signed distance, negative inside) or `component = INDEX` |
//!
//! A region's numbers are its value at the zero environment; its moves make it affine in the
//! environment, which is exactly what the runtime's [`SignalTemplate`] stores, so
//! [`Task::signals_template`] can be shipped to a device and instantiated there per
//! environment. Regions are checked at the corners of the environment range (and `ood`):
//! affine moves then keep them valid everywhere in between.
//!
//! ```
//! use tfstl::rng::Rng;
//! use tfstl_tools::task::Task;
//! let task = Task::coverage();
//! let mut rng = Rng::new(7);
//! let env = task.sample_env(&mut rng);
//! let x0 = task.sample_x0(&mut rng);
//! assert_eq!(task.env_params(&env).len(), 1); // [x_cov]
//! let img = task.render(&env, 48)?;
//! assert_eq!(img.data.len(), 4 * 48 * 48);
//! let rho = task.robustness(&env, &[x0])?; // one state: no coverage, no goal yet
//! assert!(rho < 0.0);
//! # Ok::<(), tfstl_tools::task::TaskError>(())
//! ```

mod build;
pub mod coverage;
mod error;
pub mod file;
mod region;
mod render;

pub use error::TaskError;
pub use file::TaskFile;
pub use region::{Move, Region, Shape, field_name, parse_field};
pub use render::{EnvImage, World, planes};

use crate::caps::{TASK_CAP, TASK_NS, TASK_NT};
use std::path::Path;
use tfstl::dynamics::Bicycle;
use tfstl::rng::Rng;
use tfstl::stl::{
    Formula, Mode, SignalSet, SignalTemplate, Signals, Workspace, workspace_floats,
    workspace_indices,
};

/// State dimension of task trajectories: `[x, y, ψ, V]`.
pub const NX: usize = 4;
/// Control dimension: `[a, δ]`.
pub const NU: usize = 2;

/// The coverage task file, as shipped in `tasks/coverage.toml`.
pub const COVERAGE_TOML: &str = include_str!("../../../tasks/coverage.toml");

/// Built-in tasks by name.
pub const BUILT_IN: &[(&str, &str)] = &[("coverage", COVERAGE_TOML)];

/// One environment: the values of the task's environment parameters, in `[env].names` order.
#[derive(Clone, Debug, PartialEq)]
pub struct Env {
    params: Vec<f32>,
}

impl Env {
    /// An environment from its parameter values (checked against a task by
    /// [`Task::env`]).
    pub fn new(params: Vec<f32>) -> Self {
        Env { params }
    }

    /// The parameter values.
    pub fn params(&self) -> &[f32] {
        &self.params
    }
}

/// What a channel of the environment image shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Channel {
    /// The initial set's `(x, y)` box.
    Initial,
    /// A region, by index into [`Task::regions`].
    Region(usize),
}

/// The `[driver]` roles, resolved to region indices.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DriverRoles {
    /// Disc to stay in.
    pub cover: usize,
    /// Consecutive samples to stay there.
    pub cover_samples: usize,
    /// Speed to stay below there.
    pub cover_speed: f32,
    /// Disc to pass around.
    pub avoid: usize,
    /// Disc to stop in.
    pub goal: usize,
    /// Speed to stay below in the goal.
    pub goal_speed: f32,
}

/// A checked task. Everything is derived from its [`TaskFile`]; equality compares the files.
#[derive(Clone, Debug)]
pub struct Task {
    file: TaskFile,
    source: String,
    bicycle: Bicycle,
    env_lo: Vec<f32>,
    env_hi: Vec<f32>,
    ood: Option<Vec<f32>>,
    x0_lo: [f32; NX],
    x0_hi: [f32; NX],
    world: World,
    regions: Vec<Region>,
    channels: Vec<Channel>,
    template: SignalTemplate<TASK_NS, TASK_NT>,
    signal_names: Vec<String>,
    formula: Formula<TASK_CAP>,
    driver: Option<DriverRoles>,
}

impl PartialEq for Task {
    fn eq(&self, other: &Self) -> bool {
        self.file == other.file
    }
}

impl Task {
    /// The paper's coverage task (the built-in copy of `tasks/coverage.toml`).
    pub fn coverage() -> Task {
        // The shipped file is tested; failing here would be a build defect.
        Task::from_toml(COVERAGE_TOML, "built-in coverage").expect("built-in coverage task")
    }

    /// `--task ARG`: a built-in name (`coverage`), or a path to a TOML file (anything ending
    /// in `.toml` or containing a path separator).
    pub fn load(arg: &str) -> Result<Task, TaskError> {
        let looks_like_path = arg.ends_with(".toml") || arg.contains('/') || arg.contains('\\');
        if !looks_like_path {
            if let Some((name, src)) = BUILT_IN.iter().find(|(n, _)| *n == arg) {
                return Task::from_toml(src, &format!("built-in {name}"));
            }
            let names: Vec<&str> = BUILT_IN.iter().map(|(n, _)| *n).collect();
            return Err(TaskError::general(
                arg,
                format!(
                    "unknown task (built in: {}; or give a path to a .toml file)",
                    names.join(", ")
                ),
            ));
        }
        Task::from_path(Path::new(arg))
    }

    /// Reads and checks the task file at `path`.
    pub fn from_path(path: &Path) -> Result<Task, TaskError> {
        let source = path.display().to_string();
        let src = std::fs::read_to_string(path)
            .map_err(|e| TaskError::general(&source, format!("cannot read: {e}")))?;
        Task::from_toml(&src, &source)
    }

    /// Parses and checks task TOML; `source` names it in errors.
    pub fn from_toml(src: &str, source: &str) -> Result<Task, TaskError> {
        let file: TaskFile = toml::from_str(src).map_err(|e| TaskError::toml(source, src, &e))?;
        Task::from_file(file, source)
    }

    /// Checks a parsed file and builds the task.
    pub fn from_file(file: TaskFile, source: &str) -> Result<Task, TaskError> {
        build::build(file, source)
    }

    /// The task as TOML (parses back to an equal task).
    pub fn to_toml(&self) -> String {
        // Serialising plain data into TOML cannot fail (no maps with non-string keys).
        toml::to_string(&self.file).expect("task TOML")
    }

    /// The file this task was built from.
    pub fn file(&self) -> &TaskFile {
        &self.file
    }

    /// Where it was loaded from (for messages).
    pub fn source(&self) -> &str {
        &self.source
    }

    /// Task name.
    pub fn name(&self) -> &str {
        &self.file.name
    }

    /// The bicycle (control bounds, Δt and disturbance included).
    pub fn dynamics(&self) -> Bicycle {
        self.bicycle
    }

    /// Control steps `T`.
    pub fn horizon(&self) -> usize {
        self.file.horizon as usize
    }

    /// States per trajectory, `T + 1`.
    pub fn n_states(&self) -> usize {
        self.horizon() + 1
    }

    /// Environment parameter names.
    pub fn env_names(&self) -> &[String] {
        &self.file.env.names
    }

    /// Training range of the environment parameters: `(lo, hi)`.
    pub fn env_range(&self) -> (&[f32], &[f32]) {
        (&self.env_lo, &self.env_hi)
    }

    /// The out-of-distribution test environment, if the file gives one.
    pub fn ood_env(&self) -> Option<Env> {
        self.ood.clone().map(Env::new)
    }

    /// An environment from parameter values, checked: one finite value per parameter.
    pub fn env(&self, params: &[f32]) -> Result<Env, TaskError> {
        let n = self.env_names().len();
        if params.len() != n {
            return Err(TaskError::general(
                &self.source,
                format!(
                    "an environment needs {n} parameters ({}), got {}",
                    self.env_names().join(", "),
                    params.len()
                ),
            ));
        }
        if let Some(i) = params.iter().position(|v| !v.is_finite()) {
            return Err(TaskError::general(
                &self.source,
                format!(
                    "environment parameter {} is not finite",
                    self.env_names()[i]
                ),
            ));
        }
        Ok(Env::new(params.to_vec()))
    }

    /// Draws an environment: each parameter `~ U[lo, hi)`, in order.
    pub fn sample_env(&self, rng: &mut Rng) -> Env {
        Env::new(
            self.env_lo
                .iter()
                .zip(&self.env_hi)
                .map(|(&lo, &hi)| rng.uniform_in(lo, hi))
                .collect(),
        )
    }

    /// The initial-state box `(lo, hi)` over `[x, y, ψ, V]`.
    pub fn initial_set(&self) -> ([f32; NX], [f32; NX]) {
        (self.x0_lo, self.x0_hi)
    }

    /// Draws an initial state uniformly from the initial set (components in order).
    pub fn sample_x0(&self, rng: &mut Rng) -> [f32; NX] {
        core::array::from_fn(|i| rng.uniform_in(self.x0_lo[i], self.x0_hi[i]))
    }

    /// Whether `x` lies in the initial set (bounds included).
    pub fn in_initial_set(&self, x: &[f32; NX]) -> bool {
        (0..NX).all(|i| x[i] >= self.x0_lo[i] && x[i] <= self.x0_hi[i])
    }

    /// The MLP encoder's input for `env`: the environment parameters (`[x_cov]` for coverage).
    pub fn env_params(&self, env: &Env) -> Vec<f32> {
        env.params.clone()
    }

    /// Named regions (at the zero environment, with their moves).
    pub fn regions(&self) -> &[Region] {
        &self.regions
    }

    /// Index of the region called `name`.
    pub fn region_index(&self, name: &str) -> Option<usize> {
        self.regions.iter().position(|r| r.name == name)
    }

    /// Region `i` placed in `env`.
    pub fn region(&self, env: &Env, i: usize) -> Option<Shape> {
        self.regions.get(i).map(|r| r.place(&env.params))
    }

    /// The roles of the scripted driver (`[driver]`), if the file has them.
    pub fn driver(&self) -> Option<&DriverRoles> {
        self.driver.as_ref()
    }

    /// The signal template: maps at the zero environment plus the environment terms.
    pub fn signals_template(&self) -> SignalTemplate<TASK_NS, TASK_NT> {
        self.template.clone()
    }

    /// Signal names, in signal-index order.
    pub fn signal_names(&self) -> &[String] {
        &self.signal_names
    }

    /// The concrete signal maps for `env`.
    pub fn signals(&self, env: &Env) -> Result<SignalSet<TASK_NS>, TaskError> {
        let mut set = SignalSet::new();
        self.template
            .instantiate(&env.params, NX, &mut set)
            .map_err(|e| TaskError::general(&self.source, format!("signals for {env:?}: {e}")))?;
        Ok(set)
    }

    /// The spec text, as written in the file.
    pub fn spec_text(&self) -> &str {
        &self.file.spec
    }

    /// The spec, parsed against [`Task::signal_names`].
    pub fn formula(&self) -> Formula<TASK_CAP> {
        self.formula.clone()
    }

    /// Exact robustness ρ(0) of a trajectory (any length ≥ 1) in `env`.
    pub fn robustness(&self, env: &Env, states: &[[f32; NX]]) -> Result<f32, TaskError> {
        let set = self.signals(env)?;
        let n = states.len();
        let fail = |e: &dyn std::fmt::Display| {
            TaskError::general(&self.source, format!("robustness: {e}"))
        };
        if n == 0 {
            return Err(fail(&"empty trajectory"));
        }
        let mut sig = vec![0.0f32; set.len() * n];
        set.eval_states(states, &mut sig).map_err(|e| fail(&e))?;
        let s = Signals::new(&sig, n).map_err(|e| fail(&e))?;
        let nodes = self.formula.len();
        let mut floats = vec![0.0f32; workspace_floats(nodes, n)];
        let mut idx = vec![0u32; workspace_indices(nodes, n)];
        self.formula
            .robustness(s, Mode::Exact, &mut Workspace::new(&mut floats, &mut idx))
            .map_err(|e| fail(&e))
    }

    /// The world window of the environment images.
    pub fn world(&self) -> World {
        self.world
    }

    /// What each image channel shows, in order.
    pub fn channels(&self) -> &[Channel] {
        &self.channels
    }

    /// The shapes the image channels show in `env`, in channel order.
    pub fn channel_shapes(&self, env: &Env) -> Vec<Shape> {
        self.channels
            .iter()
            .map(|c| match *c {
                Channel::Initial => Shape::Box {
                    lo: [self.x0_lo[0], self.x0_lo[1]],
                    hi: [self.x0_hi[0], self.x0_hi[1]],
                },
                Channel::Region(i) => self.regions[i].place(&env.params),
            })
            .collect()
    }

    /// The environment image at `side × side` pixels (480 for the paper): channels in
    /// `[image].channels` order (coverage: initial set, goal, coverage, obstacle), region 0,
    /// free 1, row 0 at the top. See [`EnvImage`] for the layout.
    pub fn render(&self, env: &Env, side: usize) -> Result<EnvImage, TaskError> {
        if side == 0 || side > 8192 {
            return Err(TaskError::general(
                &self.source,
                format!("image side {side} outside 1..=8192"),
            ));
        }
        let shapes = self.channel_shapes(env);
        let mut data = vec![1u8; shapes.len() * side * side];
        render::render_into(&self.world, &shapes, side, &mut data);
        Ok(EnvImage {
            channels: shapes.len(),
            side,
            data,
        })
    }

    /// Renders into a caller-owned `[channel][row][col]` array (the CNN encoder's input type);
    /// `C` must be the number of channels.
    pub fn render_into<const C: usize, const S: usize>(
        &self,
        env: &Env,
        out: &mut [[[u8; S]; S]; C],
    ) -> Result<(), TaskError> {
        let shapes = self.channel_shapes(env);
        if shapes.len() != C || S == 0 {
            return Err(TaskError::general(
                &self.source,
                format!("image has {} channels, not {C}", shapes.len()),
            ));
        }
        for (shape, chan) in shapes.iter().zip(out.iter_mut()) {
            render::render_into(&self.world, &[*shape], S, chan.as_flattened_mut());
        }
        Ok(())
    }
}
