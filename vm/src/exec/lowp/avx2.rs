//! Kernels the auto-vectoriser does not find (`pmulhrsw`, `pmulhw` + `pmullw`), for the
//! AVX2 copy of the batch loop; the same results as the portable ones, lane by lane.

use super::q13::{QLane, ONE};
use std::arch::x86_64::*;

/// As [`super::kernels::mul_q13`].
#[target_feature(enable = "avx2")]
#[inline]
pub unsafe fn mul_q13(dst: &mut QLane, a: &QLane, b: &QLane) {
    let n = dst.len() / 16 * 16;
    for j in (0..n).step_by(16) {
        // SAFETY: j + 16 <= len of all three arrays; unaligned loads and stores.
        let x = _mm256_loadu_si256(a.as_ptr().add(j).cast());
        let y = _mm256_loadu_si256(b.as_ptr().add(j).cast());
        let x2 = _mm256_adds_epi16(x, x);
        let x4 = _mm256_adds_epi16(x2, x2);
        _mm256_storeu_si256(dst.as_mut_ptr().add(j).cast(), _mm256_mulhrs_epi16(x4, y));
    }
    for j in n..dst.len() {
        dst[j] = super::kernels::mulhrs(a[j].saturating_mul(4), b[j]);
    }
}

/// The output rule and the store: pixel `i` of `out` is
/// `dequantize(clamp(lanes[c][i], 0, ONE))` for c = 0..4, as the portable loop
/// computes it. Eight pixels at a time: clamp in i16, interleave to RGBA, widen,
/// convert (exact) and scale by 2^-13 (exact).
#[target_feature(enable = "avx2")]
#[inline]
pub unsafe fn store_rgba(lanes: [&QLane; 4], out: &mut [[f32; 4]]) {
    let n = out.len().min(crate::exec::BATCH) / 8 * 8;
    let (zero, one) = (_mm_setzero_si128(), _mm_set1_epi16(ONE));
    let scale = _mm256_set1_ps(1.0 / ONE as f32);
    let load = |l: &QLane, j: usize| {
        // SAFETY: j + 8 <= BATCH.
        let v = _mm_loadu_si128(l.as_ptr().add(j).cast());
        _mm_min_epi16(_mm_max_epi16(v, zero), one)
    };
    for j in (0..n).step_by(8) {
        let (r, g, b, a) = (
            load(lanes[0], j),
            load(lanes[1], j),
            load(lanes[2], j),
            load(lanes[3], j),
        );
        let (rg0, rg1) = (_mm_unpacklo_epi16(r, g), _mm_unpackhi_epi16(r, g));
        let (ba0, ba1) = (_mm_unpacklo_epi16(b, a), _mm_unpackhi_epi16(b, a));
        let px = [
            _mm_unpacklo_epi32(rg0, ba0),
            _mm_unpackhi_epi32(rg0, ba0),
            _mm_unpacklo_epi32(rg1, ba1),
            _mm_unpackhi_epi32(rg1, ba1),
        ];
        for (k, p) in px.into_iter().enumerate() {
            let f = _mm256_mul_ps(_mm256_cvtepi32_ps(_mm256_cvtepi16_epi32(p)), scale);
            // SAFETY: pixels j + 2k and j + 2k + 1 are in `out` (j + 8 <= n).
            _mm256_storeu_ps(out.as_mut_ptr().add(j + 2 * k).cast(), f);
        }
    }
    for (i, px) in out.iter_mut().enumerate().take(crate::exec::BATCH).skip(n) {
        *px = lanes.map(|l| super::q13::dequantize(l[i].clamp(0, ONE)));
    }
}

/// As [`super::kernels::mul_narrow`], for `5 <= k <= 15`.
#[target_feature(enable = "avx2")]
#[inline]
pub unsafe fn mul_narrow(k: u32, dst: &mut QLane, a: &QLane, b: &QLane) {
    let lim = 1i16 << (k - 3);
    let (lo_hi, hi_hi) = (_mm256_set1_epi16(-lim - 1), _mm256_set1_epi16(lim));
    let (m1, p1) = (_mm256_set1_epi16(-ONE), _mm256_set1_epi16(ONE));
    let one = _mm256_set1_epi16(1);
    let up = _mm_cvtsi32_si128(16 - k as i32);
    let down = _mm_cvtsi32_si128(k as i32);
    let down1 = _mm_cvtsi32_si128(k as i32 - 1);
    let n = dst.len() / 16 * 16;
    for j in (0..n).step_by(16) {
        // SAFETY: as in `mul_q13`.
        let x = _mm256_loadu_si256(a.as_ptr().add(j).cast());
        let y = _mm256_loadu_si256(b.as_ptr().add(j).cast());
        let hi = _mm256_min_epi16(_mm256_max_epi16(_mm256_mulhi_epi16(x, y), lo_hi), hi_hi);
        let lo = _mm256_mullo_epi16(x, y);
        let q = _mm256_or_si256(_mm256_sll_epi16(hi, up), _mm256_srl_epi16(lo, down));
        let r = _mm256_add_epi16(q, _mm256_and_si256(_mm256_srl_epi16(lo, down1), one));
        let r = _mm256_min_epi16(_mm256_max_epi16(r, m1), p1);
        _mm256_storeu_si256(dst.as_mut_ptr().add(j).cast(), r);
    }
    let rest = n..dst.len();
    if !rest.is_empty() {
        let mut tail = [0i16; crate::exec::BATCH];
        super::kernels::mul_narrow(k, &mut tail, a, b);
        dst[rest.clone()].copy_from_slice(&tail[rest]);
    }
}
