//! Exact algebraic simplification.
//!
//! Every rule below keeps every result bit for every input. The facts the arguments use:
//! a non-depth value `x` is never NaN and lies in [-1, 1] (SPEC section 1), so at shift 0
//! the result rule `clamp(x * 1)` returns `x` itself, -0 included; and IEEE arithmetic
//! has signed zeros, so `x + 0` is *not* `x` (-0 + +0 = +0) while `x + -0` and `x - +0`
//! are. Depth values are raw f32 (z/w may be NaN), so no rule looks through a depth.
//! Rules marked "any shift" keep the raw f32 result and so the shift with it.

use texshade_vm::{Op, Shift, Value};

use crate::dag::{Dag, DagStage, Node, NodeId};

/// Returns the new DAG and the number of nodes simplified away.
pub fn run(dag: &Dag) -> (Dag, usize) {
    let mut out = dag.clone();
    let mut simplified = 0;
    for stage in &mut out.stages {
        let keep = vec![true; stage.len()];
        *stage = stage.rewrite(&keep, |s, n| match simplify(s, n) {
            Some(id) => {
                simplified += 1;
                id
            }
            None => s.add(n),
        });
    }
    (out, simplified)
}

fn splat_bits(s: &DagStage, id: NodeId) -> Option<u32> {
    let v = s.node(id).const_value()?;
    let b = v.0[0].to_bits();
    v.0.iter().all(|x| x.to_bits() == b).then_some(b)
}

fn is_splat(s: &DagStage, id: NodeId, c: f32) -> bool {
    splat_bits(s, id) == Some(c.to_bits())
}

/// Whether every component of `id` holds the same value (a dot product, a depth
/// comparison or a splat constant).
fn is_splat_value(s: &DagStage, id: NodeId) -> bool {
    match *s.node(id) {
        Node::Op {
            op: Op::Dot3 | Op::Dot4,
            ..
        } => true,
        Node::Op {
            op: Op::Cmp(_),
            args,
            ..
        } => s.node(args[0]).is_depth(),
        Node::Const(_) => splat_bits(s, id).is_some(),
        _ => false,
    }
}

/// `op` applied to a constant: used where the raw result of a rule is a known constant.
fn constant_result(s: &mut DagStage, op: Op, shift: Shift, c: Value) -> NodeId {
    s.add(Node::constant(op.apply([c; 3], shift)))
}

/// The node that stands for `n`, when a rule applies; `None` keeps `n`.
pub fn simplify(s: &mut DagStage, n: Node) -> Option<NodeId> {
    match n {
        Node::Op { op, shift, args } => simplify_op(s, op, shift, args),
        Node::Swizzle { pattern, arg } => {
            // swizzle(x, rgba) is x: a renaming that renames nothing.
            if pattern == [0, 1, 2, 3] {
                return Some(arg);
            }
            // A splat value reads the same under every pattern.
            if is_splat_value(s, arg) {
                return Some(arg);
            }
            // swizzle(swizzle(x, p), q): component i is x[p[q[i]]], a single renaming.
            if let Node::Swizzle { pattern: p, arg: x } = *s.node(arg) {
                let composed = pattern.map(|q| p[q as usize & 3]);
                return Some(s.add(Node::Swizzle {
                    pattern: composed,
                    arg: x,
                }));
            }
            None
        }
        Node::Mask { mask, args: [a, b] } => {
            // All four from b; or both sides the same value.
            if mask & 0xF == 0xF {
                return Some(b);
            }
            if mask & 0xF == 0 || a == b {
                return Some(a);
            }
            None
        }
        _ => None,
    }
}

fn simplify_op(s: &mut DagStage, op: Op, shift: Shift, args: [NodeId; 3]) -> Option<NodeId> {
    let [a, b, c] = args;
    // No rule looks at a depth comparison: depths may be NaN.
    if s.node(a).is_depth() {
        return None;
    }
    let zero_shift = shift == Shift::ZERO;
    let one = |id| is_splat(s, id, 1.0);
    match op {
        // x * 1 = x exactly (-0 * 1 = -0), and at shift 0 clamp(x) = x.
        Op::Modulate if zero_shift && one(b) => Some(a),
        Op::Modulate if zero_shift && one(a) => Some(b),
        // x + -0 = x for every x, -0 + -0 = -0 and +0 + -0 = +0 included; shift 0.
        Op::Add if zero_shift && is_splat(s, b, -0.0) => Some(a),
        Op::Add if zero_shift && is_splat(s, a, -0.0) => Some(b),
        // x - +0 = x for every x (-0 - +0 = -0); shift 0.
        Op::Sub if zero_shift && is_splat(s, b, 0.0) => Some(a),
        // x - x = +0 for every finite x (-0 - -0 = +0 too), so the raw result is the
        // constant +0 at any shift.
        Op::Sub if a == b => Some(constant_result(s, op, shift, Value::ZERO)),
        // mad(1, b, c) = 1*b + c and 1*b is exactly b: the raw result is add(b, c); any
        // shift. Likewise mad(a, 1, c).
        Op::Mad if one(a) => Some(s.add(Node::Op {
            op: Op::Add,
            shift,
            args: [b, c, b],
        })),
        Op::Mad if one(b) => Some(s.add(Node::Op {
            op: Op::Add,
            shift,
            args: [a, c, a],
        })),
        // mad(a, b, -0) = round(a*b) + -0 = round(a*b) (a product is never NaN here, and
        // adding -0 keeps both zeros): the raw result is modulate(a, b); any shift.
        Op::Mad if is_splat(s, c, -0.0) => Some(s.add(Node::Op {
            op: Op::Modulate,
            shift,
            args: [a, b, a],
        })),
        // min(x, x) = (x < x ? x : x) = x, the same for max, and/or and select(x, x, m)
        // picks x either way; at shift 0 the clamp keeps x.
        Op::Min | Op::Max | Op::And | Op::Or if zero_shift && a == b => Some(a),
        Op::Select if zero_shift && a == b => Some(a),
        // min(x, 1) = (x < 1 ? x : 1): x when x < 1, and 1 = x when x = 1 (bits of +1).
        // min(1, x) = (1 < x ? 1 : x) = x, as x <= 1. Shift 0. Dually for max with -1.
        Op::Min | Op::And if zero_shift && one(b) => Some(a),
        Op::Min | Op::And if zero_shift && one(a) => Some(b),
        Op::Max | Op::Or if zero_shift && is_splat(s, b, -1.0) => Some(a),
        Op::Max | Op::Or if zero_shift && is_splat(s, a, -1.0) => Some(b),
        // min(x, -1) and min(-1, x) are always -1 (x >= -1; at x = -1 the chosen -1 is x
        // with the same bits), max(x, 1) and max(1, x) always +1: the raw result is the
        // constant, so fold it at any shift.
        Op::Min | Op::And if is_splat(s, a, -1.0) || is_splat(s, b, -1.0) => {
            Some(constant_result(s, op, shift, Value::splat(-1.0)))
        }
        Op::Max | Op::Or if one(a) || one(b) => Some(constant_result(s, op, shift, Value::ONE)),
        // x OP x for a non-NaN x is decided by OP alone: lt, gt, ne give 0, le, ge, eq
        // give 1, at any shift. (Compare the constant 0 with itself for the same truth.)
        Op::Cmp(_) if a == b => Some(constant_result(s, op, shift, Value::ZERO)),
        // abs(abs(x) at shift s) at shift 0: the inner result clamp(|x| * 2^s) is >= +0
        // (never -0), so the outer abs and clamp give it back unchanged.
        Op::Abs if zero_shift && matches!(s.node(a), Node::Op { op: Op::Abs, .. }) => Some(a),
        // negate(negate(x)) with both at shift 0: -(-x) = x bit for bit, clamps keep it.
        Op::Negate if zero_shift => match *s.node(a) {
            Node::Op {
                op: Op::Negate,
                shift: inner,
                args: [x, ..],
            } if inner == Shift::ZERO => Some(x),
            _ => None,
        },
        // select(a, b, m) with a constant m at shift 0 picks a in the components where
        // m > 0 and b elsewhere, and the clamp keeps either: that is `mask P` b a with P
        // the components where m > 0 (mask takes P from its top operand).
        Op::Select if zero_shift => {
            let m = s.node(c).const_value()?;
            let mut p = 0u8;
            for (i, &x) in m.0.iter().enumerate() {
                if x > 0.0 {
                    p |= 1 << i;
                }
            }
            let mask = Node::Mask {
                mask: p,
                args: [b, a],
            };
            Some(simplify(s, mask).unwrap_or_else(|| s.add(mask)))
        }
        _ => None,
    }
}
