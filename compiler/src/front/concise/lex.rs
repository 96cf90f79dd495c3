//! Lines of the concise form into tokens: words, and strings in double quotes.
//!
//! # Invariants
//!
//! * A token never spans lines: a string must close on the line it opens.
//! * Every span is a byte range of the whole file (the line's offset `base` added), and a
//!   string token's span covers its quotes while its `text` is the inside.
//! * `#` outside a string ends the line.

use texshade_vm::Span;

use crate::front::diag::Diagnostic;

/// One token of a line: a word, or a string whose `text` is the inside of the quotes.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Arg<'a> {
    pub text: &'a str,
    pub span: Span,
    pub quoted: bool,
}

/// Split one line (starting at byte `base` of the file) into tokens, stopping at `#`.
pub(super) fn tokenize(line: &str, base: usize) -> Result<Vec<Arg<'_>>, Diagnostic> {
    let mut toks = Vec::new();
    let mut rest = line.char_indices().peekable();
    while let Some(&(i, c)) = rest.peek() {
        if c.is_whitespace() {
            rest.next();
        } else if c == '#' {
            break;
        } else if c == '"' {
            let Some(len) = line[i + 1..].find('"') else {
                let end = line.trim_end().len().max(i + 1);
                return Err(Diagnostic::new(
                    Span::new(base + i, base + end),
                    "unterminated string: the closing `\"` must be on the same line",
                    "string starts here",
                ));
            };
            let end = i + 1 + len;
            toks.push(Arg {
                text: &line[i + 1..end],
                span: Span::new(base + i, base + end + 1),
                quoted: true,
            });
            while rest.peek().is_some_and(|&(j, _)| j <= end) {
                rest.next();
            }
        } else {
            let mut end = line.len();
            while let Some(&(j, d)) = rest.peek() {
                if d.is_whitespace() || d == '#' || d == '"' {
                    end = j;
                    break;
                }
                rest.next();
            }
            toks.push(Arg {
                text: &line[i..end],
                span: Span::new(base + i, base + end),
                quoted: false,
            });
        }
    }
    Ok(toks)
}

/// A name of a stage, texture or param: an ASCII identifier or an unsigned integer (the
/// paper names shaders and texture objects by number).
pub(super) fn is_name(s: &str) -> bool {
    let mut chars = s.chars();
    match chars.next() {
        Some(c) if c.is_ascii_alphabetic() || c == '_' => {
            chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
        }
        Some(c) if c.is_ascii_digit() => chars.all(|c| c.is_ascii_digit()),
        _ => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tokens_and_strings() {
        let toks = tokenize("  expr \"a # b\" # c", 10).unwrap();
        assert_eq!(toks.len(), 2);
        assert_eq!(toks[1].text, "a # b");
        assert!(toks[1].quoted);
        assert_eq!(toks[1].span, Span::new(17, 24));
        assert!(tokenize("expr \"abc", 0).is_err());
    }
}
