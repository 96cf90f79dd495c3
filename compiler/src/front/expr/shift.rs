//! Shifts in the infix language: `x << n` and `x >> n` set the shift state of the
//! operation `x` ends with, through any swizzles (which commute with the per-component
//! scale and clamp). Nested shifts add up.
//!
//! # Invariants
//!
//! * A shift lands on an `Op` node or is reported: shifting a leaf computes nothing.
//! * Every node's total shift stays in `Shift::MIN..=Shift::MAX` (an out-of-range total
//!   is reported and not applied), so code generation can build a `Shift` without failing.
//! * The shifted expression's root spans the whole `x << n`.

use texshade_vm::Shift;

use super::lex::{Tok, Token};
use super::parse::Parser;
use super::tree::{NodeId, NodeKind};
use super::Parsed;

impl Parser<'_> {
    pub(super) fn expr(&mut self) -> Parsed<NodeId> {
        let root = self.sum()?;
        while let Some(op) = self.peek().filter(|t| matches!(t.tok, Tok::Shl | Tok::Shr)) {
            self.pos += 1;
            let amount = self.shift_amount(op)?;
            let end = self.tokens[self.pos - 1].end;
            let start = self.nodes[root.0].start;
            if let Some(amount) = amount {
                let delta = if op.tok == Tok::Shl { amount } else { -amount };
                self.apply_shift(root, delta, start, end, op);
            }
            let n = self.node(root);
            n.start = start;
            n.end = end;
            if let Some(t) = self
                .peek()
                .filter(|t| matches!(t.tok, Tok::Plus | Tok::Minus | Tok::Star))
            {
                let message = format!(
                    "`{}` after a shift amount: the amount must be a lone integer",
                    self.text(t)
                );
                return self.abort(
                    t.start,
                    t.end,
                    message,
                    "parenthesise the shift, as in `(x << 1) + y`",
                );
            }
        }
        Ok(root)
    }

    /// The integer after `<<`/`>>`: `Ok(None)` when it was recorded as bad but parsing can
    /// go on.
    fn shift_amount(&mut self, op: Token) -> Parsed<Option<i32>> {
        let Some(t) = self.next() else {
            return self.unexpected_end(&format!("a shift amount after `{}`", self.text(op)));
        };
        let text = self.text(t);
        match t.tok {
            Tok::Number { integer: true } => match text.parse::<u32>() {
                Ok(n) if n <= Shift::MAX as u32 => Ok(Some(n as i32)),
                _ => {
                    self.sink.error(
                        t.start,
                        t.end,
                        format!(
                            "shift amount {text} is out of range (at most {})",
                            Shift::MAX
                        ),
                        "out of range",
                    );
                    Ok(None)
                }
            },
            Tok::Number { integer: false } => {
                self.sink.error(
                    t.start,
                    t.end,
                    format!("shift amount `{text}` is not an integer"),
                    "expected an integer",
                );
                Ok(None)
            }
            Tok::Minus => self.abort(
                t.start,
                t.end,
                "shift amount must be a non-negative integer".into(),
                "use `>>` to shift the other way",
            ),
            _ => self.unexpected(t, "an integer shift amount"),
        }
    }

    /// Add `delta` to the shift of the operation `root` ends with.
    fn apply_shift(&mut self, root: NodeId, delta: i32, start: usize, end: usize, op: Token) {
        let mut target = root;
        while let NodeKind::Swizzle { of, .. } = self.nodes[target.0].kind {
            target = of;
        }
        let node = self.nodes[target.0];
        if let Some(what) = node.kind.leaf_description() {
            let leaf = &self.src[node.start..node.end];
            self.sink.error(
                start,
                end,
                format!(
                    "shift of a leaf: `{leaf}` is {what}, not an operation, so `{}` has nothing to scale",
                    self.text(op)
                ),
                "no operation to wrap",
            );
            return;
        }
        let total = node.shift.saturating_add(delta);
        if total.unsigned_abs() > Shift::MAX as u32 {
            self.sink.error(
                start,
                end,
                format!(
                    "total shift {total} of this operation is outside {}..={}",
                    Shift::MIN,
                    Shift::MAX
                ),
                "shift out of range",
            );
            return;
        }
        self.node(target).shift = total;
    }
}

#[cfg(test)]
mod tests {
    use super::super::parse::parse_clean;
    use super::super::tree::NodeKind;
    use texshade_vm::Op;

    #[test]
    fn a_shift_through_a_swizzle_lands_on_the_operation() {
        let nodes = parse_clean("((t0 + t1).a << 2) >> 1");
        assert_eq!(nodes[2].kind, NodeKind::Op(Op::Add));
        assert_eq!(nodes[2].shift, 1);
        assert_eq!(nodes[3].shift, 0);
        // The swizzle now spans the whole shifted expression.
        assert_eq!((nodes[3].start, nodes[3].end), (0, 23));
    }
}
