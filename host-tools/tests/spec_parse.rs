//! Spec text: precedence and associativity, numbers and intervals, definitions, the paper's
//! spec, and every error class with its position and message.

use tfstl::stl::{Cmp, Formula, Interval, Node, NodeId};
use tfstl_tools::caps::HOST_CAP;
use tfstl_tools::spec::{
    Found, NEST_LIMIT, SignalNames, SpecError, SpecErrorKind, parse, parse_host, print,
};

/// A fully parenthesised prefix rendering, obviously unambiguous: `(& (< x 1) (F[0,8] …))`.
fn sexp<const CAP: usize>(f: &Formula<CAP>, names: &SignalNames) -> String {
    fn go(nodes: &[Node], id: NodeId, names: &SignalNames) -> String {
        let iv = |i: Interval| match i.b {
            _ if i.is_all() => String::new(),
            Some(b) => format!("[{},{b}]", i.a),
            None => format!("[{},inf]", i.a),
        };
        match nodes[id as usize] {
            Node::Pred { signal, cmp, c } => {
                format!("({} {} {c})", cmp.symbol(), names.name(signal).unwrap())
            }
            Node::Not(a) => format!("(! {})", go(nodes, a, names)),
            Node::And(a, b) => format!("(& {} {})", go(nodes, a, names), go(nodes, b, names)),
            Node::Or(a, b) => format!("(| {} {})", go(nodes, a, names), go(nodes, b, names)),
            Node::Implies(a, b) => {
                format!("(-> {} {})", go(nodes, a, names), go(nodes, b, names))
            }
            Node::Eventually(i, a) => format!("(F{} {})", iv(i), go(nodes, a, names)),
            Node::Always(i, a) => format!("(G{} {})", iv(i), go(nodes, a, names)),
            Node::Until(i, a, b) => format!(
                "(U{} {} {})",
                iv(i),
                go(nodes, a, names),
                go(nodes, b, names)
            ),
        }
    }
    go(f.nodes(), f.root().unwrap(), names)
}

fn sx(text: &str) -> String {
    let mut names = SignalNames::in_order();
    let f = parse_host(text, &mut names).unwrap_or_else(|e| panic!("{text:?}: {e}"));
    sexp(&f, &names)
}

fn err(text: &str) -> SpecError {
    let mut names = SignalNames::in_order();
    match parse_host(text, &mut names) {
        Ok(f) => panic!("{text:?} parsed: {}", print(&f, names.names())),
        Err(e) => e,
    }
}

fn err_fixed(text: &str, cols: &[&str]) -> SpecError {
    let mut names = SignalNames::fixed(cols.iter().copied());
    parse_host(text, &mut names).expect_err(text)
}

#[test]
fn precedence_from_tightest_unary_until_and_or_implies() {
    let cases = [
        ("a<1 & b<2 | c<3", "(| (& (< a 1) (< b 2)) (< c 3))"),
        ("a<1 | b<2 & c<3", "(| (< a 1) (& (< b 2) (< c 3)))"),
        ("a<1 U b<2 & c<3", "(& (U (< a 1) (< b 2)) (< c 3))"),
        ("a<1 & b<2 U c<3", "(& (< a 1) (U (< b 2) (< c 3)))"),
        ("!a<1 U b<2", "(U (! (< a 1)) (< b 2))"),
        ("F a<1 U G b<2", "(U (F (< a 1)) (G (< b 2)))"),
        ("F G[0,8] a<1", "(F (G[0,8] (< a 1)))"),
        ("!F[1,2] a<1 & b<2", "(& (! (F[1,2] (< a 1))) (< b 2))"),
        ("a<1 -> b<2 | c<3", "(-> (< a 1) (| (< b 2) (< c 3)))"),
        ("a<1 | b<2 -> c<3", "(-> (| (< a 1) (< b 2)) (< c 3))"),
        (
            "a<1 -> b<2 | c<3 & d<4 U e<5",
            "(-> (< a 1) (| (< b 2) (& (< c 3) (U (< d 4) (< e 5)))))",
        ),
        ("!!a<1", "(! (! (< a 1)))"),
        ("F (a<1 & b<2)", "(F (& (< a 1) (< b 2)))"),
    ];
    for (text, want) in cases {
        assert_eq!(sx(text), want, "{text}");
    }
}

#[test]
fn associativity() {
    assert_eq!(sx("a<1 & b<2 & c<3"), "(& (& (< a 1) (< b 2)) (< c 3))");
    assert_eq!(sx("a<1 | b<2 | c<3"), "(| (| (< a 1) (< b 2)) (< c 3))");
    assert_eq!(sx("a<1 U b<2 U c<3"), "(U (U (< a 1) (< b 2)) (< c 3))");
    assert_eq!(sx("a<1 -> b<2 -> c<3"), "(-> (< a 1) (-> (< b 2) (< c 3)))");
    assert_eq!(
        sx("(a<1 -> b<2) -> c<3"),
        "(-> (-> (< a 1) (< b 2)) (< c 3))"
    );
    assert_eq!(sx("a<1 & (b<2 & c<3)"), "(& (< a 1) (& (< b 2) (< c 3)))");
}

#[test]
fn comparisons_numbers_and_intervals() {
    assert_eq!(
        sx("a < 2 & b <= -1.5 & c > 1e-3 & d >= .5"),
        "(& (& (& (< a 2) (<= b -1.5)) (> c 0.001)) (>= d 0.5))"
    );
    assert_eq!(
        sx("a<+3 | a>-.25 | a<1E+2"),
        "(| (| (< a 3) (> a -0.25)) (< a 100))"
    );
    assert_eq!(sx("a<1->b<2"), "(-> (< a 1) (< b 2))");
    assert_eq!(sx("a<1e-3->b<-2"), "(-> (< a 0.001) (< b -2))");
    assert_eq!(sx("a<1 U[2,inf] b<2"), "(U[2,inf] (< a 1) (< b 2))");
    assert_eq!(sx("a<1U[2,inf]b<2"), "(U[2,inf] (< a 1) (< b 2))");
    assert_eq!(sx("a<1U b<2"), "(U (< a 1) (< b 2))");
    assert_eq!(sx("G [ 3 , 7 ] a<1"), "(G[3,7] (< a 1))");
    // `[0,inf]` is the omitted interval.
    assert_eq!(sx("F[0,inf] a<1"), sx("F a<1"));
    assert_eq!(sx("a<1 U[0,inf] b<2"), "(U (< a 1) (< b 2))");
    assert_eq!(sx("F[4,4] a<1"), "(F[4,4] (< a 1))");
}

#[test]
fn keywords_are_only_lone_f_g_u() {
    assert_eq!(
        sx("F1 < 2 & Gx > 0 | U_ < 1"),
        "(| (& (< F1 2) (> Gx 0)) (< U_ 1))"
    );
    // `inf` is a name outside intervals.
    assert_eq!(sx("F[0,inf] inf < 2"), "(F (< inf 2))");
    let e = err("a<1 & U<2");
    assert_eq!(
        e.kind,
        SpecErrorKind::Expected {
            expected: "a formula".into(),
            found: Found::Token("U".into())
        }
    );
}

#[test]
fn signals_get_indices_in_order_of_first_appearance() {
    let mut names = SignalNames::in_order();
    let f = parse_host("b<1 & a<1 & b<2", &mut names).unwrap();
    assert_eq!(names.names(), ["b", "a"]);
    let sig: Vec<u16> = f
        .nodes()
        .iter()
        .filter_map(|n| match n {
            Node::Pred { signal, .. } => Some(*signal),
            _ => None,
        })
        .collect();
    assert_eq!(sig, [0, 1, 0]);
    // A fixed list maps names to its own indices.
    let mut names = SignalNames::fixed(["x", "a", "b"]);
    let f = parse_host("b<1 & a<1", &mut names).unwrap();
    assert_eq!(
        f.nodes()[0],
        Node::Pred {
            signal: 2,
            cmp: Cmp::Lt,
            c: 1.0
        }
    );
}

#[test]
fn comments_whitespace_and_line_breaks() {
    let text = "# the coverage task\n  a = x < 1   # first\n\tb = y > 2;\n\n (a &\n b) # done\n";
    assert_eq!(sx(text), "(& (< x 1) (> y 2))");
    // An expression may continue on the next line when the line ends in an operator or the
    // next starts with one.
    assert_eq!(sx("a = x < 1\n  & y < 2\na"), "(& (< x 1) (< y 2))");
}

#[test]
fn definitions_expand_inline_each_use_copying_the_subtree() {
    let mut names = SignalNames::in_order();
    let f = parse_host("p = x < 1; q = p & y > 0; q | !q", &mut names).unwrap();
    assert_eq!(
        sexp(&f, &names),
        "(| (& (< x 1) (> y 0)) (! (& (< x 1) (> y 0))))"
    );
    assert_eq!(f.len(), 8);
    assert!(f.check().is_ok());
    // Trailing `;` after the formula is fine.
    assert_eq!(sx("p = x<1; F p;"), "(F (< x 1))");
}

#[test]
fn the_papers_spec() {
    let with_defs = "cov = d_cov < 0 & V < 2; goal = d_goal < 0 & V < 0.5; obs = d_obs < 0; \
                     ((F G[0,8] cov) U (F G goal)) & G !obs";
    let inline = "((F G[0,8] (d_cov < 0 & V < 2)) U (F G (d_goal < 0 & V < 0.5))) & G !(d_obs < 0)";
    let mut n1 = SignalNames::in_order();
    let f1 = parse_host(with_defs, &mut n1).unwrap();
    let mut n2 = SignalNames::in_order();
    let f2 = parse_host(inline, &mut n2).unwrap();
    assert_eq!(f1, f2);
    assert_eq!(n1.names(), ["d_cov", "V", "d_goal", "d_obs"]);

    // Built by hand, bottom-up, left operand first.
    let mut g = Formula::<HOST_CAP>::new();
    let dc = g.pred(0, Cmp::Lt, 0.0).unwrap();
    let v2 = g.pred(1, Cmp::Lt, 2.0).unwrap();
    let cov = g.and(dc, v2).unwrap();
    let gc = g.always(Interval::bounded(0, 8).unwrap(), cov).unwrap();
    let fgc = g.eventually(Interval::ALL, gc).unwrap();
    let dg = g.pred(2, Cmp::Lt, 0.0).unwrap();
    let v05 = g.pred(1, Cmp::Lt, 0.5).unwrap();
    let goal = g.and(dg, v05).unwrap();
    let gg = g.always(Interval::ALL, goal).unwrap();
    let fgg = g.eventually(Interval::ALL, gg).unwrap();
    let u = g.until(Interval::ALL, fgc, fgg).unwrap();
    let obs = g.pred(3, Cmp::Lt, 0.0).unwrap();
    let nobs = g.not(obs).unwrap();
    let gobs = g.always(Interval::ALL, nobs).unwrap();
    g.and(u, gobs).unwrap();
    assert_eq!(f1, g);
    assert_eq!(f1.depth(), 6);
    assert_eq!(f1.horizon(), None);

    let canon = print(&f1, n1.names());
    assert_eq!(
        canon,
        "F G[0,8] (d_cov < 0 & V < 2) U F G (d_goal < 0 & V < 0.5) & G !(d_obs < 0)"
    );
    let mut n3 = SignalNames::in_order();
    assert_eq!(parse_host(&canon, &mut n3).unwrap(), f1);
}

/// Checks an error's line, column and full message.
fn check(e: &SpecError, line: usize, col: usize, msg: &str) {
    assert_eq!((e.line, e.col), (line, col), "{e}");
    assert_eq!(e.to_string(), format!("spec:{line}:{col}: {msg}"));
}

#[test]
fn error_missing_comparison_names_the_signal() {
    let e = err("F[0,8] (d_cov & V < 2)");
    check(
        &e,
        1,
        15,
        "expected a comparison (<, <=, >, >=) after signal `d_cov`, found `&`",
    );
    assert_eq!(e.pos, 14);
}

#[test]
fn error_unexpected_end() {
    for (text, col, msg) in [
        ("", 1, "expected a formula, found end of spec"),
        (
            "  # only a comment",
            19,
            "expected a formula, found end of spec",
        ),
        ("x < 1 &", 8, "expected a formula, found end of spec"),
        ("x <", 4, "expected a number after `<`, found end of spec"),
        ("F[0,8]", 7, "expected a formula, found end of spec"),
        ("!", 2, "expected a formula, found end of spec"),
        (
            "a = x < 1;",
            11,
            "expected the formula after the definitions, found end of spec",
        ),
    ] {
        let e = err(text);
        assert!(
            matches!(
                &e.kind,
                SpecErrorKind::Expected {
                    found: Found::End,
                    ..
                }
            ),
            "{text:?}: {e}"
        );
        check(&e, 1, col, msg);
    }
}

#[test]
fn error_bad_number() {
    for (text, col, num) in [
        ("x < 1.2.3", 5, "1.2.3"),
        ("x < 1e99", 5, "1e99"),
        ("x < 2x", 5, "2x"),
        ("x < -", 5, "-"),
        ("x < .", 5, "."),
        ("x < 1e", 5, "1e"),
        ("x < 1Ux", 5, "1Ux"),
    ] {
        let e = err(text);
        if num == "-" {
            check(&e, 1, col, "unexpected character `-`");
            continue;
        }
        assert_eq!(
            e.kind,
            SpecErrorKind::BadNumber { text: num.into() },
            "{text}"
        );
        check(
            &e,
            1,
            col,
            &format!("bad number `{num}` (expected a finite f32 like 2, -1.5, 1e-3, .5)"),
        );
    }
    let e = err("x < y");
    check(&e, 1, 5, "expected a number after `<`, found `y`");
}

#[test]
fn error_bad_interval() {
    for (text, col, reason) in [
        ("F[5,2] x<1", 2, "[5,2] ends before it starts"),
        (
            "F[1.5,2] x<1",
            3,
            "the start `1.5` is not a whole number of samples",
        ),
        (
            "G[0,2.5] x<1",
            5,
            "the end `2.5` is not a whole number of samples",
        ),
        (
            "F[-1,2] x<1",
            3,
            "the start `-1` is not a whole number of samples",
        ),
        ("F[0 8] x<1", 5, "expected `,` after the start, found `8`"),
        (
            "F[0,8 x<1",
            7,
            "expected `]` to close the `[` at 1:2, found `x`",
        ),
        (
            "F[0,8",
            6,
            "expected `]` to close the `[` at 1:2, found end of spec",
        ),
        (
            "F[inf,2] x<1",
            3,
            "expected a whole number of samples for the start, found `inf`",
        ),
        (
            "x<1 U[0,] x<1",
            9,
            "expected a whole number of samples or `inf` for the end, found `]`",
        ),
        (
            "F[0,99999999999] x<1",
            5,
            "the end `99999999999` is too large",
        ),
    ] {
        let e = err(text);
        assert!(
            matches!(e.kind, SpecErrorKind::BadInterval { .. }),
            "{text}: {e}"
        );
        check(&e, 1, col, &format!("bad interval: {reason}"));
    }
}

#[test]
fn error_unknown_signal_lists_the_available_ones() {
    let e = err_fixed("x < 1 & q > 2", &["x", "y", "V"]);
    assert_eq!(
        e.kind,
        SpecErrorKind::UnknownSignal {
            name: "q".into(),
            available: vec!["x".into(), "y".into(), "V".into()]
        }
    );
    check(&e, 1, 9, "unknown signal `q`; available: x, y, V");
}

#[test]
fn error_unbalanced_parentheses() {
    check(
        &err("(x < 1 & (y < 2)"),
        1,
        17,
        "expected `)` to close the `(` at 1:1, found end of spec",
    );
    check(&err("x < 1)"), 1, 6, "unmatched `)`");
    check(&err("a = (x < 1)); a"), 1, 12, "unmatched `)`");
    check(&err("()"), 1, 2, "expected a formula, found `)`");
}

#[test]
fn error_trailing_input() {
    let msg = "expected an operator or the end of spec (only definitions `name = ...` may come \
               before the formula), found `y`";
    check(&err("x < 1 y < 2"), 1, 7, msg);
    check(&err("x < 1; y < 2"), 1, 8, msg);
    check(&err("x < 1\ny < 2"), 2, 1, msg);
    check(
        &err("a = x<1 b"),
        1,
        9,
        "expected an operator, `;` or a line break after the definition of `a`, found `b`",
    );
}

#[test]
fn error_redefinition_and_misused_names() {
    let e = err("a = x<1\nb = y<1\n  a = y<2; a");
    assert_eq!(
        e.kind,
        SpecErrorKind::Redefinition {
            name: "a".into(),
            first_line: 1,
            first_col: 1
        }
    );
    check(&e, 3, 3, "`a` is already defined (at 1:1)");
    check(
        &err("F = x<1; F"),
        1,
        1,
        "`F` is a keyword (F, G, U, eventually, always, until, implies) and cannot be defined",
    );
    check(
        &err("a = x<1; a < 2"),
        1,
        10,
        "`a` is a defined formula, not a signal; it cannot be compared",
    );
    check(
        &err("a = x<1 & a; a"),
        1,
        11,
        "`a` is used in its own definition",
    );
}

#[test]
fn error_unexpected_character_column_counts_characters() {
    check(&err("x < 1 $ y"), 1, 7, "unexpected character `$`");
    check(&err("x < 1 &\n é < 2"), 2, 2, "unexpected character `é`");
    let e = err("x<1 & ü");
    // Byte offset 6 on line 1, column 7 (`ü` is two bytes).
    assert_eq!((e.pos, e.line, e.col), (6, 1, 7));
    let e = err("x<1 # ü\n & ü");
    assert_eq!((e.pos, e.line, e.col), (12, 2, 4));
}

#[test]
fn error_position_on_later_lines() {
    check(
        &err("a = x < 1\nb = y <\n  a & b"),
        3,
        3,
        "expected a number after `<`, found `a`",
    );
}

#[test]
fn error_capacity_exceeded() {
    let mut names = SignalNames::in_order();
    assert!(parse::<5>("a<1 & b<2 & c<3", &mut names).is_ok());
    let e = parse::<4>("a<1 & b<2 & c<3", &mut names).unwrap_err();
    assert_eq!(e.kind, SpecErrorKind::CapacityExceeded { cap: 4 });
    check(&e, 1, 11, "formula needs more than 4 nodes (the capacity)");

    // Definitions that double in size: a7 has 255 nodes, a8 would have 511.
    let mut text = String::from("a0 = x < 1\n");
    for i in 1..=7 {
        text.push_str(&format!("a{i} = a{} & a{}\n", i - 1, i - 1));
    }
    let mut names = SignalNames::in_order();
    assert_eq!(
        parse_host(&format!("{text}a7"), &mut names).unwrap().len(),
        255
    );
    // One more node in the formula itself...
    let e = err(&format!("{text}a7 & y < 1"));
    check(&e, 9, 4, "formula needs more than 256 nodes (the capacity)");
    // ...or a definition too large to ever use.
    let e = err(&format!("{text}a8 = a7 & a7\na7"));
    check(&e, 9, 9, "formula needs more than 256 nodes (the capacity)");
}

#[test]
fn error_nesting_too_deep_is_an_error_not_a_crash() {
    let deep = format!("{}x < 1{}", "(".repeat(100_000), ")".repeat(100_000));
    let e = err(&deep);
    assert_eq!(e.kind, SpecErrorKind::TooDeep { limit: NEST_LIMIT });
    let e = err(&format!("{}x < 1", "!".repeat(100_000)));
    assert!(
        matches!(
            e.kind,
            SpecErrorKind::TooDeep { .. } | SpecErrorKind::CapacityExceeded { .. }
        ),
        "{e}"
    );
    // Long flat chains are fine (no recursion per operand).
    let chain = vec!["x < 1"; 128].join(" -> ");
    assert_eq!(sx(&chain).matches("->").count(), 127);
}

#[test]
fn word_keywords_read_as_their_symbols() {
    for (words, symbols) in [
        ("eventually[0,5] x < 1", "F[0,5] x < 1"),
        ("always x > 0", "G x > 0"),
        ("x < 1 until[2,4] y > 0", "x < 1 U[2,4] y > 0"),
        ("x < 1 until y > 0", "x < 1 U y > 0"),
        (
            "x < 1 implies y > 0 implies z < 2",
            "x < 1 -> y > 0 -> z < 2",
        ),
        (
            "always[0,10] (V < 2) & eventually d_goal < 0",
            "G[0,10] (V < 2) & F d_goal < 0",
        ),
        (
            "!eventually always[0,8] a < 0 until b > 1 | c < 0 implies d > 0",
            "!F G[0,8] a < 0 U b > 1 | c < 0 -> d > 0",
        ),
        (
            "cov = d_cov < 0 & V < 2\ngoal = d_goal < 0 & V < 0.5\n\
             ((eventually always[0,8] cov) until (eventually always goal)) & always !(d_obs < 0)",
            "((F G[0,8] (d_cov < 0 & V < 2)) U (F G (d_goal < 0 & V < 0.5))) & G !(d_obs < 0)",
        ),
    ] {
        assert_eq!(sx(words), sx(symbols), "{words}");
    }
    // Only whole words are keywords.
    assert_eq!(
        sx("always_on < 1 & untilx > 0 | implies2 < 3"),
        "(| (& (< always_on 1) (> untilx 0)) (< implies2 3))"
    );
    let e = err("a<1 & until<2");
    assert_eq!(
        e.kind,
        SpecErrorKind::Expected {
            expected: "a formula".into(),
            found: Found::Token("until".into())
        }
    );
    check(
        &err("always = x<1; always"),
        1,
        1,
        "`always` is a keyword (F, G, U, eventually, always, until, implies) and cannot be defined",
    );
}
