//! The unorm8 bilinear lookup in one AVX-512 pass, sixteen lanes at a time: positions,
//! gathers, the 16-bit filter and the decoding (f32 or Q2.13) stay in registers, where
//! the three-pass path stores indices, weights and words per lane and zeroes its arrays
//! per call. Bit for bit the scalar reference, for the reasons the passes are:
//!
//! - the position is the same f32 multiply then subtract (no FMA), the projection the same
//!   selects; `round(256 x)` is `vcvtps2dq` under the default rounding (to nearest, ties
//!   to even), exact for `|256 x| < 2^22` (the lanes below [`SMALL`]; a group's other lanes
//!   are counted and redone by the caller);
//! - the wraps are the portable ones in vector form (mask; reciprocal, rounded, corrected
//!   once each way, clamped; clamp with weight 0 left of texel 0);
//! - the filter is the AVX-512 blend's, and the decodings are `decode_fma`'s and
//!   `decode_q`'s formulas.

use std::arch::x86_64::*;

use super::{PackedRgba8, SMALL, UNORM_LO};

/// Lane `(index, weight, small)` vectors of positions `x` on a side of `n` texels.
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn axis<const AXES: u8>(x: __m512, n: i32, inv: f32) -> (__m512i, __m512i, __mmask16) {
    let small = _mm512_cmp_ps_mask::<_CMP_LT_OQ>(_mm512_abs_ps(x), _mm512_set1_ps(SMALL));
    let t = _mm512_maskz_mul_ps(small, x, _mm512_set1_ps(256.0));
    let big = _mm512_cvtps_epi32(t);
    let i = _mm512_srai_epi32::<8>(big);
    let a = _mm512_and_si512(big, _mm512_set1_epi32(255));
    let nv = _mm512_set1_epi32(n);
    let last = _mm512_set1_epi32(n - 1);
    let zero = _mm512_setzero_si512();
    match AXES {
        0 => (_mm512_and_si512(i, last), a, small),
        1 => {
            let qf = _mm512_mul_ps(_mm512_cvtepi32_ps(i), _mm512_set1_ps(inv));
            let q = _mm512_cvtps_epi32(qf);
            let r = _mm512_sub_epi32(i, _mm512_mullo_epi32(q, nv));
            let neg = _mm512_cmplt_epi32_mask(r, zero);
            let r = _mm512_mask_add_epi32(r, neg, r, nv);
            let over = _mm512_cmpge_epi32_mask(r, nv);
            let r = _mm512_mask_sub_epi32(r, over, r, nv);
            (_mm512_max_epi32(_mm512_min_epi32(r, last), zero), a, small)
        }
        _ => {
            let left = _mm512_cmplt_epi32_mask(i, zero);
            let i = _mm512_max_epi32(_mm512_min_epi32(i, last), zero);
            (i, _mm512_mask_mov_epi32(a, left, zero), small)
        }
    }
}

/// `(p (256 - a) + q a + 128) >> 8` on 32 16-bit lanes, given `a7 = a << 7`: that is
/// `p + (((q - p) a + 128) >> 8)` (`p 256` divides out of the floor), and `vpmulhrsw`
/// of `q - p` (at most 255 in magnitude) and `a 2^7` (at most 32640) is
/// `((q - p) a 2^7 + 2^14) >> 15`, the same rounded quotient: two operations and the
/// subtraction instead of two products, two sums and a shift.
#[target_feature(enable = "avx512f,avx512bw")]
#[inline]
unsafe fn lerp16(p: __m512i, q: __m512i, a7: __m512i) -> __m512i {
    _mm512_add_epi16(p, _mm512_mulhrs_epi16(_mm512_sub_epi16(q, p), a7))
}

/// A lane's weight (an i32 of at most 255) as `a << 7` in each of its four 16-bit
/// channels, for the low and high unpacked halves.
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn spread(w: __m512i) -> (__m512i, __m512i) {
    let w = _mm512_slli_epi32::<7>(w);
    let w2 = _mm512_or_si512(w, _mm512_slli_epi32::<16>(w));
    (_mm512_unpacklo_epi32(w2, w2), _mm512_unpackhi_epi32(w2, w2))
}

#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn row(base: *const i64, k: __m512i) -> (__m512i, __m512i) {
    let lo = _mm512_i32gather_epi64::<4>(_mm512_castsi512_si256(k), base);
    let hi = _mm512_i32gather_epi64::<4>(_mm512_extracti64x4_epi64::<1>(k), base);
    let first = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
    let second = _mm512_setr_epi32(1, 3, 5, 7, 9, 11, 13, 15, 17, 19, 21, 23, 25, 27, 29, 31);
    (
        _mm512_permutex2var_epi32(lo, first, hi),
        _mm512_permutex2var_epi32(lo, second, hi),
    )
}

/// The four corners of sixteen lanes whose footprints fit a window of 16 texels by 3 rows
/// (`i` within 14 of the group's least, `j` within 1, every lane below [`SMALL`]): three
/// row loads and four `vpermt2d` instead of four gathers. Neighbouring fragments read
/// neighbouring texels, so most groups do; `None` for the others, and for a window that
/// would read past the padded texels.
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn window(
    level: &PackedRgba8,
    ii: __m512i,
    jj: __m512i,
    small: __mmask16,
) -> Option<[__m512i; 4]> {
    if small != 0xffff {
        return None;
    }
    // The window starts at lane 0's texel (a raster row runs left to right and up): every
    // lane's `i - i0` in 0..=14 and `j - j0` in 0..=1, as unsigned compares.
    let i0 = _mm_cvtsi128_si32(_mm512_castsi512_si128(ii));
    let j0 = _mm_cvtsi128_si32(_mm512_castsi512_si128(jj));
    let di = _mm512_sub_epi32(ii, _mm512_set1_epi32(i0));
    let dj = _mm512_sub_epi32(jj, _mm512_set1_epi32(j0));
    let inside = _mm512_cmple_epu32_mask(di, _mm512_set1_epi32(14))
        & _mm512_cmple_epu32_mask(dj, _mm512_set1_epi32(1));
    let pitch = level.pitch as usize;
    let start = j0 as usize * pitch + i0 as usize;
    if inside != 0xffff || start + 2 * pitch + 16 > level.texels.len() {
        return None;
    }
    let p = level.texels.as_ptr().add(start);
    let r0 = _mm512_loadu_si512(p as *const _);
    let r1 = _mm512_loadu_si512(p.add(pitch) as *const _);
    let r2 = _mm512_loadu_si512(p.add(2 * pitch) as *const _);
    let idx = _mm512_add_epi32(_mm512_slli_epi32::<4>(dj), di);
    let next = _mm512_add_epi32(idx, _mm512_set1_epi32(1));
    Some([
        _mm512_permutex2var_epi32(r0, idx, r1),
        _mm512_permutex2var_epi32(r0, next, r1),
        _mm512_permutex2var_epi32(r1, idx, r2),
        _mm512_permutex2var_epi32(r1, next, r2),
    ])
}

/// The `vpshufb` control taking byte `c` of each dword into its low byte (0x80: zero).
#[target_feature(enable = "avx512f")]
#[inline]
unsafe fn channel(c: usize) -> __m512i {
    let d = |k: u32| (0x8080_8000u32 | (4 * k + c as u32)) as i32;
    let (a, b, e, f) = (d(0), d(1), d(2), d(3));
    _mm512_setr_epi32(a, b, e, f, a, b, e, f, a, b, e, f, a, b, e, f)
}

/// The `vpermt2w` controls taking the filtered words of `rl` (indices 0..32) and `rh`
/// (32..64) to channel planes: channels 0 and 1 in the first vector, 2 and 3 in the
/// second, sixteen pixels each. Within a 128-bit lane `k`, `rl` holds pixels `4k` and
/// `4k + 1` as RGBA words, `rh` pixels `4k + 2` and `4k + 3`.
static PLANES: [[i16; 32]; 2] = planes();

const fn planes() -> [[i16; 32]; 2] {
    let mut t = [[0i16; 32]; 2];
    let mut e = 0;
    while e < 64 {
        let (c, p) = (e / 16, e % 16);
        let (k, r) = (p / 4, p % 4);
        let w = 8 * k + 4 * (r % 2) + c;
        t[e / 32][e % 32] = (if r < 2 { w } else { 32 + w }) as i16;
        e += 1;
    }
    t
}

/// The Q2.13 decodings of filtered bytes held in 16-bit lanes (`decode_q`'s formulas:
/// `32 r + ((r + 4) >> 3)` unsigned, at most 8192; `64 r + ((r + 2) >> 2) - 8192` signed,
/// `64 r` at most 16320: no lane overflows).
#[target_feature(enable = "avx512f,avx512bw")]
#[inline]
unsafe fn decode_q16(r: __m512i, signed: bool) -> __m512i {
    if signed {
        let f = _mm512_srli_epi16::<2>(_mm512_add_epi16(r, _mm512_set1_epi16(2)));
        let v = _mm512_add_epi16(_mm512_slli_epi16::<6>(r), f);
        _mm512_sub_epi16(v, _mm512_set1_epi16(8192))
    } else {
        let f = _mm512_srli_epi16::<3>(_mm512_add_epi16(r, _mm512_set1_epi16(4)));
        _mm512_add_epi16(_mm512_slli_epi16::<5>(r), f)
    }
}

/// Where the fused pass writes: the f32 or the Q2.13 channels of a batch.
pub(super) enum Sink<'a, const N: usize> {
    F32(&'a mut [[f32; N]; 4]),
    Q(&'a mut [[i16; N]; 4]),
}

impl<const N: usize> Sink<'_, N> {
    /// Lane `i` set to the decoded channels of the word `w` (the scalar decodings).
    pub(super) fn put(&mut self, i: usize, w: u32, signed: bool) {
        for c in 0..4 {
            let b = (w >> (8 * c)) & 255;
            match self {
                Sink::F32(out) => out[c][i] = super::decode(b, signed),
                Sink::Q(out) => out[c][i] = super::decode_q(b, signed),
            }
        }
    }
}

/// Lanes `0..n` sixteen at a time, the last group masked (lanes past `n` are neither read
/// nor written); returns how many lanes were at or beyond [`SMALL`] (written with garbage
/// for the caller to redo).
///
/// # Safety
/// AVX-512F, BW, AVX2 and FMA must be present, and `level` must `fit` its own size (so
/// every index the positions make, at most `(h - 1) pitch + w - 1`, reads inside it).
#[target_feature(enable = "avx2,fma,avx512f,avx512bw")]
pub(super) unsafe fn sample<const N: usize, const AXES: u8>(
    level: &PackedRgba8,
    signed: bool,
    coords: [&[f32; N]; 4],
    n: usize,
    sink: &mut Sink<'_, N>,
) -> u32 {
    let base = level.texels.as_ptr() as *const i64;
    let (wi, hi) = (level.width as i32, level.height as i32);
    let (wf, hf) = (
        _mm512_set1_ps(level.width as f32),
        _mm512_set1_ps(level.height as f32),
    );
    let (iw, ih) = (1.0 / level.width as f32, 1.0 / level.height as f32);
    let pitch = _mm512_set1_epi32(level.pitch as i32);
    let half = _mm512_set1_ps(0.5);
    let inf = _mm512_set1_ps(f32::INFINITY);
    let z = _mm512_setzero_si512();
    let [s, t, _, q] = coords;
    let mut far = 0u32;
    let mut i = 0;
    let n = n.min(N);
    while i < n {
        let live: __mmask16 = if n - i >= 16 {
            0xffff
        } else {
            (1u16 << (n - i)) - 1
        };
        let (mut u, mut v) = (
            _mm512_maskz_loadu_ps(live, s.as_ptr().add(i)),
            _mm512_maskz_loadu_ps(live, t.as_ptr().add(i)),
        );
        // The projective divide where q asks for it; groups without such a lane (q = 1
        // from `uv`) skip the divisions.
        let qv = _mm512_maskz_loadu_ps(live, q.as_ptr().add(i));
        let finite = _mm512_cmp_ps_mask::<_CMP_LT_OQ>(_mm512_abs_ps(qv), inf);
        let nonzero = _mm512_cmp_ps_mask::<_CMP_NEQ_UQ>(qv, _mm512_setzero_ps());
        let not_one = _mm512_cmp_ps_mask::<_CMP_NEQ_UQ>(qv, _mm512_set1_ps(1.0));
        let divide = finite & nonzero & not_one & live;
        if divide != 0 {
            u = _mm512_mask_div_ps(u, divide, u, qv);
            v = _mm512_mask_div_ps(v, divide, v, qv);
        }
        let fu = _mm512_cmp_ps_mask::<_CMP_LT_OQ>(_mm512_abs_ps(u), inf);
        let fv = _mm512_cmp_ps_mask::<_CMP_LT_OQ>(_mm512_abs_ps(v), inf);
        let (u, v) = (_mm512_maskz_mov_ps(fu, u), _mm512_maskz_mov_ps(fv, v));
        let x = _mm512_sub_ps(_mm512_mul_ps(u, wf), half);
        let y = _mm512_sub_ps(_mm512_mul_ps(v, hf), half);
        let (ii, ax, sx) = axis::<AXES>(x, wi, iw);
        let (jj, ay, sy) = axis::<AXES>(y, hi, ih);
        let small = sx & sy;
        far += (!small & live).count_ones();
        let [t00, t10, t01, t11] = match window(level, ii, jj, small) {
            Some(t) => t,
            None => {
                let k = _mm512_maskz_add_epi32(small, _mm512_mullo_epi32(jj, pitch), ii);
                let (t00, t10) = row(base, k);
                let (t01, t11) = row(base, _mm512_add_epi32(k, pitch));
                [t00, t10, t01, t11]
            }
        };
        let (xl, xh) = spread(ax);
        let (yl, yh) = spread(ay);
        let (l00, l10) = (_mm512_unpacklo_epi8(t00, z), _mm512_unpacklo_epi8(t10, z));
        let (l01, l11) = (_mm512_unpacklo_epi8(t01, z), _mm512_unpacklo_epi8(t11, z));
        let (h00, h10) = (_mm512_unpackhi_epi8(t00, z), _mm512_unpackhi_epi8(t10, z));
        let (h01, h11) = (_mm512_unpackhi_epi8(t01, z), _mm512_unpackhi_epi8(t11, z));
        let rl = lerp16(lerp16(l00, l10, xl), lerp16(l01, l11, xl), yl);
        let rh = lerp16(lerp16(h00, h10, xh), lerp16(h01, h11, xh), yh);
        match sink {
            Sink::Q(out) => {
                // Decoded in the 16-bit lanes the filter left them in (every Q2.13 value
                // fits), then two `vpermt2w` take the interleaved RGBA words of `rl`
                // (pixels 4k, 4k + 1 of each 128-bit lane) and `rh` (4k + 2, 4k + 3) to
                // channel planes, two per vector.
                let (ql, qh) = (decode_q16(rl, signed), decode_q16(rh, signed));
                let idx = PLANES.as_ptr() as *const __m512i;
                let p01 = _mm512_permutex2var_epi16(ql, _mm512_loadu_si512(idx.cast()), qh);
                let p23 = _mm512_permutex2var_epi16(ql, _mm512_loadu_si512(idx.add(1).cast()), qh);
                let m = live as u32;
                let hi = |v: __m512i| _mm512_castsi256_si512(_mm512_extracti64x4_epi64::<1>(v));
                _mm512_mask_storeu_epi16(out[0].as_mut_ptr().add(i), m, p01);
                _mm512_mask_storeu_epi16(out[1].as_mut_ptr().add(i), m, hi(p01));
                _mm512_mask_storeu_epi16(out[2].as_mut_ptr().add(i), m, p23);
                _mm512_mask_storeu_epi16(out[3].as_mut_ptr().add(i), m, hi(p23));
            }
            Sink::F32(out) => {
                let words = _mm512_packus_epi16(rl, rh);
                for c in 0..4 {
                    // Byte `c` of each dword, zero-extended (`vpshufb`, -1 selects zero).
                    let ch = _mm512_shuffle_epi8(words, channel(c));
                    let cf = _mm512_cvtepi32_ps(ch);
                    let lo = _mm512_mul_ps(cf, _mm512_set1_ps(UNORM_LO));
                    let f = _mm512_fmadd_ps(cf, _mm512_set1_ps(1.0 / 255.0), lo);
                    let f = if signed {
                        _mm512_sub_ps(_mm512_mul_ps(f, _mm512_set1_ps(2.0)), _mm512_set1_ps(1.0))
                    } else {
                        f
                    };
                    _mm512_mask_storeu_ps(out[c].as_mut_ptr().add(i), live, f);
                }
            }
        }
        i += 16;
    }
    far
}
