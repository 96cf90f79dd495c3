//! The lane ops: each [`LaneOp`] with its finish decided once ([`QOp`]), and the
//! portable kernels that run it over a batch, in i32 at Q.26 or, where that gives the same
//! bits, in i16. [`exec`] picks the kernel per op (and, inside the vector copies of the
//! batch loop, the AVX2 or AVX-512BW one); every faster kernel is tested against these.

use super::lanes::{NarrowLanes, Wide};
use super::q13::{QLane, FRAC_BITS, ONE};
#[cfg(target_arch = "x86_64")]
use super::{avx2, avx512};
use crate::exec::load::{Finish, LaneOp};
use crate::exec::BATCH;
use crate::ops::ScalarOp;
use crate::value::Shift;

/// One lane op with its finish decided: the Q.26 result is shifted right by `k` with
/// rounding and clamped to `lo..=hi`.
#[derive(Clone, Copy, Debug)]
pub(super) struct QOp {
    pub(super) op: ScalarOp,
    pub(super) dst: u32,
    pub(super) src: [u32; 3],
    pub(super) k: u32,
    pub(super) lo: i32,
    pub(super) hi: i32,
    /// The op's result is on the Q.13 grid and the shift is `>= 0`: it runs in i16
    /// (saturating op, clamp to `lo >> s..=hi >> s`, shift left by `s`), 16 lanes per
    /// AVX2 instruction instead of 8, with the same result as the i32 path.
    pub(super) narrow: bool,
    /// A finishing `mul` with `k <= 15`: runs in i16 from the high and low halves of the
    /// product ([`mul_narrow`]), the same result as the i32 path.
    pub(super) narrow_mul: bool,
    /// A `mul` finished at shift 0 whose operands are both finished values (in [-1, 1]:
    /// [`super::LowpVm::from_loaded`] tracks it through the program): one `pmulhrsw`
    /// ([`mul_q13`]).
    pub(super) mul_q13: bool,
}

impl QOp {
    pub(super) fn new(op: &LaneOp) -> QOp {
        let (k, lo, hi) = match op.finish {
            Finish::Raw => (FRAC_BITS, i16::MIN as i32, i16::MAX as i32),
            Finish::Clamp => (FRAC_BITS, -(ONE as i32), ONE as i32),
            Finish::Scale(f) => {
                // The factor is 2^s; read s from the exponent (defensively clamped).
                let s = ((f.to_bits() >> 23) & 0xff) as i32 - 127;
                let s = s.clamp(Shift::MIN as i32, Shift::MAX as i32);
                ((FRAC_BITS as i32 - s) as u32, -(ONE as i32), ONE as i32)
            }
        };
        let on_grid = op.op.on_lowp_grid();
        QOp {
            op: op.op,
            dst: op.dst,
            src: op.src,
            k,
            lo,
            hi,
            narrow: on_grid && k <= FRAC_BITS,
            narrow_mul: op.op == ScalarOp::Mul && op.finish != Finish::Raw && k <= 15,
            mul_q13: false,
        }
    }
}

/// Run one op over all lanes. No source is the destination ([`super::LowpVm::from_loaded`]), so
/// the scratch splits around it and the lane loops see disjoint arrays.
#[inline(always)]
pub(super) fn exec<const AVX2: bool, const AVX512: bool>(op: &QOp, slots: &mut [QLane]) {
    let d = op.dst as usize;
    let (lo, hi) = slots.split_at_mut(d);
    let Some((dst, above)) = hi.split_first_mut() else {
        return;
    };
    let src = |i: usize| -> &QLane {
        let s = op.src[i] as usize;
        match s.checked_sub(d + 1) {
            Some(j) => &above[j],
            None => &lo[s.min(d.saturating_sub(1))],
        }
    };
    let (a, b, c) = (src(0), src(1), src(2));
    if op.narrow {
        #[cfg(target_arch = "x86_64")]
        if AVX512 {
            // SAFETY: AVX512 is true only inside `run_avx512`, run only when the CPU has
            // AVX-512F and AVX-512BW.
            unsafe { avx512::exec_narrow(op, dst, a, b, c) };
            return;
        }
        exec_narrow(op, dst, a, b, c);
        return;
    }
    if op.mul_q13 {
        #[cfg(target_arch = "x86_64")]
        if AVX512 {
            // SAFETY: as above.
            unsafe { avx512::mul_q13(dst, a, b) };
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if AVX2 {
            // SAFETY: AVX2 is true only inside `run_avx2`, run only when the CPU has AVX2.
            unsafe { avx2::mul_q13(dst, a, b) };
            return;
        }
        mul_q13(dst, a, b);
        return;
    }
    if op.narrow_mul {
        #[cfg(target_arch = "x86_64")]
        if AVX512 {
            // SAFETY: as above.
            unsafe { avx512::mul_narrow(op.k, dst, a, b) };
            return;
        }
        #[cfg(target_arch = "x86_64")]
        if AVX2 {
            // SAFETY: as above.
            unsafe { avx2::mul_narrow(op.k, dst, a, b) };
            return;
        }
        mul_narrow(op.k, dst, a, b);
        return;
    }
    op.op.lowp_wide(Wide {
        op,
        dst,
        src: [a, b, c],
    });
}

/// `clamp(round(a*b / 2^k), -1, 1)` for `5 <= k <= 15` in i16 only: with `p = a*b =
/// hi * 2^16 + lo` (`hi` signed, `lo` unsigned: `pmulhw`, `pmullw`), `floor(p / 2^k)` is
/// `(hi << (16 - k)) | (lo >> k)` and rounding half up adds bit `k - 1` of `lo`. `hi` is
/// first clamped to `-2^(k-3) - 1..=2^(k-3)`, which keeps the shift in range and, when it
/// bites, leaves a result at or beyond -1 or 1, as the unclamped one was.
#[inline(always)]
pub(super) fn mul_narrow(k: u32, dst: &mut QLane, a: &QLane, b: &QLane) {
    let lim = 1i16 << (k - 3);
    for (i, d) in dst.iter_mut().enumerate() {
        let p = a[i] as i32 * b[i] as i32;
        let hi = ((p >> 16) as i16).clamp(-lim - 1, lim);
        let lo = p as u16;
        let q = (hi << (16 - k)) | (lo >> k) as i16;
        let r = q + ((lo >> (k - 1)) & 1) as i16;
        *d = r.clamp(-ONE, ONE);
    }
}

/// `pmulhrsw`: `(x * y + 2^14) >> 15`, exact in i32 (it overflows i16 only for
/// `x = y = -2^15`).
#[inline(always)]
pub(super) fn mulhrs(x: i16, y: i16) -> i16 {
    ((x as i32 * y as i32 + (1 << 14)) >> 15) as i16
}

/// `clamp(round(a*b / 2^13), -1, 1)` (rounding half up, as the i32 path) for
/// operands in [-ONE, ONE], as `mulhrs(sat(4a), b)`. Exact: when `4a` does not saturate
/// (every `a` but `ONE`), `(4ab + 2^14) >> 15` is
/// `(ab + 2^12) >> 13`; for `a = ONE` it is `floor(b - b/2^15 + 1/2)`, which is `b` (the
/// exact result) because `|b / 2^15| <= 1/4`. `|ab / 2^13| <= ONE`, so the clamp has
/// nothing to do, and `b > -2^15`, so `pmulhrsw` does not overflow.
#[inline(always)]
pub(super) fn mul_q13(dst: &mut QLane, a: &QLane, b: &QLane) {
    for (d, (&x, &y)) in dst.iter_mut().zip(a.iter().zip(b)) {
        *d = mulhrs(x.saturating_mul(4), y);
    }
}

/// The i16 path, portable: the table's i16 function on `i16` for an op on the grid.
#[inline(always)]
pub(super) fn exec_narrow(op: &QOp, dst: &mut QLane, a: &QLane, b: &QLane, c: &QLane) {
    // SAFETY: `i16`'s lane ops are plain Rust, and one lane divides BATCH.
    let l = unsafe { NarrowLanes::<i16, BATCH>::new(op, dst, [a, b, c]) };
    op.op.lowp_narrow::<i16, _>(l);
}

#[cfg(test)]
mod tests {
    use super::super::lanes::WideLoop;
    use super::*;
    use crate::ops::Cmp;

    #[test]
    fn finish_decodes_the_shift_from_the_factor() {
        let op = |finish| LaneOp {
            op: ScalarOp::Add,
            finish,
            dst: 1,
            src: [0; 3],
        };
        for s in -8..=8 {
            let sh = Shift::new(s).unwrap();
            let q = QOp::new(&op(Finish::Scale(sh.factor())));
            assert_eq!(q.k as i32, 13 - s);
        }
        assert_eq!(QOp::new(&op(Finish::Raw)).hi, i16::MAX as i32);
        assert_eq!(QOp::new(&op(Finish::Clamp)).k, 13);
    }

    #[test]
    fn the_i16_path_agrees_with_the_i32_path() {
        let ops = [
            ScalarOp::Mov,
            ScalarOp::Add,
            ScalarOp::Sub,
            ScalarOp::Neg,
            ScalarOp::Min,
            ScalarOp::Max,
            ScalarOp::Abs,
            ScalarOp::Cmp(Cmp::Lt),
            ScalarOp::Cmp(Cmp::Eq),
            ScalarOp::Select,
            ScalarOp::Mul,
        ];
        let mut x = 0x1234_5678u32;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            // Mostly finished values, sometimes anything (raw, extremes).
            match x % 4 {
                0 => x as i16,
                _ => ((x >> 8) % 16385) as i16 - 8192,
            }
        };
        let finishes = [Some(Finish::Raw), Some(Finish::Clamp)]
            .into_iter()
            .chain((-8..=8).map(|s| Some(Finish::Scale(Shift::new(s).unwrap().factor()))))
            .flatten();
        for fin in finishes {
            for op in ops {
                let q = QOp::new(&LaneOp {
                    op,
                    finish: fin,
                    dst: 4,
                    src: [1, 2, 3],
                });
                let wide_op = QOp {
                    narrow: false,
                    narrow_mul: false,
                    ..q
                };
                for _ in 0..8 {
                    let mut slots = vec![[0i16; BATCH]; 5];
                    for s in &mut slots[1..4] {
                        *s = std::array::from_fn(|_| next());
                    }
                    slots[1][0] = i16::MIN;
                    slots[2][1] = i16::MIN;
                    let mut other = slots.clone();
                    exec::<false, false>(&q, &mut slots);
                    exec::<false, false>(&wide_op, &mut other);
                    assert_eq!(slots[4], other[4], "{op:?} {fin:?}");
                }
            }
        }
    }

    /// `mul_q13` (portable and AVX2) against the i32 path: every `a` in [-ONE, ONE]
    /// against a spread of `b` including the ends; `mul_narrow`'s AVX2 copy against the
    /// portable one on any i16 operands, every k.
    #[test]
    fn the_mulhrs_kernels_equal_the_i32_path() {
        let q = QOp::new(&LaneOp {
            op: ScalarOp::Mul,
            finish: Finish::Clamp,
            dst: 2,
            src: [0, 1, 0],
        });
        let bs: Vec<i16> = (-ONE..=ONE)
            .step_by(7)
            .chain([-ONE, -1, 0, 1, ONE])
            .collect();
        let avx2 = cfg!(target_arch = "x86_64") && {
            #[cfg(target_arch = "x86_64")]
            let has = std::arch::is_x86_feature_detected!("avx2");
            #[cfg(not(target_arch = "x86_64"))]
            let has = false;
            has
        };
        let a_all: Vec<i16> = (-ONE..=ONE).collect();
        for &b in &bs {
            for chunk in a_all.chunks(BATCH) {
                let mut a = [0i16; BATCH];
                a[..chunk.len()].copy_from_slice(chunk);
                let bl = [b; BATCH];
                let mut want = [0i16; BATCH];
                Wide {
                    op: &q,
                    dst: &mut want,
                    src: [&a, &bl, &bl],
                }
                .run(|x, y, _| x as i32 * y as i32);
                let mut got = [0i16; BATCH];
                mul_q13(&mut got, &a, &bl);
                assert_eq!(got, want, "b = {b}");
                #[cfg(target_arch = "x86_64")]
                if avx2 {
                    let mut v = [0i16; BATCH];
                    // SAFETY: AVX2 was detected.
                    unsafe { avx2::mul_q13(&mut v, &a, &bl) };
                    assert_eq!(v, want, "avx2, b = {b}");
                }
            }
        }
        #[cfg(target_arch = "x86_64")]
        if avx2 {
            let mut x = 0x9e37_79b9u32;
            let mut next = || {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                x as i16
            };
            for k in 5..=15 {
                for _ in 0..64 {
                    let a: QLane = std::array::from_fn(|_| next());
                    let mut b: QLane = std::array::from_fn(|_| next());
                    b[0] = i16::MIN;
                    let (mut p, mut v) = ([0; BATCH], [0; BATCH]);
                    mul_narrow(k, &mut p, &a, &b);
                    // SAFETY: AVX2 was detected.
                    unsafe { avx2::mul_narrow(k, &mut v, &a, &b) };
                    assert_eq!(p, v, "k = {k}");
                }
            }
        }
    }
}
