//! The syntax tree: nodes in an arena, in post-order, with the function table.
//!
//! # Invariants
//!
//! * Nodes are in exactly the order the stack program evaluates them: an `Op`'s operands
//!   are the subtrees just before it, so code generation is one linear walk.
//! * A [`NodeId`] is only made by the parser's `push`, so it is always in range.
//! * Only `Op` nodes carry a non-zero shift (a shift of a leaf is an error).

use texshade_vm::Op;

/// Index of a node in the parser's arena.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) struct NodeId(pub(super) usize);

#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum NodeKind<'s> {
    Texture {
        name: &'s str,
        set: u32,
    },
    TexCoord(u32),
    Lighting(u32),
    Color,
    Constant(f32),
    /// An operation; its operands are the nodes just before it, as on the stack.
    Op(Op),
    Swizzle {
        pattern: [u8; 4],
        of: NodeId,
    },
}

#[derive(Clone, Copy, Debug)]
pub(super) struct Node<'s> {
    pub(super) kind: NodeKind<'s>,
    /// Position in `src` (not yet offset).
    pub(super) start: usize,
    pub(super) end: usize,
    /// The shift state an `Op` runs under (the sum of the shifts wrapping it).
    pub(super) shift: i32,
}

impl NodeKind<'_> {
    /// What a leaf is, for the "shift of a leaf" message.
    pub(super) fn leaf_description(&self) -> Option<&'static str> {
        Some(match self {
            NodeKind::Texture { .. } => "a texture lookup",
            NodeKind::TexCoord(_) => "a texture coordinate",
            NodeKind::Lighting(_) => "a light's colour",
            NodeKind::Color => "the vertex colour",
            NodeKind::Constant(_) => "a constant",
            NodeKind::Op(_) | NodeKind::Swizzle { .. } => return None,
        })
    }
}

/// The functions of the language: the op and its number of arguments.
pub(super) fn function(name: &str) -> Option<(Op, usize)> {
    Some(match name {
        "dot3" => (Op::Dot3, 2),
        "dot4" => (Op::Dot4, 2),
        "lerp" => (Op::Lerp, 3),
        "min" => (Op::Min, 2),
        "max" => (Op::Max, 2),
        "abs" => (Op::Abs, 1),
        "select" => (Op::Select, 3),
        _ => return None,
    })
}

pub(super) fn parameters(op: Op) -> &'static str {
    match op {
        Op::Lerp => "(a, b, t)",
        Op::Select => "(a, b, m)",
        Op::Abs => "(a)",
        _ => "(a, b)",
    }
}
