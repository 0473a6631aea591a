//! Signal Temporal Logic: formulas, signal maps, robustness and its gradient.
//!
//! Semantics (discrete time, DESIGN §4): predicates `s OP c`, `!`, `&`, `|`, `->`, and the
//! bounded-horizon temporal operators `F[a,b]`, `G[a,b]`, `U[a,b]` whose windows are clipped at
//! the end of the signal; an empty window gives `−∞` (F, U) or `+∞` (G).

mod formula;
mod signals;
mod template;

pub use formula::{Cmp, Formula, FormulaError, Interval, Node, NodeId};
pub use signals::{MAX_STATE, NAME_LEN, SignalError, SignalMap, SignalSet};
pub use template::{EnvTerm, MapField, SignalTemplate};
mod eval;

pub use eval::{Mode, Signals, Step, StlError, Workspace, workspace_floats, workspace_indices};
