//! The typed error of spec parsing: what went wrong, and where (byte, line, column).

use std::fmt;
use tfstl::stl::FormulaError;

/// What the parser found where it expected something else.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Found {
    /// The text ended.
    End,
    /// A token, as written.
    Token(String),
}

impl fmt::Display for Found {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Found::End => f.write_str("end of spec"),
            Found::Token(t) => write!(f, "`{t}`"),
        }
    }
}

/// What is wrong with a spec.
#[derive(Clone, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum SpecErrorKind {
    /// A character that starts no token.
    UnexpectedChar(char),
    /// Something other than what the grammar allows here ([`Found::End`]: the text ended early).
    Expected {
        /// What would have been accepted, in words.
        expected: String,
        /// What was there instead.
        found: Found,
    },
    /// A number that does not parse, or is out of `f32` range.
    BadNumber {
        /// The number as written.
        text: String,
    },
    /// An interval whose bounds are not whole samples, too large, or with `b < a`.
    BadInterval {
        /// Why, in words.
        reason: String,
    },
    /// A predicate names a signal the resolver does not know.
    UnknownSignal {
        /// The name used.
        name: String,
        /// The names that are available.
        available: Vec<String>,
    },
    /// A `)` with no `(` open.
    UnmatchedClose,
    /// A name defined twice.
    Redefinition {
        /// The name.
        name: String,
        /// Line of the first definition.
        first_line: usize,
        /// Column of the first definition.
        first_col: usize,
    },
    /// A definition named `F`, `G` or `U`.
    KeywordAsName {
        /// The keyword.
        name: String,
    },
    /// A defined formula name used as a signal (`cov < 0` where `cov = ...`).
    DefinitionAsSignal {
        /// The name.
        name: String,
    },
    /// A definition that uses its own name.
    SelfReference {
        /// The name.
        name: String,
    },
    /// The formula (after expanding definitions) needs more nodes than the capacity.
    CapacityExceeded {
        /// The capacity in nodes.
        cap: usize,
    },
    /// Parentheses and unary operators nested deeper than the parser allows.
    TooDeep {
        /// The nesting limit.
        limit: usize,
    },
    /// More distinct signals than a formula can index.
    TooManySignals,
    /// The runtime rejected the formula (should not happen for parsed text).
    Formula(FormulaError),
}

impl fmt::Display for SpecErrorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SpecErrorKind::UnexpectedChar(c) => write!(f, "unexpected character `{c}`"),
            SpecErrorKind::Expected { expected, found } => {
                write!(f, "expected {expected}, found {found}")
            }
            SpecErrorKind::BadNumber { text } => {
                write!(
                    f,
                    "bad number `{text}` (expected a finite f32 like 2, -1.5, 1e-3, .5)"
                )
            }
            SpecErrorKind::BadInterval { reason } => write!(f, "bad interval: {reason}"),
            SpecErrorKind::UnknownSignal { name, available } => {
                write!(f, "unknown signal `{name}`; available: ")?;
                if available.is_empty() {
                    return f.write_str("none");
                }
                const SHOWN: usize = 32;
                for (i, a) in available.iter().take(SHOWN).enumerate() {
                    if i > 0 {
                        f.write_str(", ")?;
                    }
                    f.write_str(a)?;
                }
                if available.len() > SHOWN {
                    write!(f, ", … ({} more)", available.len() - SHOWN)?;
                }
                Ok(())
            }
            SpecErrorKind::UnmatchedClose => f.write_str("unmatched `)`"),
            SpecErrorKind::Redefinition {
                name,
                first_line,
                first_col,
            } => write!(
                f,
                "`{name}` is already defined (at {first_line}:{first_col})"
            ),
            SpecErrorKind::KeywordAsName { name } => {
                write!(
                    f,
                    "`{name}` is a keyword (F, G, U, eventually, always, until, implies) and cannot be defined"
                )
            }
            SpecErrorKind::DefinitionAsSignal { name } => write!(
                f,
                "`{name}` is a defined formula, not a signal; it cannot be compared"
            ),
            SpecErrorKind::SelfReference { name } => {
                write!(f, "`{name}` is used in its own definition")
            }
            SpecErrorKind::CapacityExceeded { cap } => {
                write!(f, "formula needs more than {cap} nodes (the capacity)")
            }
            SpecErrorKind::TooDeep { limit } => {
                write!(f, "formula nested deeper than {limit} levels")
            }
            SpecErrorKind::TooManySignals => {
                write!(f, "more than {} distinct signals", u16::MAX as usize + 1)
            }
            SpecErrorKind::Formula(e) => write!(f, "invalid formula: {e}"),
        }
    }
}

/// A spec error at a position: `spec:LINE:COL: message` (1-based line and column, column in
/// characters).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SpecError {
    /// What is wrong.
    pub kind: SpecErrorKind,
    /// Byte offset into the spec text.
    pub pos: usize,
    /// 1-based line.
    pub line: usize,
    /// 1-based column, in characters.
    pub col: usize,
}

impl SpecError {
    /// An error of `kind` at byte `pos` of `text`.
    pub fn at(text: &str, pos: usize, kind: SpecErrorKind) -> Self {
        let (line, col) = line_col(text, pos);
        SpecError {
            kind,
            pos,
            line,
            col,
        }
    }

    /// Displays as `SOURCE:LINE:COL: message`, e.g. with a spec file's path as `source`.
    pub fn in_source<'a>(&'a self, source: &'a str) -> impl fmt::Display + 'a {
        InSource { e: self, source }
    }
}

struct InSource<'a> {
    e: &'a SpecError,
    source: &'a str,
}

impl fmt::Display for InSource<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}:{}:{}: {}",
            self.source, self.e.line, self.e.col, self.e.kind
        )
    }
}

impl fmt::Display for SpecError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.in_source("spec").fmt(f)
    }
}

impl std::error::Error for SpecError {}

/// 1-based (line, column in characters) of byte `pos` in `text`.
pub fn line_col(text: &str, pos: usize) -> (usize, usize) {
    let pos = pos.min(text.len());
    let before = text.get(..pos).unwrap_or(text);
    let line = before.matches('\n').count() + 1;
    let start = before.rfind('\n').map_or(0, |i| i + 1);
    let col = before[start..].chars().count() + 1;
    (line, col)
}
