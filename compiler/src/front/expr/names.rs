//! Primaries that start with a name: `color`, `E0` (a light), `t0` (a coordinate set),
//! a function call `dot3(a, b)`, or a texture lookup `a(0)` for any other name.
//!
//! # Invariants
//!
//! * A call of a known function always makes an `Op` node, whatever its argument count
//!   (a wrong count is reported), so the arena stays well formed after the error.
//! * An unknown name or a bad index is reported and read as the vertex colour or index 0,
//!   so parsing goes on and later errors are found too.

use super::lex::{Tok, Token};
use super::parse::Parser;
use super::tree::{function, parameters, NodeId, NodeKind};
use super::{Abort, Parsed};

impl Parser<'_> {
    /// A name on its own: a light, a coordinate set or the vertex colour.
    pub(super) fn name(&mut self, t: Token) -> NodeId {
        let text = self.text(t);
        let kind = if text == "color" {
            NodeKind::Color
        } else if let Some(light) = self.index(t, 'E', "light") {
            NodeKind::Lighting(light)
        } else if let Some(set) = self.index(t, 't', "coordinate set") {
            NodeKind::TexCoord(set)
        } else {
            let (message, label) = if function(text).is_some() {
                (
                    format!("function `{text}` needs its arguments in parentheses"),
                    "expected `(` after this".to_string(),
                )
            } else {
                (
                    format!("unknown name `{text}`"),
                    format!("a texture lookup needs a coordinate set, as in `{text}(0)`"),
                )
            };
            self.sink.error(t.start, t.end, message, &label);
            NodeKind::Color
        };
        self.push(kind, t.start, t.end)
    }

    /// `E7` / `t7`: the index after `prefix`, if the name has that form. An index too large
    /// is recorded and read as 0.
    fn index(&mut self, t: Token, prefix: char, what: &str) -> Option<u32> {
        let digits = self.text(t).strip_prefix(prefix)?;
        if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
            return None;
        }
        Some(self.parse_index(digits, t, what))
    }

    fn parse_index(&mut self, digits: &str, t: Token, what: &str) -> u32 {
        digits.parse::<u32>().unwrap_or_else(|_| {
            self.sink.error(
                t.start,
                t.end,
                format!("{what} index {digits} is too large (at most {})", u32::MAX),
                "index too large",
            );
            0
        })
    }

    /// `name(...)`: a function call, or a texture lookup when `name` is not a function.
    pub(super) fn call(&mut self, name: Token) -> Parsed<NodeId> {
        let text = self.text(name);
        let open = self.next().ok_or(Abort)?;
        if let Some((op, arity)) = function(text) {
            let (count, close) = self.arguments(open)?;
            if count != arity {
                self.sink.error(
                    name.start,
                    close.end,
                    format!(
                        "`{text}` takes {arity} argument{} {}, found {count}",
                        if arity == 1 { "" } else { "s" },
                        parameters(op)
                    ),
                    "wrong number of arguments",
                );
            }
            return Ok(self.push(NodeKind::Op(op), name.start, close.end));
        }
        // A texture lookup is exactly `name ( INT )`.
        let index = self.tokens.get(self.pos).copied();
        let after = self.tokens.get(self.pos + 1).map(|t| t.tok);
        match (index, after) {
            (Some(i), Some(Tok::RParen)) if matches!(i.tok, Tok::Number { .. }) => {
                self.pos += 2;
                let set = if i.tok == (Tok::Number { integer: true }) {
                    self.parse_index(self.text(i), i, "coordinate set")
                } else {
                    self.sink.error(
                        i.start,
                        i.end,
                        format!(
                            "coordinate-set index `{}` of texture `{text}` is not an integer",
                            self.text(i)
                        ),
                        "expected an integer",
                    );
                    0
                };
                let end = self.tokens[self.pos - 1].end;
                Ok(self.push(NodeKind::Texture { name: text, set }, name.start, end))
            }
            _ => {
                // Parse the arguments anyway, to find any further error in them.
                let (_, close) = self.arguments(open)?;
                self.sink.error(
                    name.start,
                    name.end,
                    format!("unknown function `{text}`"),
                    &format!(
                        "not a function; a texture lookup takes one coordinate-set index, as in `{text}(0)`"
                    ),
                );
                Ok(self.push(NodeKind::Color, name.start, close.end))
            }
        }
    }

    /// Comma-separated arguments up to the `)` closing `open`: their count and the `)`.
    fn arguments(&mut self, open: Token) -> Parsed<(usize, Token)> {
        if let Some(close) = self.peek().filter(|t| t.tok == Tok::RParen) {
            self.pos += 1;
            return Ok((0, close));
        }
        let mut count = 0;
        loop {
            self.nested(open, |p| p.expr())?;
            count += 1;
            if self.peek_tok() == Some(Tok::Comma) {
                self.pos += 1;
                continue;
            }
            let close = self.close_paren(open, "`,` or `)`")?;
            return Ok((count, close));
        }
    }
}
