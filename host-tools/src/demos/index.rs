//! A demonstration folder: `demo-NNN.csv` files and the `index.json` that lists them.

use super::{COMPONENTS, Demo, DemoError, Standardisation, csv, stats};
use crate::task::Task;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// `index.json`'s `format`.
pub const INDEX_FORMAT: &str = "tfstl-demos v1";
/// The index file's name.
pub const INDEX_FILE: &str = "index.json";

/// `index.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Index {
    /// [`INDEX_FORMAT`].
    pub format: String,
    /// Task name.
    pub task: String,
    /// The task's environment parameter names.
    pub env_names: Vec<String>,
    /// The task's horizon `T` (files have `T + 1` rows).
    pub horizon: usize,
    /// Where the runs came from.
    pub origin: Origin,
    /// Standardisation over all runs.
    pub stats: IndexStats,
    /// The runs, in order.
    pub demos: Vec<Entry>,
}

/// Where the runs of a folder came from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Origin {
    /// `tfstl demos generate`.
    Generated {
        /// The scripted driver's name and version.
        driver: String,
        /// Seed.
        seed: u64,
        /// Number of runs.
        count: usize,
    },
    /// `tfstl demos import`: see each entry's `source`.
    Imported,
}

/// [`Standardisation`] with its component names.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IndexStats {
    /// `["x", "y", "psi", "V", "a", "delta"]`.
    pub components: Vec<String>,
    /// Means.
    pub mean: Vec<f32>,
    /// Population standard deviations.
    pub std: Vec<f32>,
}

/// One run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Entry {
    /// File name inside the folder.
    pub file: String,
    /// Environment parameters.
    pub env: Vec<f32>,
    /// Exact robustness.
    pub rho: f32,
    /// The file it was imported from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub source: Option<String>,
    /// Generated runs: driving styles tried until this one was accepted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tries: Option<usize>,
    /// Generated runs: initial states drawn (a new one after too many rejected styles).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub starts: Option<usize>,
}

/// What a folder records about each run beside its file: where it came from, or how many
/// tries it took to generate.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Meta {
    /// The file it was imported from.
    pub source: Option<String>,
    /// Driving styles tried.
    pub tries: Option<usize>,
    /// Initial states drawn.
    pub starts: Option<usize>,
}

/// `demo-NNN.csv`.
pub fn file_name(i: usize) -> String {
    format!("demo-{i:03}.csv")
}

fn is_demo_file(name: &str) -> bool {
    name.strip_prefix("demo-")
        .and_then(|r| r.strip_suffix(".csv"))
        .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> DemoError {
    DemoError::File {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

/// Writes `demos` of `task` into `dir` (created if missing) as `demo-NNN.csv` plus
/// `index.json`; `meta[i]` (if present) is recorded with demo `i`. A folder that
/// already holds demonstrations is refused unless `force`, which first removes its
/// `index.json` and `demo-NNN.csv` files (nothing else). Returns the files written.
pub fn write_dir(
    dir: &Path,
    task: &Task,
    demos: &[Demo],
    origin: Origin,
    meta: &[Meta],
    force: bool,
) -> Result<Vec<PathBuf>, DemoError> {
    std::fs::create_dir_all(dir).map_err(|e| io_err(dir, format!("cannot create: {e}")))?;
    let mut old = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| io_err(dir, format!("cannot list: {e}")))? {
        let entry = entry.map_err(|e| io_err(dir, format!("cannot list: {e}")))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if name == INDEX_FILE || is_demo_file(&name) {
            old.push(entry.path());
        }
    }
    if !old.is_empty() {
        if !force {
            return Err(io_err(
                dir,
                "already holds demonstrations (index.json or demo-NNN.csv); use --force to replace them",
            ));
        }
        for p in &old {
            std::fs::remove_file(p).map_err(|e| io_err(p, format!("cannot remove: {e}")))?;
        }
    }
    let st: Standardisation = stats(demos);
    let mut entries = Vec::with_capacity(demos.len());
    let mut written = Vec::with_capacity(demos.len() + 1);
    for (i, d) in demos.iter().enumerate() {
        let name = file_name(i);
        let path = dir.join(&name);
        std::fs::write(&path, csv::write(task, d))
            .map_err(|e| io_err(&path, format!("cannot write: {e}")))?;
        written.push(path);
        let m = meta.get(i).cloned().unwrap_or_default();
        entries.push(Entry {
            file: name,
            env: d.env.params().to_vec(),
            rho: d.rho,
            source: m.source,
            tries: m.tries,
            starts: m.starts,
        });
    }
    let index = Index {
        format: INDEX_FORMAT.into(),
        task: task.name().into(),
        env_names: task.env_names().to_vec(),
        horizon: task.horizon(),
        origin,
        stats: IndexStats {
            components: COMPONENTS.iter().map(|s| s.to_string()).collect(),
            mean: st.mean.to_vec(),
            std: st.std.to_vec(),
        },
        demos: entries,
    };
    let path = dir.join(INDEX_FILE);
    let mut text = serde_json::to_string_pretty(&index)
        .map_err(|e| io_err(&path, format!("cannot encode: {e}")))?;
    text.push('\n');
    std::fs::write(&path, text).map_err(|e| io_err(&path, format!("cannot write: {e}")))?;
    written.push(path);
    Ok(written)
}

/// Reads `dir/index.json`.
pub fn read_index(dir: &Path) -> Result<Index, DemoError> {
    let path = dir.join(INDEX_FILE);
    let text =
        std::fs::read_to_string(&path).map_err(|e| io_err(&path, format!("cannot read: {e}")))?;
    let index: Index = serde_json::from_str(&text).map_err(|e| io_err(&path, e))?;
    if index.format != INDEX_FORMAT {
        return Err(io_err(
            &path,
            format!("format `{}`, expected `{INDEX_FORMAT}`", index.format),
        ));
    }
    Ok(index)
}

/// Reads every run `dir/index.json` lists, checked against `task` (name, horizon,
/// environment names; each file's environment must match its entry), ρ recomputed.
pub fn read_dir(dir: &Path, task: &Task) -> Result<Vec<Demo>, DemoError> {
    let index = read_index(dir)?;
    let ipath = dir.join(INDEX_FILE);
    if index.task != task.name() {
        return Err(io_err(
            &ipath,
            format!(
                "demonstrations of task `{}`, not `{}`",
                index.task,
                task.name()
            ),
        ));
    }
    if index.horizon != task.horizon() || index.env_names != task.env_names() {
        return Err(io_err(
            &ipath,
            format!(
                "horizon {} and environment {:?} do not match the task's {} and {:?}",
                index.horizon,
                index.env_names,
                task.horizon(),
                task.env_names()
            ),
        ));
    }
    let mut demos = Vec::with_capacity(index.demos.len());
    for e in &index.demos {
        if e.file.contains('/') || e.file.contains('\\') || e.file.starts_with('.') {
            return Err(io_err(&ipath, format!("`{}` is not a file name", e.file)));
        }
        let path = dir.join(&e.file);
        let text = std::fs::read_to_string(&path)
            .map_err(|err| io_err(&path, format!("cannot read: {err}")))?;
        let name = path.display().to_string();
        let r = csv::read(&name, &text, task)?;
        let same = r.env.params().len() == e.env.len()
            && r.env
                .params()
                .iter()
                .zip(&e.env)
                .all(|(a, b)| (a - b).abs() <= 1e-6 * a.abs().max(1.0));
        if !same {
            return Err(io_err(
                &ipath,
                format!(
                    "{} lists environment {:?} but the file says {:?}",
                    e.file,
                    e.env,
                    r.env.params()
                ),
            ));
        }
        let rho = task.robustness(&r.env, &r.states)?;
        demos.push(Demo {
            env: r.env,
            states: r.states,
            controls: r.controls,
            rho,
        });
    }
    Ok(demos)
}
