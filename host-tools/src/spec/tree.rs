//! Host-side helpers over a formula's tree.

use tfstl::stl::{Formula, FormulaError, Node, NodeId};

/// The subtree rooted at `node`, copied into a formula of its own (postfix, left operand
/// first); `None` if `node` is out of range. Lets a host tool evaluate any subformula.
pub fn subformula<const CAP: usize>(f: &Formula<CAP>, node: NodeId) -> Option<Formula<CAP>> {
    if node as usize >= f.len() {
        return None;
    }
    let mut out = Formula::new();
    copy(f.nodes(), node, &mut out).ok()?;
    Some(out)
}

fn copy<const CAP: usize>(
    nodes: &[Node],
    id: NodeId,
    out: &mut Formula<CAP>,
) -> Result<NodeId, FormulaError> {
    let n = nodes[id as usize];
    let (ch, k) = n.children();
    let mut new = [0; 2];
    for j in 0..k {
        new[j] = copy(nodes, ch[j], out)?;
    }
    out.push(match n {
        Node::Pred { .. } => n,
        Node::Not(_) => Node::Not(new[0]),
        Node::And(..) => Node::And(new[0], new[1]),
        Node::Or(..) => Node::Or(new[0], new[1]),
        Node::Implies(..) => Node::Implies(new[0], new[1]),
        Node::Eventually(i, _) => Node::Eventually(i, new[0]),
        Node::Always(i, _) => Node::Always(i, new[0]),
        Node::Until(i, ..) => Node::Until(i, new[0], new[1]),
    })
}

/// The distinct signals the formula's predicates read, ascending.
pub fn signals_read<const CAP: usize>(f: &Formula<CAP>) -> Vec<u16> {
    let mut s: Vec<u16> = f
        .nodes()
        .iter()
        .filter_map(|n| match n {
            Node::Pred { signal, .. } => Some(*signal),
            _ => None,
        })
        .collect();
    s.sort_unstable();
    s.dedup();
    s
}
