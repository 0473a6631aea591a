//! The task loader's error: one line naming the file, the key (or line and column) and what is
//! wrong.

use std::fmt;

/// Why a task could not be loaded or used. Displays as one line:
/// `SOURCE:LINE:COL: message` (TOML syntax and schema errors) or `SOURCE: KEY: message`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct TaskError {
    /// The file (or `built-in coverage`).
    pub source: String,
    /// 1-based line and column, for errors the TOML reader locates.
    pub at: Option<(usize, usize)>,
    /// The key, e.g. `regions[1].radius`.
    pub key: Option<String>,
    /// What is wrong.
    pub message: String,
}

impl TaskError {
    /// An error about `key` in `source`.
    pub fn key(source: &str, key: impl Into<String>, message: impl Into<String>) -> Self {
        TaskError {
            source: source.to_owned(),
            at: None,
            key: Some(key.into()),
            message: message.into(),
        }
    }

    /// An error about the task as a whole (or its use).
    pub fn general(source: &str, message: impl Into<String>) -> Self {
        TaskError {
            source: source.to_owned(),
            at: None,
            key: None,
            message: message.into(),
        }
    }

    /// A TOML reader error: its message on one line, located by its byte span in `src`.
    pub fn toml(source: &str, src: &str, e: &toml::de::Error) -> Self {
        let at = e.span().map(|s| crate::spec::line_col(src, s.start));
        let message = e
            .message()
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .collect::<Vec<_>>()
            .join(" ");
        TaskError {
            source: source.to_owned(),
            at,
            key: None,
            message,
        }
    }
}

impl fmt::Display for TaskError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.source)?;
        if let Some((l, c)) = self.at {
            write!(f, ":{l}:{c}")?;
        }
        if let Some(k) = &self.key {
            write!(f, ": {k}")?;
        }
        write!(f, ": {}", self.message)
    }
}

impl std::error::Error for TaskError {}
