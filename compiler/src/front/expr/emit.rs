//! Code generation: the post-order arena into stack instructions, one per node, plus the
//! `shift` instructions where the state must change.
//!
//! # Invariants
//!
//! * Every instruction pushed to `out` has its span pushed to `spans`.
//! * Every operation runs under exactly the shift its node carries; the surrounding state
//!   is restored at the end if it was changed, so the `expr` leaves the state as it was.
//! * Texture names are interned into the program here, only once the whole expression
//!   has parsed, so a failed `expr` leaves the program unchanged.

use texshade_vm::{Instr, Program, Shift, Span};

use super::tree::{Node, NodeKind};

/// Walk the post-order arena, emitting one instruction per node plus the `shift`
/// instructions the state changes need.
pub(super) fn emit(
    nodes: &[Node<'_>],
    surrounding: Shift,
    offset: usize,
    program: &mut Program,
    out: &mut Vec<Instr>,
    spans: &mut Vec<Span>,
) {
    let span =
        |n: &Node<'_>| Span::new(offset.saturating_add(n.start), offset.saturating_add(n.end));
    let mut state = surrounding;
    for node in nodes {
        let instr = match node.kind {
            NodeKind::Texture { name, set } => Instr::Texture {
                tex: program.texture_id(name),
                set,
            },
            NodeKind::TexCoord(set) => Instr::TexCoord(set),
            NodeKind::Lighting(light) => Instr::Lighting(light),
            NodeKind::Color => Instr::Color,
            NodeKind::Constant(c) => Instr::constant1(c),
            NodeKind::Swizzle { pattern, .. } => Instr::Swizzle(pattern),
            NodeKind::Op(op) => {
                // The parser keeps every total within range.
                let wanted = Shift::new(node.shift).unwrap_or(Shift::ZERO);
                if wanted != state {
                    out.push(Instr::Shift(wanted));
                    spans.push(span(node));
                    state = wanted;
                }
                Instr::Op(op)
            }
        };
        out.push(instr);
        spans.push(span(node));
    }
    if state != surrounding {
        // The root comes last and spans the whole expression.
        let whole = nodes.last().map_or(Span::new(offset, offset), span);
        out.push(Instr::Shift(surrounding));
        spans.push(whole);
    }
}
