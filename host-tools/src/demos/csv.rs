//! The demonstration CSV (format v1, see [the module docs](super)): writing and strict reading.

use super::{Demo, DemoError};
use crate::task::{Env, NU, NX, Task};
use std::fmt::Write as _;
use tfstl::dynamics::Dynamics;

/// First word of the comment line and the format version.
pub const MAGIC: &str = "tfstl-demo";
/// The version this module writes and reads.
pub const VERSION: &str = "v1";
/// The header row.
pub const HEADER: &str = "t,x,y,psi,V,a,delta";
const COLUMNS: [&str; 1 + NX + NU] = ["t", "x", "y", "psi", "V", "a", "delta"];

/// A demonstration as read from a file, before ρ is recomputed.
#[derive(Clone, Debug, PartialEq)]
pub struct ReadDemo {
    /// Environment from the comment.
    pub env: Env,
    /// States, one per row.
    pub states: Vec<[f32; NX]>,
    /// Controls, one per row but the last.
    pub controls: Vec<[f32; NU]>,
    /// `rho=` from the comment, if present.
    pub rho: Option<f32>,
}

/// The CSV text of `demo` for `task` (see the module docs).
pub fn write(task: &Task, demo: &Demo) -> String {
    let mut s = String::with_capacity(64 * (demo.states.len() + 2));
    let _ = write!(s, "# {MAGIC} {VERSION} task={}", task.name());
    for (name, v) in task.env_names().iter().zip(demo.env.params()) {
        let _ = write!(s, " {name}={v}");
    }
    let _ = writeln!(s, " rho={}", demo.rho);
    let _ = writeln!(s, "{HEADER}");
    for (t, x) in demo.states.iter().enumerate() {
        let _ = write!(s, "{t},{},{},{},{}", x[0], x[1], x[2], x[3]);
        match demo.controls.get(t) {
            Some(u) => {
                let _ = writeln!(s, ",{},{}", u[0], u[1]);
            }
            None => s.push_str(",,\n"),
        }
    }
    s
}

/// Reads demonstration CSV `text` for `task`; `file` names it in errors. Checks the comment
/// (format, version, task, every environment parameter), the header, that each row has seven
/// fields with `t` counting 0, 1, …, that every number parses and is finite, that there is one
/// row per state of the task's horizon with controls in every row but the last, that states
/// are in the bicycle's valid set and controls within its bounds.
pub fn read(file: &str, text: &str, task: &Task) -> Result<ReadDemo, DemoError> {
    let err = |line: usize, message: String| DemoError::Csv {
        file: file.to_owned(),
        line: Some(line),
        message,
    };
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut lines = text
        .split('\n')
        .map(|l| l.strip_suffix('\r').unwrap_or(l))
        .enumerate()
        .map(|(i, l)| (i + 1, l))
        .filter(|(_, l)| !l.trim().is_empty());

    let expected_comment = format!(
        "`# {MAGIC} {VERSION} task={}{}`",
        task.name(),
        task.env_names()
            .iter()
            .map(|n| format!(" {n}=..."))
            .collect::<String>()
    );
    let Some((ln, comment)) = lines.next() else {
        return Err(DemoError::Csv {
            file: file.to_owned(),
            line: None,
            message: "empty file".into(),
        });
    };
    let (env, rho) = comment_fields(comment, task).map_err(|m| {
        err(
            ln,
            format!("{m} (expected the comment line {expected_comment})"),
        )
    })?;

    let Some((ln, header)) = lines.next() else {
        return Err(err(ln, format!("missing header `{HEADER}`")));
    };
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    if cols != COLUMNS {
        return Err(err(
            ln,
            format!("expected the header `{HEADER}`, found `{}`", header.trim()),
        ));
    }

    let bike = task.dynamics();
    let (lo, hi) = bike.control_bounds();
    let n = task.n_states();
    let mut states = Vec::with_capacity(n);
    let mut controls = Vec::with_capacity(n.saturating_sub(1));
    let mut last_line = ln;
    let mut rows: Vec<(usize, Vec<&str>)> = Vec::with_capacity(n);
    for (ln, line) in lines {
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != COLUMNS.len() {
            return Err(err(
                ln,
                format!(
                    "expected {} fields ({HEADER}), found {}",
                    COLUMNS.len(),
                    fields.len()
                ),
            ));
        }
        if rows.len() >= n {
            return Err(err(
                ln,
                format!(
                    "wrong length: more than {n} rows (the task's horizon is {}, states t = 0..={})",
                    task.horizon(),
                    task.horizon()
                ),
            ));
        }
        rows.push((ln, fields));
        last_line = ln;
    }
    if rows.len() != n {
        return Err(err(
            last_line,
            format!(
                "wrong length: {} rows, the task needs {n} (states t = 0..={})",
                rows.len(),
                task.horizon()
            ),
        ));
    }
    for (t, (ln, fields)) in rows.iter().enumerate() {
        let ln = *ln;
        if fields[0].parse::<usize>().ok() != Some(t) {
            return Err(err(
                ln,
                format!("column t: expected {t}, found `{}`", fields[0]),
            ));
        }
        let num = |k: usize| -> Result<f32, DemoError> {
            let f = fields[k];
            let v: f32 = f
                .parse()
                .map_err(|_| err(ln, format!("column {}: `{f}` is not a number", COLUMNS[k])))?;
            if !v.is_finite() {
                return Err(err(
                    ln,
                    format!("column {}: `{f}` is not finite", COLUMNS[k]),
                ));
            }
            Ok(v)
        };
        let x = [num(1)?, num(2)?, num(3)?, num(4)?];
        bike.check_state(&x)
            .map_err(|e| err(ln, format!("invalid state: {e}")))?;
        states.push(x);
        let last = t + 1 == n;
        if last {
            if !fields[5].is_empty() || !fields[6].is_empty() {
                return Err(err(
                    ln,
                    format!("the last row (t = {t}) must leave a and delta empty"),
                ));
            }
        } else {
            for k in [5, 6] {
                if fields[k].is_empty() {
                    return Err(err(ln, format!("column {} is empty", COLUMNS[k])));
                }
            }
            let u = [num(5)?, num(6)?];
            for j in 0..NU {
                if u[j] < lo[j] || u[j] > hi[j] {
                    return Err(err(
                        ln,
                        format!(
                            "column {}: {} outside the control bounds [{}, {}]",
                            COLUMNS[5 + j],
                            u[j],
                            lo[j],
                            hi[j]
                        ),
                    ));
                }
            }
            controls.push(u);
        }
    }
    Ok(ReadDemo {
        env,
        states,
        controls,
        rho,
    })
}

/// Parses `# tfstl-demo v1 task=NAME P=V … [rho=R]`.
fn comment_fields(line: &str, task: &Task) -> Result<(Env, Option<f32>), String> {
    let rest = line
        .trim()
        .strip_prefix('#')
        .ok_or_else(|| format!("found `{}`", short(line)))?;
    let mut words = rest.split_whitespace();
    match (words.next(), words.next()) {
        (Some(MAGIC), Some(VERSION)) => {}
        (Some(MAGIC), Some(v)) => return Err(format!("unsupported version `{v}`")),
        _ => return Err(format!("found `{}`", short(line))),
    }
    let names = task.env_names();
    let mut vals: Vec<Option<f32>> = vec![None; names.len()];
    let mut task_name = None;
    let mut rho = None;
    for w in words {
        let (k, v) = w
            .split_once('=')
            .ok_or_else(|| format!("`{w}` is not KEY=VALUE"))?;
        let number = || -> Result<f32, String> {
            v.parse::<f32>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| format!("{k}=`{v}` is not a finite number"))
        };
        if k == "task" {
            task_name = Some(v);
        } else if k == "rho" {
            rho = Some(number()?);
        } else if let Some(i) = names.iter().position(|n| n == k) {
            if vals[i].is_some() {
                return Err(format!("{k} is given twice"));
            }
            vals[i] = Some(number()?);
        } else {
            return Err(format!(
                "unknown key `{k}` (the task's environment parameters: {})",
                names.join(", ")
            ));
        }
    }
    match task_name {
        Some(n) if n == task.name() => {}
        Some(n) => return Err(format!("task={n}, but the task is `{}`", task.name())),
        None => return Err("missing task=".into()),
    }
    let params = vals
        .iter()
        .zip(names)
        .map(|(v, n)| v.ok_or_else(|| format!("missing the environment parameter {n}=")))
        .collect::<Result<Vec<f32>, String>>()?;
    Ok((Env::new(params), rho))
}

/// At most 40 characters of `s`, for messages.
fn short(s: &str) -> String {
    let t = s.trim();
    if t.chars().count() > 40 {
        format!("{}…", t.chars().take(40).collect::<String>())
    } else {
        t.to_owned()
    }
}
