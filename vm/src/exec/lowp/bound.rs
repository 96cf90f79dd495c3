//! The error bound of lowp against highp, op by op (derived in the module doc of
//! [`super`]): what the compiler's eligibility check and `texshade check` report.

use super::q13::{quantize_wide, RAW_LIMIT, ULP};
use crate::ops::ScalarOp;
use crate::value::Shift;

/// What the bound analysis knows about one value: `|highp| <= mag` and
/// `|lowp - highp| <= err`. Computed in f64; every step rounds the other way only in
/// the last bits, far below the terms it adds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tracked {
    pub mag: f64,
    pub err: f64,
}

const F32_ROUND: f64 = 1.0 / (1u64 << 24) as f64;
const UNDERFLOW: f64 = 7.174648137343064e-43; // 2^-140

impl Tracked {
    /// The zero of an absent component: exact.
    pub const ZERO: Tracked = Tracked { mag: 0.0, err: 0.0 };

    /// A colour input or a param: clamped to [-1, 1], rounded to nearest.
    pub const INPUT: Tracked = Tracked {
        mag: 1.0,
        err: ULP / 2.0,
    };

    /// A constant preloaded as [`quantize_wide`] does it.
    pub fn constant(c: f32) -> Tracked {
        if !c.is_finite() {
            return Tracked {
                mag: f64::INFINITY,
                err: f64::INFINITY,
            };
        }
        let q = quantize_wide(c) as f64 * ULP;
        Tracked {
            mag: (c as f64).abs(),
            err: (q - c as f64).abs(),
        }
    }

    /// Whether a raw intermediate with this bound is stored without saturating.
    pub fn fits_raw(self) -> bool {
        self.mag + self.err < RAW_LIMIT
    }

    /// The bound of `op` on operands bounded by `args` (the first `op.arity()` are read),
    /// finished under `shift` (`None`: a raw intermediate). See the module doc.
    pub fn of_op(op: ScalarOp, shift: Option<Shift>, args: [Tracked; 3]) -> Tracked {
        let [a, b, c] = args;
        // P, R and highp's roundings: the op's row of the table (`crate::isa`).
        let (p, r, roundings) = op.lowp_bound(a, b, c);
        // Whether lowp's result is on the Q.13 grid before the shift.
        let on_grid = op.on_lowp_grid();
        let rho = roundings * (r * F32_ROUND + UNDERFLOW);
        match shift {
            None => {
                let round = if on_grid { 0.0 } else { ULP / 2.0 };
                Tracked {
                    mag: r,
                    err: p + rho + round,
                }
            }
            Some(s) => {
                let f = s.factor() as f64;
                let round = if on_grid && s.get() >= 0 {
                    0.0
                } else {
                    ULP / 2.0
                };
                Tracked {
                    mag: (r * f).min(1.0),
                    err: (f * (p + rho) + round).min(2.0),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_op_bounds() {
        let i = Tracked::INPUT;
        let s0 = Some(Shift::ZERO);
        let add = Tracked::of_op(ScalarOp::Add, s0, [i, i, i]);
        assert!(add.err >= ULP && add.err < ULP * 1.001);
        let mul = Tracked::of_op(ScalarOp::Mul, Shift::new(3), [i, i, i]);
        assert!(mul.err > 8.0 * ULP && mul.err < 8.6 * ULP);
        assert_eq!(Tracked::constant(-0.5).err, 0.0);
        assert!(Tracked::constant(0.3).err <= ULP / 2.0);
    }
}
