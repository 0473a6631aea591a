//! Canonical spec text: minimal parentheses (plus one around a predicate under `!`, `F`, `G`),
//! fixed spacing, thresholds that parse back to the
//! identical `f32`, intervals `[a,b]` / `[a,inf]` and `[0,inf]` left out.
//!
//! For a formula in the parser's postfix order (left operand first — what [`super::parse`]
//! and the builder methods used bottom-up produce), `parse(print(f)) == f` node for node.

use std::fmt::Write;
use tfstl::stl::{Formula, Interval, Node, NodeId};

/// Binding strength: `->` 1, `|` 2, `&` 3, `U` 4, unary 5, predicate 6.
fn prec(n: &Node) -> u8 {
    match n {
        Node::Implies(..) => 1,
        Node::Or(..) => 2,
        Node::And(..) => 3,
        Node::Until(..) => 4,
        Node::Not(_) | Node::Eventually(..) | Node::Always(..) => 5,
        Node::Pred { .. } => 6,
    }
}

/// The whole formula as canonical text (empty for an empty formula). Signal `i` prints as
/// `names[i]`, or `s<i>` when `names` is too short.
///
/// ```
/// use tfstl::stl::{Cmp, Formula, Interval};
/// use tfstl_tools::spec::print;
/// let mut f = Formula::<8>::new();
/// let a = f.pred(0, Cmp::Lt, 0.0)?;
/// let b = f.pred(1, Cmp::Lt, 2.0)?;
/// let c = f.and(a, b)?;
/// f.eventually(Interval::bounded(0, 8)?, c)?;
/// assert_eq!(print(&f, &["d_cov", "V"]), "F[0,8] (d_cov < 0 & V < 2)");
/// # Ok::<(), tfstl::stl::FormulaError>(())
/// ```
pub fn print<const CAP: usize, S: AsRef<str>>(f: &Formula<CAP>, names: &[S]) -> String {
    f.root()
        .map_or_else(String::new, |r| print_node(f, r, names))
}

/// The subformula rooted at `node` as canonical text (empty if `node` is out of range).
pub fn print_node<const CAP: usize, S: AsRef<str>>(
    f: &Formula<CAP>,
    node: NodeId,
    names: &[S],
) -> String {
    let mut out = String::new();
    if (node as usize) < f.len() {
        write_node(&mut out, f.nodes(), node, names, 0);
    }
    out
}

/// A threshold as text that parses back to the identical `f32`: Rust's shortest round-trip
/// `{}`, or `{:e}` where that is much shorter (`1e-7`, `3e20`).
pub fn threshold_text(c: f32) -> String {
    let plain = format!("{c}");
    let exp = format!("{c:e}");
    if plain.len() > exp.len() + 4 {
        exp
    } else {
        plain
    }
}

/// `[a,b]`, `[a,inf]`, or nothing for `[0,inf]`.
pub fn interval_text(i: Interval) -> String {
    match (i.is_all(), i.b) {
        (true, _) => String::new(),
        (false, Some(b)) => format!("[{},{b}]", i.a),
        (false, None) => format!("[{},inf]", i.a),
    }
}

/// A signal's name, or `s<i>` when it has none.
pub fn signal_name<S: AsRef<str>>(names: &[S], i: u16) -> String {
    names
        .get(i as usize)
        .map_or_else(|| format!("s{i}"), |n| n.as_ref().to_owned())
}

fn write_node<S: AsRef<str>>(out: &mut String, nodes: &[Node], id: NodeId, names: &[S], min: u8) {
    let n = &nodes[id as usize];
    let paren = prec(n) < min;
    if paren {
        out.push('(');
    }
    // `write!` into a String cannot fail.
    match *n {
        Node::Pred { signal, cmp, c } => {
            let _ = write!(
                out,
                "{} {} {}",
                signal_name(names, signal),
                cmp.symbol(),
                threshold_text(c)
            );
        }
        Node::Not(a) => {
            out.push('!');
            write_unary_operand(out, nodes, a, names);
        }
        Node::Eventually(i, a) | Node::Always(i, a) => {
            out.push(if matches!(n, Node::Always(..)) {
                'G'
            } else {
                'F'
            });
            out.push_str(&interval_text(i));
            out.push(' ');
            write_unary_operand(out, nodes, a, names);
        }
        Node::Implies(a, b) => binary(out, nodes, names, (a, 2), " -> ", (b, 1)),
        Node::Or(a, b) => binary(out, nodes, names, (a, 2), " | ", (b, 3)),
        Node::And(a, b) => binary(out, nodes, names, (a, 3), " & ", (b, 4)),
        Node::Until(i, a, b) => {
            let op = format!(" U{} ", interval_text(i));
            binary(out, nodes, names, (a, 4), &op, (b, 5));
        }
    }
    if paren {
        out.push(')');
    }
}

/// The operand of `!`, `F`, `G`: a predicate is parenthesised for the reader (`!(d < 0)`, not
/// `!d < 0`), other operands only when precedence needs it.
fn write_unary_operand<S: AsRef<str>>(out: &mut String, nodes: &[Node], a: NodeId, names: &[S]) {
    let min = if matches!(nodes[a as usize], Node::Pred { .. }) {
        7
    } else {
        5
    };
    write_node(out, nodes, a, names, min);
}

fn binary<S: AsRef<str>>(
    out: &mut String,
    nodes: &[Node],
    names: &[S],
    (a, pa): (NodeId, u8),
    op: &str,
    (b, pb): (NodeId, u8),
) {
    write_node(out, nodes, a, names, pa);
    out.push_str(op);
    write_node(out, nodes, b, names, pb);
}
