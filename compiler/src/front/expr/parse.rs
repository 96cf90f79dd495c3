//! The parser: tokens into the post-order arena of [`super::tree`], by recursive descent
//! over the grammar in [`super`]. The shift rule (`expr`) is in [`super::shift`], names and
//! calls (`primary` starting with a name) in [`super::names`].
//!
//! # Invariants
//!
//! * Only the syntactic nesting recurses (parentheses, unary minus, call arguments), each
//!   level through [`Parser::nested`], so the depth never exceeds [`super::MAX_NESTING`].
//! * A node's span covers the smallest piece of source denoting its value, parentheses
//!   included.
//! * A syntax error that leaves the parse nowhere to go returns [`Abort`] after recording
//!   its diagnostic; every other error is recorded and parsing goes on.

use texshade_vm::Op;

use super::lex::{Tok, Token};
use super::tree::{Node, NodeId, NodeKind};
use super::{Abort, Parsed, Sink, MAX_NESTING};
use crate::front::builder::parse_swizzle;

pub(super) struct Parser<'s> {
    pub(super) src: &'s str,
    pub(super) tokens: Vec<Token>,
    pub(super) pos: usize,
    pub(super) depth: usize,
    pub(super) nodes: Vec<Node<'s>>,
    pub(super) sink: Sink,
}

impl<'s> Parser<'s> {
    pub(super) fn peek(&self) -> Option<Token> {
        self.tokens.get(self.pos).copied()
    }

    pub(super) fn peek_tok(&self) -> Option<Tok> {
        self.peek().map(|t| t.tok)
    }

    pub(super) fn next(&mut self) -> Option<Token> {
        let t = self.peek();
        if t.is_some() {
            self.pos += 1;
        }
        t
    }

    pub(super) fn text(&self, t: Token) -> &'s str {
        &self.src[t.start..t.end]
    }

    /// Where the input ends: just after the last token.
    fn end_of_input(&self) -> usize {
        self.tokens.last().map_or(self.src.len(), |t| t.end)
    }

    pub(super) fn abort<T>(
        &mut self,
        start: usize,
        end: usize,
        message: String,
        label: &str,
    ) -> Parsed<T> {
        self.sink.error(start, end, message, label);
        Err(Abort)
    }

    pub(super) fn unexpected_end<T>(&mut self, expected: &str) -> Parsed<T> {
        let end = self.end_of_input();
        self.abort(
            end,
            end,
            format!("unexpected end of expression: expected {expected}"),
            "the expression ends here",
        )
    }

    pub(super) fn unexpected<T>(&mut self, t: Token, expected: &str) -> Parsed<T> {
        let message = format!("unexpected `{}`: expected {expected}", self.text(t));
        self.abort(t.start, t.end, message, "unexpected here")
    }

    pub(super) fn push(&mut self, kind: NodeKind<'s>, start: usize, end: usize) -> NodeId {
        self.nodes.push(Node {
            kind,
            start,
            end,
            shift: 0,
        });
        NodeId(self.nodes.len() - 1)
    }

    pub(super) fn node(&mut self, id: NodeId) -> &mut Node<'s> {
        // Ids are only ever made by `push`, so they are in range.
        &mut self.nodes[id.0]
    }

    /// Run `f` one nesting level deeper, refusing to go past [`MAX_NESTING`].
    pub(super) fn nested<T>(
        &mut self,
        at: Token,
        f: impl FnOnce(&mut Self) -> Parsed<T>,
    ) -> Parsed<T> {
        if self.depth >= MAX_NESTING {
            return self.abort(
                at.start,
                at.end,
                format!("expression nested too deeply (more than {MAX_NESTING} levels)"),
                "too deep here",
            );
        }
        self.depth += 1;
        let r = f(self);
        self.depth -= 1;
        r
    }

    pub(super) fn parse_all(&mut self) -> Parsed<NodeId> {
        let root = self.expr()?;
        if let Some(t) = self.next() {
            if t.tok == Tok::RParen {
                return self.abort(
                    t.start,
                    t.end,
                    "unbalanced parenthesis: `)` without a matching `(`".into(),
                    "no `(` opens this",
                );
            }
            let message = format!(
                "unexpected `{}` after the end of the expression",
                self.text(t)
            );
            return self.abort(t.start, t.end, message, "expected an operator or the end");
        }
        Ok(root)
    }

    pub(super) fn sum(&mut self) -> Parsed<NodeId> {
        let mut left = self.product()?;
        while let Some(t) = self
            .peek()
            .filter(|t| matches!(t.tok, Tok::Plus | Tok::Minus))
        {
            self.pos += 1;
            let right = self.product()?;
            let op = if t.tok == Tok::Plus { Op::Add } else { Op::Sub };
            left = self.binary(op, left, right);
        }
        Ok(left)
    }

    fn product(&mut self) -> Parsed<NodeId> {
        let mut left = self.unary()?;
        while self.peek_tok() == Some(Tok::Star) {
            self.pos += 1;
            let right = self.unary()?;
            left = self.binary(Op::Modulate, left, right);
        }
        Ok(left)
    }

    fn binary(&mut self, op: Op, left: NodeId, right: NodeId) -> NodeId {
        let start = self.nodes[left.0].start;
        let end = self.nodes[right.0].end;
        self.push(NodeKind::Op(op), start, end)
    }

    fn unary(&mut self) -> Parsed<NodeId> {
        let Some(minus) = self.peek().filter(|t| t.tok == Tok::Minus) else {
            return self.postfix();
        };
        self.pos += 1;
        let operand = self.nested(minus, |p| p.unary())?;
        let end = self.nodes[operand.0].end;
        if let NodeKind::Constant(c) = self.nodes[operand.0].kind {
            // A constant is a leaf, so it is the whole of its subtree: fold in place.
            let n = self.node(operand);
            n.kind = NodeKind::Constant(-c);
            n.start = minus.start;
            return Ok(operand);
        }
        Ok(self.push(NodeKind::Op(Op::Negate), minus.start, end))
    }

    fn postfix(&mut self) -> Parsed<NodeId> {
        let mut root = self.primary()?;
        while let Some(dot) = self.peek().filter(|t| t.tok == Tok::Dot) {
            self.pos += 1;
            let start = self.nodes[root.0].start;
            let Some(t) = self.next() else {
                return self.unexpected_end("a swizzle after `.`");
            };
            if t.tok != Tok::Name {
                return self.unexpected(t, "a swizzle such as `rgba` or `x` after `.`");
            }
            let letters = self.text(t);
            let pattern = if letters.len() == 1 {
                parse_swizzle(&letters.repeat(4))
            } else {
                parse_swizzle(letters)
            };
            let pattern = pattern.unwrap_or_else(|| {
                self.sink.error(
                    dot.start,
                    t.end,
                    format!(
                        "bad swizzle `.{letters}`: expected 4 letters all from `rgba` or all from `xyzw`, or one letter"
                    ),
                    "not a swizzle",
                );
                [0, 1, 2, 3]
            });
            root = self.push(NodeKind::Swizzle { pattern, of: root }, start, t.end);
        }
        Ok(root)
    }

    fn primary(&mut self) -> Parsed<NodeId> {
        let Some(t) = self.next() else {
            return self.unexpected_end("an operand");
        };
        match t.tok {
            Tok::Number { .. } => {
                let text = self.text(t);
                // The lexer only makes literals Rust's float syntax accepts; a huge one
                // reads as infinity, refused as `constant1 1e39` is.
                let c = text.parse::<f32>().unwrap_or(0.0);
                if !c.is_finite() {
                    let msg = format!("bad number `{text}`: expected a finite number");
                    self.sink
                        .error(t.start, t.end, msg, "expected a finite number");
                }
                let c = if c.is_finite() { c } else { 0.0 };
                Ok(self.push(NodeKind::Constant(c), t.start, t.end))
            }
            Tok::LParen => {
                let inner = self.nested(t, |p| p.expr())?;
                let close = self.close_paren(t, "`)`")?;
                let n = self.node(inner);
                n.start = t.start;
                n.end = close.end;
                Ok(inner)
            }
            Tok::Name if self.peek_tok() == Some(Tok::LParen) => self.call(t),
            Tok::Name => Ok(self.name(t)),
            Tok::RParen => self.abort(
                t.start,
                t.end,
                "unexpected `)`: expected an operand".into(),
                "expected an operand before this",
            ),
            _ => self.unexpected(t, "an operand"),
        }
    }

    /// Expect the `)` closing `open`.
    pub(super) fn close_paren(&mut self, open: Token, expected: &str) -> Parsed<Token> {
        match self.next() {
            Some(t) if t.tok == Tok::RParen => Ok(t),
            Some(t) => self.unexpected(t, expected),
            None => self.abort(
                open.start,
                open.end,
                "unbalanced parenthesis: this `(` is never closed".into(),
                "unclosed `(`",
            ),
        }
    }
}

/// The nodes of `src`, which must parse without any diagnostic.
#[cfg(test)]
pub(super) fn parse_clean(src: &str) -> Vec<Node<'_>> {
    let mut sink = Sink {
        offset: 0,
        errors: Vec::new(),
    };
    let tokens = super::lex::lex(src, &mut sink);
    let mut p = Parser {
        src,
        tokens,
        pos: 0,
        depth: 0,
        nodes: Vec::new(),
        sink,
    };
    assert!(p.parse_all().is_ok() && p.sink.errors.is_empty());
    p.nodes
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_arena_is_in_stack_order() {
        let kinds: Vec<NodeKind<'_>> = parse_clean("a(0) * (t1 - E2)")
            .iter()
            .map(|n| n.kind)
            .collect();
        assert_eq!(
            kinds,
            vec![
                NodeKind::Texture { name: "a", set: 0 },
                NodeKind::TexCoord(1),
                NodeKind::Lighting(2),
                NodeKind::Op(Op::Sub),
                NodeKind::Op(Op::Modulate),
            ]
        );
    }
}
