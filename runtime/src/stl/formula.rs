//! STL formulas of fixed capacity, stored as a tree in postfix order.

use crate::footprint::{Abi, heapless_vec, record};
use core::fmt;
use serde::{Deserialize, Serialize};

/// Index of a node inside a [`Formula`].
pub type NodeId = u16;

/// Comparison of a predicate `signal OP c`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Cmp {
    /// `s > c`, robustness `s − c`.
    Gt,
    /// `s >= c`, robustness `s − c`.
    Ge,
    /// `s < c`, robustness `c − s`.
    Lt,
    /// `s <= c`, robustness `c − s`.
    Le,
}

impl Cmp {
    /// The operator as written in spec text.
    pub const fn symbol(self) -> &'static str {
        match self {
            Cmp::Gt => ">",
            Cmp::Ge => ">=",
            Cmp::Lt => "<",
            Cmp::Le => "<=",
        }
    }

    /// `+1` for `>`/`>=`, `−1` for `<`/`<=`: robustness is `sign · (s − c)`.
    pub const fn sign(self) -> f32 {
        match self {
            Cmp::Gt | Cmp::Ge => 1.0,
            Cmp::Lt | Cmp::Le => -1.0,
        }
    }
}

/// A time interval `[a, b]` in samples; `b = None` is `[a, inf]`, i.e. up to the end of the
/// signal. An omitted interval in spec text is `[0, inf]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Interval {
    /// First offset (inclusive).
    pub a: u32,
    /// Last offset (inclusive); `None` runs to the end of the signal.
    pub b: Option<u32>,
}

impl Interval {
    /// `[0, inf]`, the interval of an operator written without one.
    pub const ALL: Interval = Interval { a: 0, b: None };

    /// `[a, b]`; `b < a` is rejected.
    pub const fn bounded(a: u32, b: u32) -> Result<Self, FormulaError> {
        if b < a {
            Err(FormulaError::BadInterval)
        } else {
            Ok(Interval { a, b: Some(b) })
        }
    }

    /// `[a, inf]`.
    pub const fn from(a: u32) -> Self {
        Interval { a, b: None }
    }

    /// Whether this is `[0, inf]`.
    pub const fn is_all(&self) -> bool {
        self.a == 0 && self.b.is_none()
    }
}

/// One node of a formula. Children are referenced by [`NodeId`] and always precede their parent.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Node {
    /// `signal OP c`.
    Pred {
        /// Index of the signal (a column of the signal matrix).
        signal: u16,
        /// Comparison.
        cmp: Cmp,
        /// Threshold.
        c: f32,
    },
    /// `!φ`.
    Not(NodeId),
    /// `φ & ψ`.
    And(NodeId, NodeId),
    /// `φ | ψ`.
    Or(NodeId, NodeId),
    /// `φ -> ψ`.
    Implies(NodeId, NodeId),
    /// `F[a,b] φ`.
    Eventually(Interval, NodeId),
    /// `G[a,b] φ`.
    Always(Interval, NodeId),
    /// `φ U[a,b] ψ` (non-strict: φ holds on `[t, t']` including `t'`).
    Until(Interval, NodeId, NodeId),
}

impl Node {
    /// The children of this node (up to two), in operand order.
    pub fn children(&self) -> ([NodeId; 2], usize) {
        match *self {
            Node::Pred { .. } => ([0, 0], 0),
            Node::Not(a) | Node::Eventually(_, a) | Node::Always(_, a) => ([a, 0], 1),
            Node::And(a, b) | Node::Or(a, b) | Node::Implies(a, b) | Node::Until(_, a, b) => {
                ([a, b], 2)
            }
        }
    }

    /// The interval of a temporal node.
    pub fn interval(&self) -> Option<Interval> {
        match *self {
            Node::Eventually(i, _) | Node::Always(i, _) | Node::Until(i, _, _) => Some(i),
            _ => None,
        }
    }
}

/// Why a formula could not be built or accepted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[non_exhaustive]
pub enum FormulaError {
    /// More nodes than the formula's capacity.
    CapacityExceeded,
    /// A child index that does not name an earlier node.
    BadChild,
    /// A node used as a child twice (formulas are trees).
    NodeReused,
    /// A node other than the root that no parent uses.
    Disconnected,
    /// The formula has no nodes.
    Empty,
    /// An interval `[a, b]` with `b < a`.
    BadInterval,
    /// A predicate threshold that is NaN or infinite.
    BadThreshold,
}

impl fmt::Display for FormulaError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            FormulaError::CapacityExceeded => "formula exceeds its node capacity",
            FormulaError::BadChild => "a child index does not name an earlier node",
            FormulaError::NodeReused => "a node is used as a child more than once",
            FormulaError::Disconnected => "a node other than the root has no parent",
            FormulaError::Empty => "the formula is empty",
            FormulaError::BadInterval => "an interval [a,b] has b < a",
            FormulaError::BadThreshold => "a predicate threshold is not finite",
        })
    }
}

impl core::error::Error for FormulaError {}

/// An STL formula of at most `CAP` nodes, stored in postfix order: every child precedes its
/// parent and the last node is the root. Built bottom-up with the builder methods or accepted
/// from a node list with [`Formula::from_nodes`]; building past capacity is an error.
///
/// ```
/// use tfstl::stl::{Cmp, Formula, Interval};
/// // G[0,8] (v < 2)
/// let mut f = Formula::<4>::new();
/// let p = f.pred(0, Cmp::Lt, 2.0)?;
/// f.always(Interval::bounded(0, 8)?, p)?;
/// assert_eq!(f.len(), 2);
/// # Ok::<(), tfstl::stl::FormulaError>(())
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct Formula<const CAP: usize> {
    nodes: heapless::Vec<Node, CAP>,
    // `used[i]`: node i is already some node's child.
    used: heapless::Vec<bool, CAP>,
}

/// `size_of::<Formula<cap>>()`.
pub const fn formula_bytes(abi: Abi, cap: usize) -> usize {
    let nodes = heapless_vec(abi, size_of::<Node>(), align_of::<Node>(), cap);
    let used = heapless_vec(abi, 1, 1, cap);
    record(&[nodes, used], abi.usize_bytes)
}

impl<const CAP: usize> Default for Formula<CAP> {
    fn default() -> Self {
        Self::new()
    }
}

impl<const CAP: usize> Formula<CAP> {
    /// An empty formula.
    pub const fn new() -> Self {
        Formula {
            nodes: heapless::Vec::new(),
            used: heapless::Vec::new(),
        }
    }

    /// The nodes in postfix order (root last).
    pub fn nodes(&self) -> &[Node] {
        &self.nodes
    }

    /// Number of nodes.
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// Whether the formula has no nodes.
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// The root (the last node), if any.
    pub fn root(&self) -> Option<NodeId> {
        self.nodes.len().checked_sub(1).map(|i| i as NodeId)
    }

    /// Appends a node after checking its children and threshold; returns its id.
    pub fn push(&mut self, node: Node) -> Result<NodeId, FormulaError> {
        if self.nodes.len() >= CAP || self.nodes.len() > NodeId::MAX as usize {
            return Err(FormulaError::CapacityExceeded);
        }
        if let Node::Pred { c, .. } = node
            && !c.is_finite()
        {
            return Err(FormulaError::BadThreshold);
        }
        if let Some(i) = node.interval()
            && matches!(i.b, Some(b) if b < i.a)
        {
            return Err(FormulaError::BadInterval);
        }
        let (ch, k) = node.children();
        let here = self.nodes.len();
        for (j, &c) in ch[..k].iter().enumerate() {
            let c = c as usize;
            if c >= here {
                return Err(FormulaError::BadChild);
            }
            if self.used[c] || (j == 1 && ch[0] as usize == c) {
                return Err(FormulaError::NodeReused);
            }
        }
        for &c in &ch[..k] {
            self.used[c as usize] = true;
        }
        // Capacity was checked above, so neither push can fail.
        self.nodes
            .push(node)
            .map_err(|_| FormulaError::CapacityExceeded)?;
        self.used
            .push(false)
            .map_err(|_| FormulaError::CapacityExceeded)?;
        Ok(here as NodeId)
    }

    /// Predicate `signal OP c`.
    pub fn pred(&mut self, signal: u16, cmp: Cmp, c: f32) -> Result<NodeId, FormulaError> {
        self.push(Node::Pred { signal, cmp, c })
    }

    /// `!a`.
    pub fn not(&mut self, a: NodeId) -> Result<NodeId, FormulaError> {
        self.push(Node::Not(a))
    }

    /// `a & b`.
    pub fn and(&mut self, a: NodeId, b: NodeId) -> Result<NodeId, FormulaError> {
        self.push(Node::And(a, b))
    }

    /// `a | b`.
    pub fn or(&mut self, a: NodeId, b: NodeId) -> Result<NodeId, FormulaError> {
        self.push(Node::Or(a, b))
    }

    /// `a -> b`.
    pub fn implies(&mut self, a: NodeId, b: NodeId) -> Result<NodeId, FormulaError> {
        self.push(Node::Implies(a, b))
    }

    /// `F[i] a`.
    pub fn eventually(&mut self, i: Interval, a: NodeId) -> Result<NodeId, FormulaError> {
        self.push(Node::Eventually(i, a))
    }

    /// `G[i] a`.
    pub fn always(&mut self, i: Interval, a: NodeId) -> Result<NodeId, FormulaError> {
        self.push(Node::Always(i, a))
    }

    /// `a U[i] b`.
    pub fn until(&mut self, i: Interval, a: NodeId, b: NodeId) -> Result<NodeId, FormulaError> {
        self.push(Node::Until(i, a, b))
    }

    /// Accepts a node list in postfix order after checking that it is one tree rooted at the
    /// last node.
    pub fn from_nodes(nodes: &[Node]) -> Result<Self, FormulaError> {
        let mut f = Self::new();
        for &n in nodes {
            f.push(n)?;
        }
        f.check()?;
        Ok(f)
    }

    /// Checks that the formula is non-empty and one tree: every node but the root has a parent.
    pub fn check(&self) -> Result<(), FormulaError> {
        let n = self.nodes.len();
        if n == 0 {
            return Err(FormulaError::Empty);
        }
        if self.used[..n - 1].iter().any(|u| !u) {
            return Err(FormulaError::Disconnected);
        }
        Ok(())
    }

    /// Nesting depth (a predicate has depth 1); 0 for an empty formula.
    pub fn depth(&self) -> usize {
        self.fold(|_, kids| 1 + kids.iter().copied().max().unwrap_or(0))
    }

    /// Samples after `t` that ρ(t) can depend on; `None` when an interval is unbounded.
    pub fn horizon(&self) -> Option<u32> {
        let mut out: heapless::Vec<Option<u32>, CAP> = heapless::Vec::new();
        for node in self.nodes.iter() {
            let (ch, k) = node.children();
            let mut kids = None::<Option<u32>>;
            for &c in &ch[..k] {
                let h = out[c as usize];
                kids = Some(match kids {
                    None => h,
                    Some(prev) => match (prev, h) {
                        (Some(a), Some(b)) => Some(a.max(b)),
                        _ => None,
                    },
                });
            }
            let kid = kids.unwrap_or(Some(0));
            let h = match node.interval() {
                None => kid,
                Some(Interval { b: None, .. }) => None,
                Some(Interval { b: Some(b), .. }) => kid.and_then(|k| k.checked_add(b)),
            };
            // Capacity equals ours, so this cannot fail.
            let _ = out.push(h);
        }
        out.last().copied().flatten()
    }

    /// Largest signal index any predicate reads.
    pub fn max_signal(&self) -> Option<u16> {
        self.nodes
            .iter()
            .filter_map(|n| match n {
                Node::Pred { signal, .. } => Some(*signal),
                _ => None,
            })
            .max()
    }

    /// Bottom-up fold over the nodes; returns the root's value (`T::default()` when empty).
    fn fold<T: Copy + Default>(&self, mut f: impl FnMut(&Node, &[T]) -> T) -> T {
        let mut out: heapless::Vec<T, CAP> = heapless::Vec::new();
        for node in self.nodes.iter() {
            let (ch, k) = node.children();
            let mut kids = [T::default(); 2];
            for (j, &c) in ch[..k].iter().enumerate() {
                kids[j] = out[c as usize];
            }
            let v = f(node, &kids[..k]);
            let _ = out.push(v);
        }
        out.last().copied().unwrap_or_default()
    }
}

impl<const CAP: usize> Serialize for Formula<CAP> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.nodes.serialize(s)
    }
}

impl<'de, const CAP: usize> Deserialize<'de> for Formula<CAP> {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let nodes = heapless::Vec::<Node, CAP>::deserialize(d)?;
        Formula::from_nodes(&nodes).map_err(serde::de::Error::custom)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builds_and_checks_a_tree() {
        let mut f = Formula::<8>::new();
        let a = f.pred(0, Cmp::Lt, 2.0).unwrap();
        let b = f.pred(1, Cmp::Gt, 0.0).unwrap();
        let u = f.until(Interval::bounded(1, 5).unwrap(), a, b).unwrap();
        f.eventually(Interval::ALL, u).unwrap();
        assert!(f.check().is_ok());
        assert_eq!(f.depth(), 3);
        assert_eq!(f.horizon(), None);
        assert_eq!(f.max_signal(), Some(1));
        assert_eq!(f.root(), Some(3));
    }

    #[test]
    fn horizon_adds_nested_bounds() {
        let mut f = Formula::<8>::new();
        let a = f.pred(0, Cmp::Lt, 2.0).unwrap();
        let g = f.always(Interval::bounded(0, 8).unwrap(), a).unwrap();
        let b = f.pred(1, Cmp::Lt, 2.0).unwrap();
        let e = f.eventually(Interval::bounded(2, 4).unwrap(), b).unwrap();
        f.and(g, e).unwrap();
        assert_eq!(f.horizon(), Some(8));
    }

    #[test]
    fn rejects_bad_structure() {
        let mut f = Formula::<2>::new();
        let a = f.pred(0, Cmp::Lt, 2.0).unwrap();
        assert_eq!(f.and(a, a), Err(FormulaError::NodeReused));
        assert_eq!(f.not(5), Err(FormulaError::BadChild));
        f.not(a).unwrap();
        assert_eq!(f.not(1), Err(FormulaError::CapacityExceeded));
        assert_eq!(
            Formula::<4>::from_nodes(&[
                Node::Pred {
                    signal: 0,
                    cmp: Cmp::Gt,
                    c: 0.0
                },
                Node::Pred {
                    signal: 0,
                    cmp: Cmp::Gt,
                    c: 1.0
                },
            ]),
            Err(FormulaError::Disconnected)
        );
        assert_eq!(Formula::<4>::from_nodes(&[]), Err(FormulaError::Empty));
        let mut g = Formula::<4>::new();
        assert_eq!(
            g.pred(0, Cmp::Gt, f32::NAN),
            Err(FormulaError::BadThreshold)
        );
        assert_eq!(Interval::bounded(3, 2), Err(FormulaError::BadInterval));
    }
}
