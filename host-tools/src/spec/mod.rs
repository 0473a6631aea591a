//! STL spec text: the parser (text → [`Formula`]), the canonical printer (formula → text), and
//! the signal-name resolver between them.
//!
//! Syntax (docs/spec.md): `!`, `&`, `|`, `->`, `F[a,b]`, `G[a,b]`, `φ U[a,b] ψ` (interval `[a,b]`,
//! `[a,inf]`, or omitted for `[0,inf]`), parentheses, predicates `name OP number` with
//! `OP ∈ {<, <=, >, >=}`. Tightest first: unary (`!`, `F`, `G`), `U`, `&`, `|`, `->`; `->` is
//! right-associative, the others left. Before the formula, definitions `name = formula`
//! (ended by `;` or a line break) name subformulas, expanded inline where used. `#` comments
//! to the end of the line.
//!
//! ```
//! use tfstl_tools::spec::{SignalNames, parse_host, print};
//! let text = "cov = d_cov < 0 & V < 2; goal = d_goal < 0 & V < 0.5; obs = d_obs < 0
//!             ((F G[0,8] cov) U (F G goal)) & G !obs";
//! let mut names = SignalNames::in_order();
//! let f = parse_host(text, &mut names)?;
//! assert_eq!(
//!     print(&f, names.names()),
//!     "F G[0,8] (d_cov < 0 & V < 2) U F G (d_goal < 0 & V < 0.5) & G !(d_obs < 0)"
//! );
//! # Ok::<(), tfstl_tools::spec::SpecError>(())
//! ```

pub mod csv;
mod error;
pub mod eval;
mod lex;
mod names;
mod parse;
mod print;
mod tree;

pub use error::{Found, SpecError, SpecErrorKind, line_col};
pub use names::{ResolveError, SignalNames};
pub use parse::{NEST_LIMIT, parse};
pub use print::{interval_text, print, print_node, signal_name, threshold_text};
pub use tree::{signals_read, subformula};

use crate::caps::HOST_CAP;
use tfstl::stl::Formula;

/// A formula of [`HOST_CAP`] nodes.
pub type HostFormula = Formula<HOST_CAP>;

/// [`parse`] at the host capacity.
pub fn parse_host(src: &str, names: &mut SignalNames) -> Result<HostFormula, SpecError> {
    parse::<HOST_CAP>(src, names)
}
