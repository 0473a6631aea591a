//! Tokens of spec text. `#` starts a comment to the end of the line; whitespace separates
//! tokens, and each token records whether a line break precedes it (a definition may end there).

use super::error::{SpecError, SpecErrorKind};
use tfstl::stl::Cmp;

/// What a token is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Tok {
    /// A name (signal, definition, or a keyword such as `F` or `until` — the parser tells them
    /// apart).
    Ident,
    /// A number as written (parsed where its meaning is known: threshold or interval bound).
    Number,
    /// `!`
    Not,
    /// `&`
    And,
    /// `|`
    Or,
    /// `->`
    Arrow,
    /// `(`
    LParen,
    /// `)`
    RParen,
    /// `[`
    LBracket,
    /// `]`
    RBracket,
    /// `,`
    Comma,
    /// `=`
    Assign,
    /// `;`
    Semi,
    /// `<`, `<=`, `>`, `>=`
    Cmp(Cmp),
}

/// A token with its byte span in the text.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Token {
    pub tok: Tok,
    pub start: usize,
    pub end: usize,
    /// A line break (or the start of the text) comes between this token and the previous one.
    pub line_start: bool,
}

impl Token {
    /// The token's text.
    pub fn text<'a>(&self, src: &'a str) -> &'a str {
        &src[self.start..self.end]
    }
}

fn is_ident_start(c: u8) -> bool {
    c.is_ascii_alphabetic() || c == b'_'
}

fn is_ident_char(c: u8) -> bool {
    c.is_ascii_alphanumeric() || c == b'_'
}

/// Splits `src` into tokens.
pub(crate) fn lex(src: &str) -> Result<Vec<Token>, SpecError> {
    let b = src.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    let mut line_start = true;
    while i < b.len() {
        let c = b[i];
        if c == b'\n' {
            line_start = true;
            i += 1;
            continue;
        }
        if c.is_ascii_whitespace() {
            i += 1;
            continue;
        }
        if c == b'#' {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
            continue;
        }
        let start = i;
        let next = b.get(i + 1).copied();
        let number_start = |n: Option<u8>| matches!(n, Some(d) if d.is_ascii_digit() || d == b'.');
        let (tok, len) = match c {
            b'!' => (Tok::Not, 1),
            b'&' => (Tok::And, 1),
            b'|' => (Tok::Or, 1),
            b'(' => (Tok::LParen, 1),
            b')' => (Tok::RParen, 1),
            b'[' => (Tok::LBracket, 1),
            b']' => (Tok::RBracket, 1),
            b',' => (Tok::Comma, 1),
            b'=' => (Tok::Assign, 1),
            b';' => (Tok::Semi, 1),
            b'<' if next == Some(b'=') => (Tok::Cmp(Cmp::Le), 2),
            b'<' => (Tok::Cmp(Cmp::Lt), 1),
            b'>' if next == Some(b'=') => (Tok::Cmp(Cmp::Ge), 2),
            b'>' => (Tok::Cmp(Cmp::Gt), 1),
            b'-' if next == Some(b'>') => (Tok::Arrow, 2),
            b'-' | b'+' if number_start(next) => (Tok::Number, number_len(b, i)),
            b'0'..=b'9' | b'.' => (Tok::Number, number_len(b, i)),
            _ if is_ident_start(c) => {
                let mut j = i + 1;
                while j < b.len() && is_ident_char(b[j]) {
                    j += 1;
                }
                (Tok::Ident, j - i)
            }
            _ => {
                let ch = src[i..].chars().next().unwrap_or('\u{fffd}');
                return Err(SpecError::at(src, i, SpecErrorKind::UnexpectedChar(ch)));
            }
        };
        i += len;
        out.push(Token {
            tok,
            start,
            end: i,
            line_start,
        });
        line_start = false;
    }
    Ok(out)
}

/// Length of the number starting at `i`: an optional sign, then the longest run of digits,
/// letters, `_` and `.`, with a sign allowed right after an exponent `e`/`E`. Taking the whole
/// run (not just the valid prefix) makes `1.2.3` or `2x` one bad number rather than two tokens;
/// only a lone `U` (the until keyword) ends a number early.
fn number_len(b: &[u8], i: usize) -> usize {
    let mut j = i;
    if matches!(b[j], b'-' | b'+') {
        j += 1;
    }
    while j < b.len() {
        let c = b[j];
        let exp_sign = matches!(c, b'-' | b'+') && matches!(b[j - 1], b'e' | b'E');
        // A lone `U` right after a number is the until keyword: `x<1U[0,5]y<2`.
        let until = c == b'U' && !b.get(j + 1).copied().is_some_and(is_ident_char);
        if until {
            break;
        }
        if is_ident_char(c) || c == b'.' || exp_sign {
            j += 1;
        } else {
            break;
        }
    }
    j - i
}
