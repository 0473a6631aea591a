//! Signal Temporal Logic: formulas, signal maps, robustness and its gradient.
//!
//! # Exact semantics (discrete time)
//!
//! This is the reference; `docs/DESIGN.md#stl-semantics` summarises it for users.
//!
//! Signals have `N` samples `0..N−1`; `W(t) = [t + a, min(t + b, N − 1)]` is the window of an
//! interval `[a, b]` at `t` (`b = inf` or an omitted interval runs to `N − 1`).
//!
//! | formula | ρ(t) |
//! |---|---|
//! | `s > c`, `s >= c` | `s(t) − c` (in `f32`) |
//! | `s < c`, `s <= c` | `c − s(t)` |
//! | `!φ` | `−ρφ(t)` |
//! | `φ & ψ`, `φ \| ψ`, `φ -> ψ` | `min(ρφ, ρψ)`, `max(ρφ, ρψ)`, `max(−ρφ, ρψ)` |
//! | `F[a,b] φ`, `G[a,b] φ` | `max`, `min` of `ρφ(t')` over `t' ∈ W(t)` |
//! | `φ U[a,b] ψ` | `max` over `t' ∈ W(t)` of `min(ρψ(t'), min_{t'' ∈ [t, t']} ρφ(t''))` |
//!
//! An empty window (`t + a > N − 1`) gives `−∞` for F and U and `+∞` for G. Signal samples may
//! be `±∞` but not NaN. Every operator costs O(N) whatever its window: sliding-window min/max by
//! van Herk / Gil–Werman, and for until the decomposition below, which equals the definition in
//! exact max–min algebra. The exact gradient is the subgradient with "first wins" ties: the left
//! operand of `&`, `|`, `->`; the smallest `t'` in a window; inside U, at the chosen `t'`,
//! `ψ(t')` before the φ-minimum, whose own ties go to the smallest `t''`.
//!
//! # Until decomposition
//!
//! `R(s) = min(ρφ(s), max(ρψ(s), R(s + 1)))` for `s = N−1 … 0`, `R(N) = −∞` (the unbounded
//! until from `s`). For `t + a ≤ N − 1`:
//!
//! `U[a,b](t) = min( {ρφ(t'') : t ≤ t'' ≤ t + a − 1} ∪ {Fψ(t + a), R(t + a)} )`,
//! `Fψ(s) = max {ρψ(t') : s ≤ t' ≤ min(s + b − a, N − 1)}`;
//!
//! the `ρφ` run is empty when `a = 0`, and for `b = inf` the `Fψ` term is left out.
//!
//! # Smooth semantics (`Mode::Smooth { beta }`)
//!
//! Exactly the expressions above — the table for predicates, `!`, `&`, `|`, `->`, F and G, the
//! decomposition (not the definition) for U — with every `max` and `min` of a finite multiset
//! `X` replaced by
//!
//! `max_β(X) = M + ln Σ_{x ∈ X} exp(β (x − M)) / β` with `M = max X`, and
//! `min_β(X) = −max_β(−X)`,
//!
//! where `max_β(X) = M` when `M = ±∞` and `−∞` elements contribute nothing. So a binary `&` is
//! `min_β{ρφ(t), ρψ(t)}`, `F[a,b]` is `max_β` of the whole window, and `U[a,b](t)` is one `min_β`
//! of the (up to `a + 2`-element) set above with `Fψ` and `R` themselves smooth:
//! `R(s) = min_β{ρφ(s), max_β{ρψ(s), R(s + 1)}}`. Empty windows give `∓∞` as in exact mode.
//!
//! Log-sum-exp is associative, so the engine is free in how it groups a set: windows are
//! streaming max-shifted sums (running max `m`, `Σ exp(β (x − m))`), binary operators a
//! max-shifted `logaddexp`, and `R` an exp-domain recursion with a moving centre. None of them
//! overflows for any `β · range` or turns infinities into NaN; they agree with direct enumeration
//! of the expressions above up to `f32` rounding (`exp` results below the smallest normal `f32`
//! are dropped, which is far below that rounding).
//!
//! Each `max_β`/`min_β` of `k` elements is within `ln(k)/β` of the exact one, and every operator
//! is 1-Lipschitz, so smooth → exact as β → ∞, with error at most the sum of `ln(k)/β` along the
//! worst path through the formula (the until recursion `R` contributes `ln 2/β` twice per step).
//!
//! The smooth gradient is the analytic derivative of these expressions; all local weights are
//! softmax weights in `[0, 1]`. A `max_β`/`min_β` whose value is `±∞` passes no gradient.

mod algebra;
mod backward;
mod chain;
mod eval;
mod formula;
mod forward;
mod lse;
mod signals;
mod template;
mod until;
mod window;

pub use eval::{
    Mode, Signals, Step, StlError, StlScratch, Workspace, stl_scratch_bytes, workspace_floats,
    workspace_indices,
};
pub use formula::{Cmp, Formula, FormulaError, Interval, Node, NodeId, formula_bytes};
pub use signals::{MAX_STATE, NAME_LEN, SignalError, SignalMap, SignalSet, signal_set_bytes};
pub use template::{EnvTerm, MapField, SignalTemplate, signal_template_bytes};
