//! Recursive-descent parser: spec text → definitions → one [`Formula`] in postfix order.
//!
//! Grammar (tightest first: unary `!` `F` `G`, then `U`, `&`, `|`, `->`; the user-facing
//! reference is `docs/spec.md`):
//! ```text
//! spec    := (name '=' implies (';' | line break))* implies ';'*
//! implies := or (IMPLIES implies)?         right-associative
//! or      := and ('|' and)*                left-associative
//! and     := until ('&' until)*            left-associative
//! until   := unary (UNTIL interval? unary)*  left-associative
//! unary   := '!' unary | (EVENTUALLY | ALWAYS) interval? unary | primary
//! primary := '(' implies ')' | name OP number | defined-name
//! interval:= '[' int ',' (int | 'inf') ']'
//! IMPLIES := '->' | 'implies'        UNTIL  := 'U' | 'until'
//! EVENTUALLY := 'F' | 'eventually'   ALWAYS := 'G' | 'always'
//! ```
//! Definitions are parsed into a small tree and expanded inline where they are used, so every
//! use copies the subtree (the formula is a tree, not a DAG).

use super::error::{Found, SpecError, SpecErrorKind};
use super::lex::{Tok, Token, lex};
use super::names::{ResolveError, SignalNames};
use tfstl::stl::{Cmp, Formula, FormulaError, Interval, Node, NodeId};

/// How deeply parentheses and unary operators may nest (bounds the parser's recursion).
pub const NEST_LIMIT: usize = 256;

#[derive(Clone, Copy)]
enum Bin {
    And,
    Or,
    Implies,
}

enum Kind {
    Pred { signal: u16, cmp: Cmp, c: f32 },
    Not(Box<Expr>),
    Bin(Bin, Box<Expr>, Box<Expr>),
    Eventually(Interval, Box<Expr>),
    Always(Interval, Box<Expr>),
    Until(Interval, Box<Expr>, Box<Expr>),
    Use(usize),
}

/// A parsed (sub)formula; `size` is its node count with definitions expanded.
struct Expr {
    kind: Kind,
    size: usize,
}

struct Def {
    name: String,
    pos: usize,
    body: Expr,
}

/// Parses spec text into a formula of capacity `CAP`, resolving signal names with `names`.
///
/// ```
/// use tfstl_tools::spec::{SignalNames, parse};
/// let mut names = SignalNames::in_order();
/// let f = parse::<16>("slow = V < 2; F[0,8] slow & G d > 0", &mut names)?;
/// assert_eq!(f.len(), 5);
/// assert_eq!(names.names(), ["V", "d"]);
/// # Ok::<(), tfstl_tools::spec::SpecError>(())
/// ```
pub fn parse<const CAP: usize>(
    src: &str,
    names: &mut SignalNames,
) -> Result<Formula<CAP>, SpecError> {
    let toks = lex(src)?;
    let mut p = Parser {
        src,
        toks,
        i: 0,
        names,
        defs: Vec::new(),
        defining: None,
        nest: 0,
        cap: CAP,
    };
    let start = p.pos();
    let e = p.spec()?;
    let mut f = Formula::new();
    emit(&e, &p.defs, &mut f).map_err(|fe| {
        let kind = match fe {
            FormulaError::CapacityExceeded => SpecErrorKind::CapacityExceeded { cap: CAP },
            other => SpecErrorKind::Formula(other),
        };
        SpecError::at(src, start, kind)
    })?;
    Ok(f)
}

/// Appends `e` to `f` in postfix order (left operand first).
fn emit<const CAP: usize>(
    e: &Expr,
    defs: &[Def],
    f: &mut Formula<CAP>,
) -> Result<NodeId, FormulaError> {
    let node = match &e.kind {
        &Kind::Pred { signal, cmp, c } => Node::Pred { signal, cmp, c },
        Kind::Not(a) => Node::Not(emit(a, defs, f)?),
        Kind::Bin(op, a, b) => {
            let (a, b) = (emit(a, defs, f)?, emit(b, defs, f)?);
            match op {
                Bin::And => Node::And(a, b),
                Bin::Or => Node::Or(a, b),
                Bin::Implies => Node::Implies(a, b),
            }
        }
        Kind::Eventually(i, a) => Node::Eventually(*i, emit(a, defs, f)?),
        Kind::Always(i, a) => Node::Always(*i, emit(a, defs, f)?),
        Kind::Until(i, a, b) => {
            let (a, b) = (emit(a, defs, f)?, emit(b, defs, f)?);
            Node::Until(*i, a, b)
        }
        Kind::Use(d) => return emit(&defs[*d].body, defs, f),
    };
    f.push(node)
}

struct Parser<'s, 'n> {
    src: &'s str,
    toks: Vec<Token>,
    i: usize,
    names: &'n mut SignalNames,
    defs: Vec<Def>,
    defining: Option<String>,
    nest: usize,
    cap: usize,
}

/// The operator keywords: the symbols `F`, `G`, `U` and the words other STL tools use for
/// them and for `->`.
fn is_keyword(s: &str) -> bool {
    matches!(
        s,
        "F" | "G" | "U" | "eventually" | "always" | "until" | "implies"
    )
}

impl Parser<'_, '_> {
    fn peek(&self) -> Option<Token> {
        self.toks.get(self.i).copied()
    }

    fn peek_tok(&self) -> Option<Tok> {
        self.peek().map(|t| t.tok)
    }

    fn peek_at(&self, k: usize) -> Option<Token> {
        self.toks.get(self.i + k).copied()
    }

    fn text(&self, t: Token) -> &str {
        t.text(self.src)
    }

    /// Byte position of the current token (the end of the text when none is left).
    fn pos(&self) -> usize {
        self.peek().map_or(self.src.len(), |t| t.start)
    }

    fn found(&self) -> Found {
        match self.peek() {
            None => Found::End,
            Some(t) => Found::Token(self.text(t).to_owned()),
        }
    }

    fn err(&self, pos: usize, kind: SpecErrorKind) -> SpecError {
        SpecError::at(self.src, pos, kind)
    }

    /// "expected WHAT, found <current token>" at the current token.
    fn expected(&self, what: impl Into<String>) -> SpecError {
        self.err(
            self.pos(),
            SpecErrorKind::Expected {
                expected: what.into(),
                found: self.found(),
            },
        )
    }

    fn at_keyword(&self, k: &str) -> bool {
        matches!(self.peek(), Some(t) if t.tok == Tok::Ident && self.text(t) == k)
    }

    /// At `->` or the keyword `implies`.
    fn at_implies(&self) -> bool {
        self.peek_tok() == Some(Tok::Arrow) || self.at_keyword("implies")
    }

    fn line_col(&self, pos: usize) -> String {
        let (l, c) = super::error::line_col(self.src, pos);
        format!("{l}:{c}")
    }

    /// Builds a node after checking the expanded size against the capacity.
    fn mk(&self, pos: usize, kind: Kind, kids: usize) -> Result<Expr, SpecError> {
        let size = kids.saturating_add(1);
        if size > self.cap {
            return Err(self.err(pos, SpecErrorKind::CapacityExceeded { cap: self.cap }));
        }
        Ok(Expr { kind, size })
    }

    /// Runs `f` one nesting level deeper.
    fn nested(
        &mut self,
        pos: usize,
        f: impl FnOnce(&mut Self) -> Result<Expr, SpecError>,
    ) -> Result<Expr, SpecError> {
        if self.nest >= NEST_LIMIT {
            return Err(self.err(pos, SpecErrorKind::TooDeep { limit: NEST_LIMIT }));
        }
        self.nest += 1;
        let r = f(self);
        self.nest -= 1;
        r
    }

    /// Definitions, then the final formula.
    fn spec(&mut self) -> Result<Expr, SpecError> {
        loop {
            while self.peek_tok() == Some(Tok::Semi) {
                self.i += 1;
            }
            let (Some(name), Some(eq)) = (self.peek(), self.peek_at(1)) else {
                break;
            };
            if name.tok != Tok::Ident || eq.tok != Tok::Assign {
                break;
            }
            self.definition(name)?;
        }
        if self.peek().is_none() {
            let what = if self.defs.is_empty() {
                "a formula"
            } else {
                "the formula after the definitions"
            };
            return Err(self.expected(what));
        }
        let e = self.implies()?;
        while self.peek_tok() == Some(Tok::Semi) {
            self.i += 1;
        }
        match self.peek_tok() {
            None => Ok(e),
            Some(Tok::RParen) => Err(self.err(self.pos(), SpecErrorKind::UnmatchedClose)),
            Some(_) => Err(self.expected(
                "an operator or the end of spec (only definitions `name = ...` may come before \
                 the formula)",
            )),
        }
    }

    fn definition(&mut self, name_tok: Token) -> Result<(), SpecError> {
        let name = self.text(name_tok).to_owned();
        if is_keyword(&name) {
            return Err(self.err(name_tok.start, SpecErrorKind::KeywordAsName { name }));
        }
        if let Some(d) = self.defs.iter().find(|d| d.name == name) {
            let (first_line, first_col) = super::error::line_col(self.src, d.pos);
            return Err(self.err(
                name_tok.start,
                SpecErrorKind::Redefinition {
                    name,
                    first_line,
                    first_col,
                },
            ));
        }
        self.i += 2;
        self.defining = Some(name.clone());
        let body = self.implies()?;
        self.defining = None;
        match self.peek() {
            Some(t) if t.tok == Tok::Semi => self.i += 1,
            Some(t) if t.tok == Tok::RParen => {
                return Err(self.err(t.start, SpecErrorKind::UnmatchedClose));
            }
            Some(t) if !t.line_start => {
                return Err(self.expected(format!(
                    "an operator, `;` or a line break after the definition of `{name}`"
                )));
            }
            _ => {}
        }
        self.defs.push(Def {
            name,
            pos: name_tok.start,
            body,
        });
        Ok(())
    }

    fn implies(&mut self) -> Result<Expr, SpecError> {
        let mut operands = vec![self.or()?];
        let mut arrows = Vec::new();
        while self.at_implies() {
            arrows.push(self.pos());
            self.i += 1;
            operands.push(self.or()?);
        }
        // Right-associative: fold from the right.
        let mut rhs = operands.pop().expect("at least one operand");
        while let Some(lhs) = operands.pop() {
            let pos = arrows.pop().unwrap_or(0);
            let kids = lhs.size.saturating_add(rhs.size);
            rhs = self.mk(
                pos,
                Kind::Bin(Bin::Implies, Box::new(lhs), Box::new(rhs)),
                kids,
            )?;
        }
        Ok(rhs)
    }

    fn left_assoc(
        &mut self,
        op: Tok,
        bin: Bin,
        next: fn(&mut Self) -> Result<Expr, SpecError>,
    ) -> Result<Expr, SpecError> {
        let mut lhs = next(self)?;
        while self.peek_tok() == Some(op) {
            let pos = self.pos();
            self.i += 1;
            let rhs = next(self)?;
            let kids = lhs.size.saturating_add(rhs.size);
            lhs = self.mk(pos, Kind::Bin(bin, Box::new(lhs), Box::new(rhs)), kids)?;
        }
        Ok(lhs)
    }

    fn or(&mut self) -> Result<Expr, SpecError> {
        self.left_assoc(Tok::Or, Bin::Or, Self::and)
    }

    fn and(&mut self) -> Result<Expr, SpecError> {
        self.left_assoc(Tok::And, Bin::And, Self::until)
    }

    fn until(&mut self) -> Result<Expr, SpecError> {
        let mut lhs = self.unary()?;
        while self.at_keyword("U") || self.at_keyword("until") {
            let pos = self.pos();
            self.i += 1;
            let iv = self.interval()?;
            let rhs = self.unary()?;
            let kids = lhs.size.saturating_add(rhs.size);
            lhs = self.mk(pos, Kind::Until(iv, Box::new(lhs), Box::new(rhs)), kids)?;
        }
        Ok(lhs)
    }

    fn unary(&mut self) -> Result<Expr, SpecError> {
        let pos = self.pos();
        if self.peek_tok() == Some(Tok::Not) {
            self.i += 1;
            let a = self.nested(pos, Self::unary)?;
            let kids = a.size;
            return self.mk(pos, Kind::Not(Box::new(a)), kids);
        }
        let always = self.at_keyword("G") || self.at_keyword("always");
        if always || self.at_keyword("F") || self.at_keyword("eventually") {
            self.i += 1;
            let iv = self.interval()?;
            let a = self.nested(pos, Self::unary)?;
            let kids = a.size;
            let kind = if always {
                Kind::Always(iv, Box::new(a))
            } else {
                Kind::Eventually(iv, Box::new(a))
            };
            return self.mk(pos, kind, kids);
        }
        self.primary()
    }

    fn primary(&mut self) -> Result<Expr, SpecError> {
        let Some(t) = self.peek() else {
            return Err(self.expected("a formula"));
        };
        match t.tok {
            Tok::LParen => {
                self.i += 1;
                let e = self.nested(t.start, Self::implies)?;
                if self.peek_tok() != Some(Tok::RParen) {
                    let open = self.line_col(t.start);
                    return Err(self.expected(format!("`)` to close the `(` at {open}")));
                }
                self.i += 1;
                Ok(e)
            }
            Tok::Ident if !is_keyword(self.text(t)) => self.name(t),
            _ => Err(self.expected("a formula")),
        }
    }

    /// A predicate `name OP number`, or a use of a defined name.
    fn name(&mut self, t: Token) -> Result<Expr, SpecError> {
        let name = self.text(t).to_owned();
        let def = self.defs.iter().position(|d| d.name == name);
        self.i += 1;
        let Some(Tok::Cmp(cmp)) = self.peek_tok() else {
            if let Some(d) = def {
                return Ok(Expr {
                    kind: Kind::Use(d),
                    size: self.defs[d].body.size,
                });
            }
            if self.defining.as_deref() == Some(name.as_str()) {
                return Err(self.err(t.start, SpecErrorKind::SelfReference { name }));
            }
            return Err(self.expected(format!("a comparison (<, <=, >, >=) after signal `{name}`")));
        };
        if def.is_some() {
            return Err(self.err(t.start, SpecErrorKind::DefinitionAsSignal { name }));
        }
        let op = self.text(self.toks[self.i]).to_owned();
        self.i += 1;
        let c = self.threshold(&op)?;
        let signal = match self.names.resolve(&name) {
            Ok(s) => s,
            Err(ResolveError::Unknown) => {
                let available = self.names.names().to_vec();
                return Err(self.err(t.start, SpecErrorKind::UnknownSignal { name, available }));
            }
            Err(ResolveError::TooMany) => {
                return Err(self.err(t.start, SpecErrorKind::TooManySignals));
            }
        };
        self.mk(t.start, Kind::Pred { signal, cmp, c }, 0)
    }

    fn threshold(&mut self, op: &str) -> Result<f32, SpecError> {
        match self.peek() {
            Some(n) if n.tok == Tok::Number => {
                let text = self.text(n);
                match text.parse::<f32>() {
                    Ok(c) if c.is_finite() => {
                        self.i += 1;
                        Ok(c)
                    }
                    _ => Err(self.err(
                        n.start,
                        SpecErrorKind::BadNumber {
                            text: text.to_owned(),
                        },
                    )),
                }
            }
            _ => Err(self.expected(format!("a number after `{op}`"))),
        }
    }

    fn bad_interval(&self, pos: usize, reason: String) -> SpecError {
        self.err(pos, SpecErrorKind::BadInterval { reason })
    }

    /// An optional `[a,b]` / `[a,inf]`; absent means `[0,inf]`.
    fn interval(&mut self) -> Result<Interval, SpecError> {
        if self.peek_tok() != Some(Tok::LBracket) {
            return Ok(Interval::ALL);
        }
        let open = self.pos();
        self.i += 1;
        let a = self.bound("start")?;
        if self.peek_tok() != Some(Tok::Comma) {
            return Err(self.bad_interval(
                self.pos(),
                format!("expected `,` after the start, found {}", self.found()),
            ));
        }
        self.i += 1;
        let b = if self.at_keyword("inf") {
            self.i += 1;
            None
        } else {
            Some(self.bound("end")?)
        };
        if self.peek_tok() != Some(Tok::RBracket) {
            return Err(self.bad_interval(
                self.pos(),
                format!(
                    "expected `]` to close the `[` at {}, found {}",
                    self.line_col(open),
                    self.found()
                ),
            ));
        }
        self.i += 1;
        match b {
            Some(b) if b < a => {
                Err(self.bad_interval(open, format!("[{a},{b}] ends before it starts")))
            }
            Some(b) => Ok(Interval { a, b: Some(b) }),
            None => Ok(Interval::from(a)),
        }
    }

    /// A whole number of samples.
    fn bound(&mut self, which: &str) -> Result<u32, SpecError> {
        let pos = self.pos();
        match self.peek() {
            Some(n) if n.tok == Tok::Number => {
                let text = self.text(n).to_owned();
                if !text.bytes().all(|c| c.is_ascii_digit()) {
                    return Err(self.bad_interval(
                        pos,
                        format!("the {which} `{text}` is not a whole number of samples"),
                    ));
                }
                let v = text.parse::<u32>().map_err(|_| {
                    self.bad_interval(pos, format!("the {which} `{text}` is too large"))
                })?;
                self.i += 1;
                Ok(v)
            }
            _ => {
                let also = if which == "end" { " or `inf`" } else { "" };
                Err(self.bad_interval(
                    pos,
                    format!(
                        "expected a whole number of samples{also} for the {which}, found {}",
                        self.found()
                    ),
                ))
            }
        }
    }
}
