//! Property: for random formulas, print → parse gives the same nodes (thresholds bit for bit),
//! and the canonical text is a fixed point of parse → print.

use proptest::prelude::*;
use tfstl::stl::{Cmp, Formula, Interval, Node, NodeId};
use tfstl_tools::caps::HOST_CAP;
use tfstl_tools::spec::{SignalNames, parse_host, print};

/// Signal names, including ones that look like keywords or `inf`.
const NAMES: [&str; 7] = ["x", "V", "d_goal", "F1", "Gx", "_u", "inf"];

#[derive(Clone, Debug)]
enum Ast {
    Pred(u16, Cmp, f32),
    Not(Box<Ast>),
    And(Box<Ast>, Box<Ast>),
    Or(Box<Ast>, Box<Ast>),
    Implies(Box<Ast>, Box<Ast>),
    Eventually(Interval, Box<Ast>),
    Always(Interval, Box<Ast>),
    Until(Interval, Box<Ast>, Box<Ast>),
}

fn cmp() -> impl Strategy<Value = Cmp> {
    prop_oneof![Just(Cmp::Lt), Just(Cmp::Le), Just(Cmp::Gt), Just(Cmp::Ge)]
}

fn threshold() -> impl Strategy<Value = f32> {
    prop_oneof![
        // Every finite f32, subnormals and -0 included.
        any::<u32>()
            .prop_map(f32::from_bits)
            .prop_filter("finite", |c| c.is_finite()),
        Just(0.0f32),
        Just(-0.0f32),
        (-100i32..100).prop_map(|k| k as f32 / 8.0),
    ]
}

fn interval() -> impl Strategy<Value = Interval> {
    prop_oneof![
        Just(Interval::ALL),
        (0u32..30).prop_map(Interval::from),
        (0u32..30, 0u32..30).prop_map(|(a, w)| Interval { a, b: Some(a + w) }),
        (any::<u32>(), any::<u32>()).prop_map(|(a, b)| Interval {
            a: a.min(b),
            b: Some(a.max(b))
        }),
    ]
}

fn ast() -> impl Strategy<Value = Ast> {
    let leaf =
        (0u16..NAMES.len() as u16, cmp(), threshold()).prop_map(|(s, c, t)| Ast::Pred(s, c, t));
    leaf.prop_recursive(6, 64, 2, |inner| {
        let b = |x| Box::new(x);
        prop_oneof![
            inner.clone().prop_map(move |a| Ast::Not(b(a))),
            (inner.clone(), inner.clone()).prop_map(move |(x, y)| Ast::And(b(x), b(y))),
            (inner.clone(), inner.clone()).prop_map(move |(x, y)| Ast::Or(b(x), b(y))),
            (inner.clone(), inner.clone()).prop_map(move |(x, y)| Ast::Implies(b(x), b(y))),
            (interval(), inner.clone()).prop_map(move |(i, x)| Ast::Eventually(i, b(x))),
            (interval(), inner.clone()).prop_map(move |(i, x)| Ast::Always(i, b(x))),
            (interval(), inner.clone(), inner).prop_map(move |(i, x, y)| Ast::Until(i, b(x), b(y))),
        ]
    })
}

/// Builds bottom-up, left operand first.
fn build(a: &Ast, f: &mut Formula<HOST_CAP>) -> NodeId {
    match a {
        Ast::Pred(s, c, t) => f.pred(*s, *c, *t),
        Ast::Not(x) => {
            let x = build(x, f);
            f.not(x)
        }
        Ast::And(x, y) => {
            let (x, y) = (build(x, f), build(y, f));
            f.and(x, y)
        }
        Ast::Or(x, y) => {
            let (x, y) = (build(x, f), build(y, f));
            f.or(x, y)
        }
        Ast::Implies(x, y) => {
            let (x, y) = (build(x, f), build(y, f));
            f.implies(x, y)
        }
        Ast::Eventually(i, x) => {
            let x = build(x, f);
            f.eventually(*i, x)
        }
        Ast::Always(i, x) => {
            let x = build(x, f);
            f.always(*i, x)
        }
        Ast::Until(i, x, y) => {
            let (x, y) = (build(x, f), build(y, f));
            f.until(*i, x, y)
        }
    }
    .expect("generated formulas fit the host capacity")
}

/// Node equality with thresholds compared bit for bit (so `-0` ≠ `0`).
fn same_bits(a: &[Node], b: &[Node]) -> bool {
    a.len() == b.len()
        && a.iter().zip(b).all(|(x, y)| match (x, y) {
            (Node::Pred { c: c1, .. }, Node::Pred { c: c2, .. }) => {
                x == y && c1.to_bits() == c2.to_bits()
            }
            _ => x == y,
        })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(2000))]

    #[test]
    fn print_then_parse_gives_the_same_nodes(a in ast()) {
        let mut f = Formula::<HOST_CAP>::new();
        build(&a, &mut f);
        let text = print(&f, &NAMES);
        let mut names = SignalNames::fixed(NAMES);
        let g = parse_host(&text, &mut names)
            .map_err(|e| TestCaseError::fail(format!("{text:?}: {e}")))?;
        prop_assert!(same_bits(f.nodes(), g.nodes()), "{text}\n{:?}\n{:?}", f.nodes(), g.nodes());
        prop_assert_eq!(print(&g, &NAMES), text);
    }

    #[test]
    fn parse_never_panics_on_arbitrary_text(s in "[a-zFGU_ 0-9.<>=!&|()\\[\\],;#\n-]{0,60}") {
        let mut names = SignalNames::in_order();
        if let Ok(f) = parse_host(&s, &mut names) {
            // Whatever parses prints to text that parses to the same formula.
            let text = print(&f, names.names());
            let mut again = SignalNames::fixed(names.names().iter().cloned());
            prop_assert_eq!(parse_host(&text, &mut again).ok(), Some(f));
        }
    }
}

#[test]
fn minimal_parentheses_and_fixed_spacing() {
    // Minimal, except that a predicate under `!`, `F`, `G` is parenthesised for the reader.
    let cases = [
        ("F[0,8] (a < 0 & b < 2)", "F[0,8] (a < 0 & b < 2)"),
        ("((a<1) & (b<2)) & (c<3)", "a < 1 & b < 2 & c < 3"),
        ("a<1 & (b<2 & c<3)", "a < 1 & (b < 2 & c < 3)"),
        ("(a<1 -> b<2) -> c<3", "(a < 1 -> b < 2) -> c < 3"),
        ("a<1 -> (b<2 -> c<3)", "a < 1 -> b < 2 -> c < 3"),
        ("(a<1 U b<2) U c<3", "a < 1 U b < 2 U c < 3"),
        ("a<1 U (b<2 U c<3)", "a < 1 U (b < 2 U c < 3)"),
        (
            "(F a<1) U[2,inf] (G[1,3] b<2)",
            "F (a < 1) U[2,inf] G[1,3] (b < 2)",
        ),
        ("!(a<1 | b<2)", "!(a < 1 | b < 2)"),
        ("(a<1 | b<2) & c<3", "(a < 1 | b < 2) & c < 3"),
        ("a<=1e-7 | b>=3e20 | c>-0", "a <= 1e-7 | b >= 3e20 | c > -0"),
        ("a < 0.001 | b < 123456.5", "a < 0.001 | b < 123456.5"),
    ];
    for (text, want) in cases {
        let mut names = SignalNames::in_order();
        let f = parse_host(text, &mut names).unwrap();
        assert_eq!(print(&f, names.names()), want, "{text}");
    }
}
