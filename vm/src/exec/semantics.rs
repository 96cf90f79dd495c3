//! The instruction table's semantic functions, over the engines' lane types: the
//! table of [`crate::isa`] expanded as `scalar_table!(semantics)`, which generates
//! [`ScalarOp`]'s dispatch into the highp lane loop (`highp`), lowp's exact i32 path
//! (`lowp_wide`) and i16 lanes (`lowp_narrow`), and its lowp error terms (`lowp_bound`).
//! Here rather than in `isa`, so that the instruction set names nothing of the engines.

use crate::exec::lanes::{HighpLoop, Lanes};
use crate::exec::lowp::{truth_wide, wide, Narrow, NarrowLoop, Tracked, WideLoop, FRAC_BITS};
use crate::isa::{Cmp, ScalarOp};

// The error of the exact result of the 1-Lipschitz ops of one operand, and of two.
macro_rules! lipschitz {
    ($a:ident) => {
        ($a.err, $a.mag, 0.0)
    };
    ($a:ident, $b:ident) => {
        ($a.err.max($b.err), $a.mag.max($b.mag), 0.0)
    };
}

// A comparison: discontinuous, any error may flip the result (0 <-> 1).
macro_rules! flips {
    ($a:ident, $b:ident) => {
        (
            if $a.err > 0.0 || $b.err > 0.0 {
                1.0
            } else {
                0.0
            },
            1.0,
            0.0,
        )
    };
}

crate::isa::scalar_table!(semantics);

/// One value through [`ScalarOp::highp`] on `f32`.
struct Eval<'a> {
    args: [f32; 3],
    out: &'a mut f32,
}

impl HighpLoop<f32> for Eval<'_> {
    #[inline(always)]
    fn run(self, f: impl Fn(f32, f32, f32) -> f32) {
        let [a, b, c] = self.args;
        *self.out = f(a, b, c);
    }
}

impl ScalarOp {
    /// The raw f32 result: the highp semantic function on one `f32`.
    #[inline]
    pub fn eval(self, a: f32, b: f32, c: f32) -> f32 {
        let mut out = 0.0;
        self.highp::<f32, _>(Eval {
            args: [a, b, c],
            out: &mut out,
        });
        out
    }

    /// `eval` followed by the result rule under `shift` when `finish` is set.
    #[inline]
    pub fn eval_finished(self, a: f32, b: f32, c: f32, shift: Option<crate::Shift>) -> f32 {
        let x = self.eval(a, b, c);
        match shift {
            Some(s) => s.finish(x),
            None => x,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::scalar;

    #[test]
    fn the_ops_on_the_grid_have_an_i16_function() {
        for op in ScalarOp::ALL {
            assert_eq!(op.has_lowp_narrow(), op.on_lowp_grid(), "{op:?}");
        }
    }

    /// `eval` (the table's highp functions on `f32`) is the scalar semantic functions.
    #[test]
    fn eval_is_the_scalar_semantics() {
        let xs = [f32::NAN, -0.0, 0.0, 0.5, -1.5, f32::INFINITY, 1e-40];
        for &a in &xs {
            for &b in &xs {
                for &c in &xs {
                    let want = |op: ScalarOp| match op {
                        ScalarOp::Mov => a,
                        ScalarOp::Add => scalar::add(a, b),
                        ScalarOp::Sub => scalar::sub(a, b),
                        ScalarOp::Mul => scalar::mul(a, b),
                        ScalarOp::Mad => scalar::mad(a, b, c),
                        ScalarOp::Neg => scalar::negate(a),
                        ScalarOp::Min => scalar::min(a, b),
                        ScalarOp::Max => scalar::max(a, b),
                        ScalarOp::Abs => scalar::abs(a),
                        ScalarOp::Cmp(cmp) => cmp.eval(a, b),
                        ScalarOp::Select => scalar::select(a, b, c),
                    };
                    for op in ScalarOp::ALL {
                        assert_eq!(op.eval(a, b, c).to_bits(), want(op).to_bits(), "{op:?}");
                    }
                }
            }
        }
    }
}
