//! Stack values and the rules every engine applies to them (SPEC section 1).
//!
//! A stack entry is either a colour-like 4-vector whose components always lie in
//! [-1, 1] (they pass through [`clamp`] on the way onto the stack), or a depth value:
//! one unclamped f32 that may only be compared with another depth.

use std::fmt;

/// A signed 4-vector, read as (r, g, b, a) or (x, y, z, w).
///
/// Stored as a plain array so that every component operation is an ordinary scalar f32
/// operation: the naive interpreter must be obviously right, not fast.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Value(pub [f32; 4]);

impl Value {
    pub const ZERO: Value = Value([0.0; 4]);
    pub const ONE: Value = Value([1.0; 4]);

    pub const fn new(r: f32, g: f32, b: f32, a: f32) -> Value {
        Value([r, g, b, a])
    }

    pub const fn splat(c: f32) -> Value {
        Value([c; 4])
    }

    /// The value an access op pushes: every component through [`clamp`].
    pub fn clamped(self) -> Value {
        self.map(clamp)
    }

    pub fn map(self, f: impl Fn(f32) -> f32) -> Value {
        Value(self.0.map(f))
    }

    /// Component-wise combination of two values.
    pub fn zip(self, other: Value, f: impl Fn(f32, f32) -> f32) -> Value {
        Value([
            f(self.0[0], other.0[0]),
            f(self.0[1], other.0[1]),
            f(self.0[2], other.0[2]),
            f(self.0[3], other.0[3]),
        ])
    }

    /// Component-wise combination of three values.
    pub fn zip3(self, b: Value, c: Value, f: impl Fn(f32, f32, f32) -> f32) -> Value {
        Value([
            f(self.0[0], b.0[0], c.0[0]),
            f(self.0[1], b.0[1], c.0[1]),
            f(self.0[2], b.0[2], c.0[2]),
            f(self.0[3], b.0[3], c.0[3]),
        ])
    }

    /// The bit patterns of the components, for bit-for-bit comparisons between engines.
    pub fn to_bits(self) -> [u32; 4] {
        self.0.map(f32::to_bits)
    }
}

impl From<[f32; 4]> for Value {
    fn from(v: [f32; 4]) -> Value {
        Value(v)
    }
}

impl From<Value> for [f32; 4] {
    fn from(v: Value) -> [f32; 4] {
        v.0
    }
}

impl From<glam::Vec4> for Value {
    fn from(v: glam::Vec4) -> Value {
        Value(v.to_array())
    }
}

impl From<Value> for glam::Vec4 {
    fn from(v: Value) -> glam::Vec4 {
        glam::Vec4::from_array(v.0)
    }
}

impl fmt::Display for Value {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let [r, g, b, a] = self.0;
        write!(f, "{r:.6} {g:.6} {b:.6} {a:.6}")
    }
}

/// One entry of the stack machine.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Entry {
    /// A colour, coordinate or any ordinary value; components in [-1, 1].
    Color(Value),
    /// A depth: one unclamped f32, usable only as an operand of a comparison.
    Depth(f32),
}

/// `max(min(x, 1), -1)` with NaN mapped to 0: +inf gives 1, -inf gives -1, and -0 stays -0.
#[inline]
pub fn clamp(x: f32) -> f32 {
    if x.is_nan() {
        0.0
    } else {
        max(min(x, 1.0), -1.0)
    }
}

/// `a < b ? a : b`, as x86 `minps`: when either is NaN the result is `b`.
#[inline]
pub fn min(a: f32, b: f32) -> f32 {
    if a < b {
        a
    } else {
        b
    }
}

/// `a > b ? a : b`, as x86 `maxps`: when either is NaN the result is `b`.
#[inline]
pub fn max(a: f32, b: f32) -> f32 {
    if a > b {
        a
    } else {
        b
    }
}

/// A component of the fragment colour: the final result clamped to [0, 1] (NaN -> 0,
/// -0 -> +0), the same bits in every engine.
#[inline]
pub fn fragment_component(x: f32) -> f32 {
    max(clamp(x), 0.0)
}

/// The shift state: an integer in -8..=8 that scales every arithmetic result by 2^shift.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Default, PartialOrd, Ord)]
pub struct Shift(i8);

impl Shift {
    pub const MIN: i8 = -8;
    pub const MAX: i8 = 8;
    pub const ZERO: Shift = Shift(0);

    /// `None` when `n` is outside -8..=8.
    pub fn new(n: i32) -> Option<Shift> {
        (Shift::MIN as i32..=Shift::MAX as i32)
            .contains(&n)
            .then_some(Shift(n as i8))
    }

    pub fn get(self) -> i8 {
        self.0
    }

    /// 2^shift, exactly representable for every shift in range.
    #[inline]
    pub fn factor(self) -> f32 {
        // Built from the exponent bits so that no rounding can creep in.
        f32::from_bits(((127 + self.0 as i32) as u32) << 23)
    }

    /// The result rule of every arithmetic, blending, comparison and logic op:
    /// `clamp(x * 2^shift)`. For shift 0 the multiply by 1 is exact (NaN is then mapped
    /// by the clamp), so engines may skip it there; they may not skip the clamp.
    #[inline]
    pub fn finish(self, x: f32) -> f32 {
        clamp(x * self.factor())
    }
}

impl fmt::Display for Shift {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.0.fmt(f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clamp_maps_nan_to_zero_and_infinities_to_the_bounds() {
        assert_eq!(clamp(f32::NAN).to_bits(), 0.0f32.to_bits());
        assert_eq!(clamp(f32::INFINITY), 1.0);
        assert_eq!(clamp(f32::NEG_INFINITY), -1.0);
        assert_eq!(clamp(1.5), 1.0);
        assert_eq!(clamp(-3.0), -1.0);
        assert_eq!(clamp(0.25), 0.25);
        assert_eq!(clamp(-0.0).to_bits(), (-0.0f32).to_bits());
    }

    #[test]
    fn min_and_max_follow_x86_with_nan() {
        assert!(min(f32::NAN, 1.0) == 1.0);
        assert!(min(1.0, f32::NAN).is_nan());
        assert!(max(f32::NAN, 1.0) == 1.0);
        assert!(max(1.0, f32::NAN).is_nan());
        // Signed zeros: the second operand wins a tie.
        assert_eq!(min(0.0, -0.0).to_bits(), (-0.0f32).to_bits());
        assert_eq!(max(-0.0, 0.0).to_bits(), 0.0f32.to_bits());
    }

    #[test]
    fn shift_factors_are_exact_powers_of_two() {
        for n in -8..=8 {
            let s = Shift::new(n).unwrap();
            assert_eq!(s.factor(), 2f32.powi(n));
        }
        assert!(Shift::new(9).is_none());
        assert!(Shift::new(-9).is_none());
    }

    #[test]
    fn finish_scales_then_clamps() {
        let s3 = Shift::new(3).unwrap();
        assert_eq!(s3.finish(0.1), clamp(0.1 * 8.0));
        assert_eq!(s3.finish(0.2), 1.0);
        assert_eq!(Shift::new(-1).unwrap().finish(1.0), 0.5);
        assert_eq!(Shift::ZERO.finish(f32::NAN), 0.0);
    }
}
