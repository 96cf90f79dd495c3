//! The semantics of every computing op, written once.
//!
//! Two levels, with one meaning:
//!
//! * [`Op`] is a stack-program operation on whole 4-vectors, applied with the shift state.
//!   The naive interpreter and the constant folder call [`Op::apply`].
//! * [`ScalarOp`] is one component's worth of work, the unit the VLIW machine issues,
//!   defined with its meaning on lane vectors in the table of [`crate::isa`].
//!   A scalar op either *finishes* (its result goes through `clamp(x * 2^shift)`) or is
//!   *raw* (an unclamped intermediate inside `dot3`, `dot4` or `lerp`). Every [`Op`]
//!   decomposes into scalar ops (see [`ScalarOp`]) in the compiler's scalarisation, and
//!   [`Op::apply`] is itself written in terms of the scalar functions below, so the two
//!   levels cannot drift apart.
//!
//! The f32 operation order inside an op is fixed (SPEC section 1): `dot3` is
//! `(a.r*b.r + a.g*b.g) + a.b*b.b`, `dot4` adds `+ a.a*b.a` last, `lerp` is
//! `a*(1-t) + b*t`, `mad` is `a*b + c`. Rust never contracts `a*b + c` into a fused
//! multiply-add, so the plain expressions here are exact.

pub use crate::isa::{Cmp, ScalarOp};
use crate::value::{Shift, Value};

/// Scalar functions: the raw f32 result of one component, before the result rule.
pub mod scalar {
    use crate::value;

    #[inline]
    pub fn add(a: f32, b: f32) -> f32 {
        a + b
    }
    #[inline]
    pub fn sub(a: f32, b: f32) -> f32 {
        a - b
    }
    #[inline]
    pub fn mul(a: f32, b: f32) -> f32 {
        a * b
    }
    /// `a*b + c` with two roundings (never fused).
    #[inline]
    pub fn mad(a: f32, b: f32, c: f32) -> f32 {
        a * b + c
    }
    /// `a*(1-t) + b*t`, each step rounded, in that order.
    #[inline]
    pub fn lerp(a: f32, b: f32, t: f32) -> f32 {
        a * (1.0 - t) + b * t
    }
    #[inline]
    pub fn negate(a: f32) -> f32 {
        -a
    }
    #[inline]
    pub fn complement(a: f32) -> f32 {
        1.0 - a
    }
    #[inline]
    pub fn min(a: f32, b: f32) -> f32 {
        value::min(a, b)
    }
    #[inline]
    pub fn max(a: f32, b: f32) -> f32 {
        value::max(a, b)
    }
    #[inline]
    pub fn abs(a: f32) -> f32 {
        a.abs()
    }
    #[inline]
    fn truth(c: bool) -> f32 {
        if c {
            1.0
        } else {
            0.0
        }
    }
    #[inline]
    pub fn lt(a: f32, b: f32) -> f32 {
        truth(a < b)
    }
    #[inline]
    pub fn le(a: f32, b: f32) -> f32 {
        truth(a <= b)
    }
    #[inline]
    pub fn gt(a: f32, b: f32) -> f32 {
        truth(a > b)
    }
    #[inline]
    pub fn ge(a: f32, b: f32) -> f32 {
        truth(a >= b)
    }
    #[inline]
    pub fn eq(a: f32, b: f32) -> f32 {
        truth(a == b)
    }
    #[inline]
    pub fn ne(a: f32, b: f32) -> f32 {
        truth(a != b)
    }
    /// `a` where `m > 0`, else `b`.
    #[inline]
    pub fn select(a: f32, b: f32, m: f32) -> f32 {
        if m > 0.0 {
            a
        } else {
            b
        }
    }
}

impl Cmp {
    #[inline]
    pub fn eval(self, a: f32, b: f32) -> f32 {
        match self {
            Cmp::Lt => scalar::lt(a, b),
            Cmp::Le => scalar::le(a, b),
            Cmp::Gt => scalar::gt(a, b),
            Cmp::Ge => scalar::ge(a, b),
            Cmp::Eq => scalar::eq(a, b),
            Cmp::Ne => scalar::ne(a, b),
        }
    }
}

/// A computing operation of the stack program. Operands are listed bottom first: for
/// `Sub` the program pops `b` (top) then `a` and pushes `a - b`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Op {
    Add,
    Sub,
    Modulate,
    Mad,
    Lerp,
    Negate,
    Complement,
    Min,
    Max,
    Abs,
    Dot3,
    Dot4,
    Cmp(Cmp),
    And,
    Or,
    Not,
    Select,
}

impl Op {
    /// Every op, in the order of SPEC section 2.
    pub const ALL: [Op; 22] = [
        Op::Add,
        Op::Sub,
        Op::Modulate,
        Op::Mad,
        Op::Lerp,
        Op::Negate,
        Op::Complement,
        Op::Min,
        Op::Max,
        Op::Abs,
        Op::Dot3,
        Op::Dot4,
        Op::Cmp(Cmp::Lt),
        Op::Cmp(Cmp::Le),
        Op::Cmp(Cmp::Gt),
        Op::Cmp(Cmp::Ge),
        Op::Cmp(Cmp::Eq),
        Op::Cmp(Cmp::Ne),
        Op::And,
        Op::Or,
        Op::Not,
        Op::Select,
    ];

    /// Number of stack operands consumed.
    pub fn arity(self) -> usize {
        match self {
            Op::Negate | Op::Complement | Op::Abs | Op::Not => 1,
            Op::Mad | Op::Lerp | Op::Select => 3,
            _ => 2,
        }
    }

    /// The concise-form mnemonic.
    pub fn name(self) -> &'static str {
        match self {
            Op::Add => "add",
            Op::Sub => "sub",
            Op::Modulate => "modulate",
            Op::Mad => "mad",
            Op::Lerp => "lerp",
            Op::Negate => "negate",
            Op::Complement => "complement",
            Op::Min => "min",
            Op::Max => "max",
            Op::Abs => "abs",
            Op::Dot3 => "dot3",
            Op::Dot4 => "dot4",
            Op::Cmp(Cmp::Lt) => "lt",
            Op::Cmp(Cmp::Le) => "le",
            Op::Cmp(Cmp::Gt) => "gt",
            Op::Cmp(Cmp::Ge) => "ge",
            Op::Cmp(Cmp::Eq) => "eq",
            Op::Cmp(Cmp::Ne) => "ne",
            Op::And => "and",
            Op::Or => "or",
            Op::Not => "not",
            Op::Select => "select",
        }
    }

    pub fn from_name(name: &str) -> Option<Op> {
        Op::ALL.into_iter().find(|op| op.name() == name)
    }

    /// Whether the op is commutative in its two operands *bit for bit* (IEEE addition,
    /// multiplication and equality tests are; x86-style min/max are not, because of NaN
    /// and signed zeros).
    pub fn is_commutative(self) -> bool {
        matches!(
            self,
            Op::Add | Op::Modulate | Op::Cmp(Cmp::Eq) | Op::Cmp(Cmp::Ne)
        )
    }

    /// The raw (pre-clamp) result of one component for component-wise ops, or `None` for
    /// the dot products, whose result is not component-wise.
    #[inline]
    pub fn raw_component(self, a: f32, b: f32, c: f32) -> Option<f32> {
        Some(match self {
            Op::Add => scalar::add(a, b),
            Op::Sub => scalar::sub(a, b),
            Op::Modulate => scalar::mul(a, b),
            Op::Mad => scalar::mad(a, b, c),
            Op::Lerp => scalar::lerp(a, b, c),
            Op::Negate => scalar::negate(a),
            Op::Complement | Op::Not => scalar::complement(a),
            Op::Min | Op::And => scalar::min(a, b),
            Op::Max | Op::Or => scalar::max(a, b),
            Op::Abs => scalar::abs(a),
            Op::Cmp(cmp) => cmp.eval(a, b),
            Op::Select => scalar::select(a, b, c),
            Op::Dot3 | Op::Dot4 => return None,
        })
    }

    /// Apply the op to operands `args` (bottom first; unused ones ignored) under `shift`.
    pub fn apply(self, args: [Value; 3], shift: Shift) -> Value {
        let [a, b, c] = args;
        match self {
            Op::Dot3 => Value::splat(shift.finish(dot3(a, b))),
            Op::Dot4 => Value::splat(shift.finish(dot4(a, b))),
            _ => a.zip3(b, c, |x, y, z| {
                // Unreachable default: raw_component is Some for every non-dot op.
                shift.finish(self.raw_component(x, y, z).unwrap_or(0.0))
            }),
        }
    }
}

/// `(a.r*b.r + a.g*b.g) + a.b*b.b`, unclamped.
#[inline]
pub fn dot3(a: Value, b: Value) -> f32 {
    let [ar, ag, ab, _] = a.0;
    let [br, bg, bb, _] = b.0;
    (ar * br + ag * bg) + ab * bb
}

/// `dot3(a, b) + a.a*b.a`, unclamped.
#[inline]
pub fn dot4(a: Value, b: Value) -> f32 {
    dot3(a, b) + a.0[3] * b.0[3]
}

/// A comparison between two depth values; the result is an ordinary value.
pub fn compare_depth(cmp: Cmp, a: f32, b: f32, shift: Shift) -> Value {
    Value::splat(shift.finish(cmp.eval(a, b)))
}

/// `swizzle P`: component i of the result is component `pattern[i]` of `v`.
pub fn swizzle(v: Value, pattern: [u8; 4]) -> Value {
    Value(pattern.map(|i| v.0[i as usize & 3]))
}

/// `mask P`: the components whose bit is set in `mask` (bit 0 = r) from `b`, the rest from `a`.
pub fn mask(a: Value, b: Value, mask: u8) -> Value {
    let mut out = a;
    for i in 0..4 {
        if mask & (1 << i) != 0 {
            out.0[i] = b.0[i];
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn s(n: i32) -> Shift {
        Shift::new(n).unwrap()
    }

    #[test]
    fn names_round_trip() {
        for op in Op::ALL {
            assert_eq!(Op::from_name(op.name()), Some(op));
        }
    }

    #[test]
    fn dot_products_keep_the_fixed_order() {
        let a = Value::new(0.1, 0.2, 0.3, 0.4);
        let b = Value::new(0.5, 0.6, 0.7, 0.8);
        let d3 = (0.1f32 * 0.5 + 0.2 * 0.6) + 0.3 * 0.7;
        assert_eq!(dot3(a, b).to_bits(), d3.to_bits());
        assert_eq!(dot4(a, b).to_bits(), (d3 + 0.4 * 0.8).to_bits());
        let v = Op::Dot3.apply([a, b, Value::ZERO], s(0));
        assert_eq!(v, Value::splat(d3));
    }

    #[test]
    fn lerp_and_mad_are_not_fused() {
        let (a, b, t) = (0.3f32, 0.7f32, 0.1f32);
        assert_eq!(
            scalar::lerp(a, b, t).to_bits(),
            (a * (1.0 - t) + b * t).to_bits()
        );
        assert_eq!(scalar::mad(a, b, t).to_bits(), { a * b + t }.to_bits());
    }

    #[test]
    fn shift_applies_to_comparisons() {
        let a = Value::splat(0.2);
        let b = Value::splat(0.5);
        assert_eq!(Op::Cmp(Cmp::Lt).apply([a, b, b], s(-1)), Value::splat(0.5));
        assert_eq!(Op::Cmp(Cmp::Gt).apply([a, b, b], s(2)), Value::ZERO);
    }

    #[test]
    fn mask_and_swizzle() {
        let a = Value::new(0.1, 0.2, 0.3, 0.4);
        let b = Value::new(-0.1, -0.2, -0.3, -0.4);
        assert_eq!(swizzle(a, [3, 2, 1, 0]), Value::new(0.4, 0.3, 0.2, 0.1));
        assert_eq!(mask(a, b, 0b0101), Value::new(-0.1, 0.2, -0.3, 0.4));
    }
}
