//! The infix text into tokens: names, number literals, operators and punctuation.
//!
//! # Invariants
//!
//! * Token positions are byte offsets into the expression's text (not yet the file's);
//!   the [`Sink`] adds the offset when it records a diagnostic.
//! * A number literal followed by a name character (`2x`, `1e`) is one malformed literal,
//!   never two tokens; `.` before a digit starts a number, otherwise it is a swizzle dot.
//! * Every character that cannot start a token is reported once (a whole UTF-8
//!   character, not a byte) and lexing goes on, so one expression shows all such errors.

use super::Sink;

#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Tok {
    Name,
    /// A number literal; `integer` when it is plain decimal digits.
    Number {
        integer: bool,
    },
    Plus,
    Minus,
    Star,
    LParen,
    RParen,
    Comma,
    Dot,
    Shl,
    Shr,
}

#[derive(Clone, Copy, Debug)]
pub(super) struct Token {
    pub(super) tok: Tok,
    pub(super) start: usize,
    pub(super) end: usize,
}

fn is_name_start(c: u8) -> bool {
    c.is_ascii_alphabetic() || c == b'_'
}

fn is_name_char(c: u8) -> bool {
    c.is_ascii_alphanumeric() || c == b'_'
}

/// Split `src` into tokens, recording every character that cannot start one.
pub(super) fn lex(src: &str, sink: &mut Sink) -> Vec<Token> {
    let bytes = src.as_bytes();
    let at = |i: usize| bytes.get(i).copied().unwrap_or(0);
    let mut tokens = Vec::new();
    let mut i = 0;
    while i < bytes.len() {
        let c = bytes[i];
        let start = i;
        let single = |tok| Some((tok, start + 1));
        let lexed = match c {
            b' ' | b'\t' | b'\n' | b'\r' => {
                i += 1;
                continue;
            }
            b'+' => single(Tok::Plus),
            b'-' => single(Tok::Minus),
            b'*' => single(Tok::Star),
            b'(' => single(Tok::LParen),
            b')' => single(Tok::RParen),
            b',' => single(Tok::Comma),
            b'.' if at(i + 1).is_ascii_digit() => Some(lex_number(bytes, i)),
            b'.' => single(Tok::Dot),
            b'<' if at(i + 1) == b'<' => Some((Tok::Shl, i + 2)),
            b'>' if at(i + 1) == b'>' => Some((Tok::Shr, i + 2)),
            c if c.is_ascii_digit() => Some(lex_number(bytes, i)),
            c if is_name_start(c) => {
                let mut j = i + 1;
                while is_name_char(at(j)) {
                    j += 1;
                }
                Some((Tok::Name, j))
            }
            _ => None,
        };
        match lexed {
            Some((tok, end)) => {
                if matches!(tok, Tok::Number { .. }) && is_name_char(at(end)) {
                    // `2x`, `1e`, `0.5abc`: one malformed literal rather than two tokens.
                    let mut j = end;
                    while is_name_char(at(j)) {
                        j += 1;
                    }
                    sink.error(
                        start,
                        j,
                        format!("malformed number `{}`", &src[start..j]),
                        "not a number",
                    );
                    i = j;
                } else {
                    tokens.push(Token { tok, start, end });
                    i = end;
                }
            }
            None => {
                let ch = src[start..].chars().next().unwrap_or('\u{fffd}');
                let end = start + ch.len_utf8();
                let label = match ch {
                    '<' => "did you mean `<<`?",
                    '>' => "did you mean `>>`?",
                    '/' => "division is not an operation of the machine",
                    _ => "not part of the infix language",
                };
                sink.error(
                    start,
                    end,
                    format!("unexpected character `{}`", ch.escape_debug()),
                    label,
                );
                i = end;
            }
        }
    }
    tokens
}

/// `digits [. digits] [(e|E) [+|-] digits]`, or `. digits ...`; returns the token and
/// where it ends.
fn lex_number(bytes: &[u8], start: usize) -> (Tok, usize) {
    let at = |i: usize| bytes.get(i).copied().unwrap_or(0);
    let digits = |mut i: usize| {
        while at(i).is_ascii_digit() {
            i += 1;
        }
        i
    };
    let mut i = digits(start);
    let mut integer = true;
    if at(i) == b'.' && at(i + 1).is_ascii_digit() {
        integer = false;
        i = digits(i + 1);
    }
    if matches!(at(i), b'e' | b'E') {
        let sign = usize::from(matches!(at(i + 1), b'+' | b'-'));
        if at(i + 1 + sign).is_ascii_digit() {
            integer = false;
            i = digits(i + 1 + sign);
        }
    }
    (Tok::Number { integer }, i)
}

#[cfg(test)]
mod tests {
    use super::*;
    use texshade_vm::Span;

    fn tokens(src: &str) -> Vec<(Tok, &str)> {
        let mut sink = Sink {
            offset: 0,
            errors: Vec::new(),
        };
        let toks = lex(src, &mut sink);
        assert!(sink.errors.is_empty(), "{:?}", sink.errors);
        toks.iter().map(|t| (t.tok, &src[t.start..t.end])).collect()
    }

    const INT: Tok = Tok::Number { integer: true };
    const REAL: Tok = Tok::Number { integer: false };

    #[test]
    fn number_forms() {
        assert_eq!(tokens("12"), vec![(INT, "12")]);
        assert_eq!(tokens("0.5 .25 2e-1 3E+2"), {
            vec![(REAL, "0.5"), (REAL, ".25"), (REAL, "2e-1"), (REAL, "3E+2")]
        });
        // A dot not followed by a digit is a swizzle, not a fraction.
        assert_eq!(
            tokens("1.a"),
            vec![(INT, "1"), (Tok::Dot, "."), (Tok::Name, "a")]
        );
        assert_eq!(
            tokens("0.5.rgba"),
            vec![(REAL, "0.5"), (Tok::Dot, "."), (Tok::Name, "rgba")]
        );
    }

    #[test]
    fn operators_and_names() {
        assert_eq!(
            tokens("E0<<1>>2,t_1(x)-*+"),
            vec![
                (Tok::Name, "E0"),
                (Tok::Shl, "<<"),
                (INT, "1"),
                (Tok::Shr, ">>"),
                (INT, "2"),
                (Tok::Comma, ","),
                (Tok::Name, "t_1"),
                (Tok::LParen, "("),
                (Tok::Name, "x"),
                (Tok::RParen, ")"),
                (Tok::Minus, "-"),
                (Tok::Star, "*"),
                (Tok::Plus, "+"),
            ]
        );
    }

    #[test]
    fn non_ascii_is_one_error_per_character() {
        let mut sink = Sink {
            offset: 5,
            errors: Vec::new(),
        };
        lex("t0 é t1 ∑", &mut sink);
        let spans: Vec<Span> = sink.errors.iter().map(|e| e.span).collect();
        assert_eq!(spans, vec![Span::new(8, 10), Span::new(14, 17)]);
    }
}
