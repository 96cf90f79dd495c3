//! lowp's kernels in AVX-512BW: 32 i16 lanes per instruction, twice the AVX2 copy's 16.
//!
//! Each kernel is a lane-for-lane transcription of a portable definition in [`super`],
//! with the x86 instruction whose semantics *are* that definition:
//!
//! * i16 `saturating_add` / `saturating_sub` are `vpaddsw` / `vpsubsw`; `min` / `max`
//!   are `vpminsw` / `vpmaxsw`; `saturating_neg(x)` is `0 -sat x`; `saturating_abs(x)` is
//!   `max(x, 0 -sat x)` (`vpabsw` would leave `i16::MIN` as it is, Rust saturates it);
//!   comparisons are the signed `vpcmpw` predicates into a mask, `ONE` where set.
//! * `finish_narrow`'s clamp-then-`<< s` is `vpmaxsw`, `vpminsw`, `vpsllw` (the clamped
//!   value fits in i16 after the shift, so the wrapping `<<` never wraps).
//! * `mul_q13`, `mul_narrow`: the AVX2 kernels' instructions at twice the width
//!   (`vpmulhrsw`, `vpmulhw` + `vpmullw`), proofs at the portable definitions.
//! * [`super::quantize_lanes`]: `clamp(x * 2^13)` is `minps(t, 2^13)` then `maxps(., -2^13)` in
//!   the scalar code's operand order, a NaN `x` zeroed through the ordered-compare mask,
//!   and the round-to-nearest-even of the magic-number addition is `vcvtps2dq` under the
//!   default rounding mode (exact for |t| <= 2^13); `vpmovdw` truncates values that fit.
//!
//! Tails of a batch whose width is not a multiple of 32 (a `TEXSHADE_BATCH` build) run
//! the portable definition. Tests at the end compare every kernel with the portable one
//! on special values (the i16 ends, 0, +-1, the clamp bounds and their neighbours).
//!
//! # Safety
//!
//! Every function here executes AVX-512F and AVX-512BW instructions: call them only from
//! [`super::LowpVm`]'s AVX-512 batch loop, which runs only where both were detected, or
//! after checking [`available`].

use std::arch::x86_64::*;

use super::kernels::QOp;
use super::lanes::{Narrow, NarrowLanes};
use super::q13::{QLane, ONE};
use crate::exec::BATCH;
use crate::ops::Cmp;

/// 32 i16 lanes per vector.
const W: usize = 32;

/// Whether this CPU runs the kernels (AVX-512F and AVX-512BW).
pub fn available() -> bool {
    std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx512bw")
}

#[inline(always)]
unsafe fn ld(l: &QLane, j: usize) -> __m512i {
    // SAFETY (callers): j + W <= BATCH, the length of every lane array.
    _mm512_loadu_si512(l.as_ptr().add(j).cast())
}

#[inline(always)]
unsafe fn st(l: &mut QLane, j: usize, v: __m512i) {
    _mm512_storeu_si512(l.as_mut_ptr().add(j).cast(), v)
}

/// Where the lanes past the last whole vector start.
const N: usize = BATCH / W * W;

/// 32 i16 lanes of AVX-512BW. A value exists only where AVX-512F and AVX-512BW do
/// ([`Narrow`]).
#[derive(Clone, Copy)]
struct I16x32(__m512i);

// SAFETY: each method is one or a few AVX-512F/BW instructions, and a value exists only
// where they do: the constructors are reached from `exec_narrow`, whose caller promises
// the features. (Likewise the `unsafe` blocks below: each holds a `Self`.)
unsafe impl Narrow for I16x32 {
    const LANES: usize = W;
    /// The clamp's bounds and the shift count.
    type Finish = (__m512i, __m512i, __m128i);
    #[inline(always)]
    unsafe fn load(l: &QLane, at: usize) -> Self {
        I16x32(ld(l, at))
    }
    #[inline(always)]
    unsafe fn store(self, l: &mut QLane, at: usize) {
        st(l, at, self.0)
    }
    #[inline(always)]
    unsafe fn finish_of(lo: i16, hi: i16, s: u32) -> Self::Finish {
        (
            _mm512_set1_epi16(lo),
            _mm512_set1_epi16(hi),
            _mm_cvtsi32_si128(s as i32),
        )
    }
    #[inline(always)]
    fn finish(self, (lo, hi, count): Self::Finish) -> Self {
        // SAFETY: `self` exists, so AVX-512BW does.
        unsafe {
            let r = _mm512_min_epi16(_mm512_max_epi16(self.0, lo), hi);
            I16x32(_mm512_sll_epi16(r, count))
        }
    }
    #[inline(always)]
    fn add_sat(self, b: Self) -> Self {
        // SAFETY: as in `finish`.
        unsafe { I16x32(_mm512_adds_epi16(self.0, b.0)) }
    }
    #[inline(always)]
    fn sub_sat(self, b: Self) -> Self {
        // SAFETY: as in `finish`.
        unsafe { I16x32(_mm512_subs_epi16(self.0, b.0)) }
    }
    #[inline(always)]
    fn neg_sat(self) -> Self {
        // SAFETY: as in `finish`.
        unsafe { I16x32(_mm512_subs_epi16(_mm512_setzero_si512(), self.0)) }
    }
    #[inline(always)]
    fn abs_sat(self) -> Self {
        // SAFETY: as in `finish`.
        unsafe {
            let neg = _mm512_subs_epi16(_mm512_setzero_si512(), self.0);
            I16x32(_mm512_max_epi16(self.0, neg))
        }
    }
    #[inline(always)]
    fn min(self, b: Self) -> Self {
        // SAFETY: as in `finish`.
        unsafe { I16x32(_mm512_min_epi16(self.0, b.0)) }
    }
    #[inline(always)]
    fn max(self, b: Self) -> Self {
        // SAFETY: as in `finish`.
        unsafe { I16x32(_mm512_max_epi16(self.0, b.0)) }
    }
    #[inline(always)]
    fn cmp(self, b: Self, c: Cmp) -> Self {
        let (x, y) = (self.0, b.0);
        // SAFETY: as in `finish`.
        unsafe {
            let k = match c {
                Cmp::Lt => _mm512_cmplt_epi16_mask(x, y),
                Cmp::Le => _mm512_cmple_epi16_mask(x, y),
                Cmp::Gt => _mm512_cmpgt_epi16_mask(x, y),
                Cmp::Ge => _mm512_cmpge_epi16_mask(x, y),
                Cmp::Eq => _mm512_cmpeq_epi16_mask(x, y),
                Cmp::Ne => _mm512_cmpneq_epi16_mask(x, y),
            };
            I16x32(_mm512_maskz_mov_epi16(k, _mm512_set1_epi16(ONE)))
        }
    }
    #[inline(always)]
    fn select(self, b: Self, m: Self) -> Self {
        // SAFETY: as in `finish`.
        unsafe {
            let on = _mm512_cmpgt_epi16_mask(m.0, _mm512_setzero_si512());
            I16x32(_mm512_mask_blend_epi16(on, b.0, self.0))
        }
    }
}

/// As [`super::kernels::exec_narrow`]: the table's i16 function on 32 lanes.
#[target_feature(enable = "avx512f,avx512bw")]
#[inline]
pub unsafe fn exec_narrow(op: &QOp, dst: &mut QLane, a: &QLane, b: &QLane, c: &QLane) {
    // SAFETY: the caller promised AVX-512F/BW; W divides N <= BATCH.
    op.op
        .lowp_narrow::<I16x32, _>(NarrowLanes::<I16x32, N>::new(op, dst, [a, b, c]));
    if N < BATCH {
        let mut tail = [0i16; BATCH];
        super::kernels::exec_narrow(op, &mut tail, a, b, c);
        dst[N..].copy_from_slice(&tail[N..]);
    }
}

/// As [`super::kernels::mul_q13`].
#[target_feature(enable = "avx512f,avx512bw")]
#[inline]
pub unsafe fn mul_q13(dst: &mut QLane, a: &QLane, b: &QLane) {
    for j in (0..N).step_by(W) {
        let x = ld(a, j);
        let x2 = _mm512_adds_epi16(x, x);
        let x4 = _mm512_adds_epi16(x2, x2);
        st(dst, j, _mm512_mulhrs_epi16(x4, ld(b, j)));
    }
    if N < BATCH {
        let mut tail = [0i16; BATCH];
        super::kernels::mul_q13(&mut tail, a, b);
        dst[N..].copy_from_slice(&tail[N..]);
    }
}

/// As [`super::kernels::mul_narrow`], for `5 <= k <= 15`.
#[target_feature(enable = "avx512f,avx512bw")]
#[inline]
pub unsafe fn mul_narrow(k: u32, dst: &mut QLane, a: &QLane, b: &QLane) {
    let lim = 1i16 << (k - 3);
    let (lo_hi, hi_hi) = (_mm512_set1_epi16(-lim - 1), _mm512_set1_epi16(lim));
    let (m1, p1) = (_mm512_set1_epi16(-ONE), _mm512_set1_epi16(ONE));
    let one = _mm512_set1_epi16(1);
    let up = _mm_cvtsi32_si128(16 - k as i32);
    let down = _mm_cvtsi32_si128(k as i32);
    let down1 = _mm_cvtsi32_si128(k as i32 - 1);
    for j in (0..N).step_by(W) {
        let (x, y) = (ld(a, j), ld(b, j));
        let hi = _mm512_min_epi16(_mm512_max_epi16(_mm512_mulhi_epi16(x, y), lo_hi), hi_hi);
        let lo = _mm512_mullo_epi16(x, y);
        let q = _mm512_or_si512(_mm512_sll_epi16(hi, up), _mm512_srl_epi16(lo, down));
        let r = _mm512_add_epi16(q, _mm512_and_si512(_mm512_srl_epi16(lo, down1), one));
        st(dst, j, _mm512_min_epi16(_mm512_max_epi16(r, m1), p1));
    }
    if N < BATCH {
        let mut tail = [0i16; BATCH];
        super::kernels::mul_narrow(k, &mut tail, a, b);
        dst[N..].copy_from_slice(&tail[N..]);
    }
}

/// As [`super::avx2::store_rgba`] (the output rule, `dequantize(clamp(q, 0, ONE))` per
/// component, and the interleave), sixteen pixels at a time: clamp in i16, two `vpermt2w`
/// interleave the four channels' words to RGBA, then widen, convert (exact) and scale by
/// 2^-13 (exact) four pixels per 512-bit store. The last `len % 16` pixels as the portable
/// loop.
#[target_feature(enable = "avx512f,avx512bw")]
#[inline]
pub unsafe fn store_rgba(lanes: [&QLane; 4], out: &mut [[f32; 4]]) {
    let len = out.len().min(BATCH);
    let n = len / 16 * 16;
    let (zero, one) = (_mm256_setzero_si256(), _mm256_set1_epi16(ONE));
    let scale = _mm512_set1_ps(1.0 / ONE as f32);
    let idx = RGBA.as_ptr() as *const __m512i;
    let (lo, hi) = (
        _mm512_loadu_si512(idx.cast()),
        _mm512_loadu_si512(idx.add(1).cast()),
    );
    let load = |l: &QLane, j: usize| {
        // SAFETY: j + 16 <= BATCH.
        let v = _mm256_loadu_si256(l.as_ptr().add(j).cast());
        _mm256_min_epi16(_mm256_max_epi16(v, zero), one)
    };
    for j in (0..n).step_by(16) {
        let rg =
            _mm512_inserti64x4::<1>(_mm512_castsi256_si512(load(lanes[0], j)), load(lanes[1], j));
        let ba =
            _mm512_inserti64x4::<1>(_mm512_castsi256_si512(load(lanes[2], j)), load(lanes[3], j));
        // Words 4p + c: pixels 0..8 of the group in the first, 8..16 in the second.
        let halves = [
            _mm512_permutex2var_epi16(rg, lo, ba),
            _mm512_permutex2var_epi16(rg, hi, ba),
        ];
        for (h, v) in halves.into_iter().enumerate() {
            for (k, w) in [_mm512_castsi512_si256(v), _mm512_extracti64x4_epi64::<1>(v)]
                .into_iter()
                .enumerate()
            {
                let f = _mm512_mul_ps(_mm512_cvtepi32_ps(_mm512_cvtepi16_epi32(w)), scale);
                // SAFETY: pixels j + 8h + 4k .. + 4 are in `out` (j + 16 <= n).
                _mm512_storeu_ps(out.as_mut_ptr().add(j + 8 * h + 4 * k).cast(), f);
            }
        }
    }
    for (i, px) in out.iter_mut().enumerate().take(len).skip(n) {
        *px = lanes.map(|l| super::q13::dequantize(l[i].clamp(0, ONE)));
    }
}

/// The `vpermt2w` controls of [`store_rgba`]: word `4p + c` of the interleaved pixels is
/// channel `c` of pixel `p` (R at `p`, G at `16 + p` of the first operand, B and A at
/// `32 + p` and `48 + p` of the second), pixels 0..8 then 8..16.
static RGBA: [[i16; 32]; 2] = rgba();

const fn rgba() -> [[i16; 32]; 2] {
    let mut t = [[0i16; 32]; 2];
    let mut e = 0;
    while e < 64 {
        let (p, c) = (e / 4, e % 4);
        t[e / 32][e % 32] = (16 * c + p) as i16;
        e += 1;
    }
    t
}

/// As [`super::quantize`] on every lane of `src`, 16 at a time.
#[target_feature(enable = "avx512f,avx512bw")]
#[inline]
pub unsafe fn quantize_lane(src: &[f32; BATCH], dst: &mut QLane) {
    const LIM: f32 = ONE as f32;
    let (lim, nlim) = (_mm512_set1_ps(LIM), _mm512_set1_ps(-LIM));
    let n = BATCH / 16 * 16;
    for j in (0..n).step_by(16) {
        // SAFETY: j + 16 <= BATCH.
        let x = _mm512_loadu_ps(src.as_ptr().add(j));
        let ordered = _mm512_cmp_ps_mask::<_CMP_ORD_Q>(x, x);
        let t = _mm512_max_ps(_mm512_min_ps(_mm512_mul_ps(x, lim), lim), nlim);
        let q = _mm512_maskz_cvtps_epi32(ordered, t);
        _mm256_storeu_si256(dst.as_mut_ptr().add(j).cast(), _mm512_cvtepi32_epi16(q));
    }
    for j in n..BATCH {
        dst[j] = super::quantize(src[j]);
    }
}

#[cfg(test)]
mod tests {
    use super::super::kernels::{
        exec_narrow as portable_narrow, mul_narrow as portable_mul_narrow,
    };
    use super::*;
    use crate::exec::load::{Finish, LaneOp};
    use crate::ops::ScalarOp;
    use crate::value::Shift;

    /// The i16 values where the definitions could part: the ends and their neighbours,
    /// zero, the clamp bounds +-ONE and their neighbours, the shifted bounds.
    const SPECIAL: [i16; 16] = [
        i16::MIN,
        i16::MIN + 1,
        i16::MAX,
        i16::MAX - 1,
        0,
        1,
        -1,
        ONE,
        -ONE,
        ONE + 1,
        -ONE - 1,
        ONE - 1,
        -ONE + 1,
        ONE / 2,
        -ONE / 256,
        3 * ONE + 5,
    ];

    /// Lane `i` of batch `k` holds special triple `k * BATCH + i`, then pseudo-random
    /// values once the triples run out.
    fn lanes(batch: usize) -> [QLane; 3] {
        let n = SPECIAL.len();
        let mut x = 0x2545_f491u32 ^ batch as u32;
        let mut out = [[0i16; BATCH]; 3];
        for i in 0..BATCH {
            let t = batch * BATCH + i;
            for (v, l) in out.iter_mut().enumerate() {
                l[i] = if t < n * n * n {
                    SPECIAL[(t / n.pow(v as u32)) % n]
                } else {
                    x ^= x << 13;
                    x ^= x >> 17;
                    x ^= x << 5;
                    x as i16
                };
            }
        }
        out
    }

    #[test]
    fn every_avx512_kernel_gives_the_portable_bits() {
        if !available() {
            return;
        }
        let batches = SPECIAL.len().pow(3).div_ceil(BATCH) + 4;
        let finishes = [Finish::Raw, Finish::Clamp]
            .into_iter()
            .chain((-8..=8).map(|s| Finish::Scale(Shift::new(s).unwrap().factor())));
        for fin in finishes {
            // Mad is never narrow (`QOp::new`): the loop tests nothing for it.
            for op in ScalarOp::ALL {
                let q = QOp::new(&LaneOp {
                    op,
                    finish: fin,
                    dst: 4,
                    src: [1, 2, 3],
                });
                for batch in 0..batches {
                    let [a, b, c] = lanes(batch);
                    let (mut want, mut got) = ([0i16; BATCH], [0i16; BATCH]);
                    if q.narrow {
                        portable_narrow(&q, &mut want, &a, &b, &c);
                        // SAFETY: `available` checked.
                        unsafe { exec_narrow(&q, &mut got, &a, &b, &c) };
                        assert_eq!(got, want, "{op:?} {fin:?} batch {batch}");
                    }
                    if q.narrow_mul {
                        portable_mul_narrow(q.k, &mut want, &a, &b);
                        // SAFETY: as above.
                        unsafe { mul_narrow(q.k, &mut got, &a, &b) };
                        assert_eq!(got, want, "mul_narrow {fin:?} batch {batch}");
                    }
                }
            }
        }
        // mul_q13's domain: operands in [-ONE, ONE]; every a against a spread of b.
        let bs = (-ONE..=ONE)
            .step_by(7)
            .chain([-ONE, -ONE + 1, -1, 0, 1, ONE - 1, ONE]);
        let a_all: Vec<i16> = (-ONE..=ONE).collect();
        for b in bs {
            for chunk in a_all.chunks(BATCH) {
                let mut a = [0i16; BATCH];
                a[..chunk.len()].copy_from_slice(chunk);
                let bl = [b; BATCH];
                let (mut want, mut got) = ([0i16; BATCH], [0i16; BATCH]);
                super::super::kernels::mul_q13(&mut want, &a, &bl);
                // SAFETY: as above.
                unsafe { mul_q13(&mut got, &a, &bl) };
                assert_eq!(got, want, "mul_q13 b = {b}");
            }
        }
    }

    /// Every 997th f32 bit pattern, and the specials (NaNs, infinities, zeros, the
    /// clamp bounds' neighbours, exact ties of the grid).
    #[test]
    fn the_avx512_conversion_is_quantize() {
        if !available() {
            return;
        }
        let specials = [
            f32::NAN,
            -f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            0.0,
            -0.0,
            1e-40,
            -1e-40,
            1.5 / ONE as f32,
            2.5 / ONE as f32,
            -2.5 / ONE as f32,
            3.0e38,
        ];
        let ends = [1.0f32, -1.0].into_iter().flat_map(|e| {
            let b = e.to_bits();
            [b - 1, b, b + 1].map(f32::from_bits)
        });
        let xs: Vec<f32> = (0..=u32::MAX)
            .step_by(997)
            .map(f32::from_bits)
            .chain(specials)
            .chain(ends)
            .collect();
        for chunk in xs.chunks(BATCH) {
            let mut src = [0.0f32; BATCH];
            src[..chunk.len()].copy_from_slice(chunk);
            let want: QLane = src.map(super::super::quantize);
            let mut got = [0i16; BATCH];
            // SAFETY: `available` checked.
            unsafe { quantize_lane(&src, &mut got) };
            assert_eq!(got, want, "{:?}", &src[..4]);
        }
    }
}
