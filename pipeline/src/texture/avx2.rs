//! The AVX2 copy's gather-free windows ([`super::simd::Isa::window_f32`],
//! [`super::simd::Isa::window_row`], [`super::simd::Isa::plane_window`] of
//! [`super::simd::Avx2`], and the tuned power-of-two RGBA8 path of [`super::lanes`]):
//! where the eight lanes of a group read neighbouring texels, a few 256-bit row loads and
//! one `vpermps`/`vpermd` per value replace the gathers (AVX2 has no two-source permute,
//! so a window wider than eight values is two loads, two permutes and a blend). Every value
//! is copied, never computed, so the results are the gathers' bits; the sweeps (`sweep`)
//! run them against the reference on edges, wraps, non-finite and huge coordinates, lanes
//! that leave the window and partial groups. Measurements: docs/perf.md, "The AVX2 copy,
//! session 8".

// Channels and lanes index several arrays at once.
#![allow(clippy::needless_range_loop)]

use super::simd::{F32_WINDOW, ROW_WINDOW};
use std::arch::x86_64::*;

/// Groups each window copied (f32 texels, row words, mip planes): the sweeps check that
/// the AVX2 windows ran, not only that the results match.
#[cfg(test)]
pub(super) static HITS: [std::sync::atomic::AtomicUsize; 3] = [
    std::sync::atomic::AtomicUsize::new(0),
    std::sync::atomic::AtomicUsize::new(0),
    std::sync::atomic::AtomicUsize::new(0),
];

#[cfg(test)]
fn hit(k: usize) {
    HITS[k].fetch_add(1, std::sync::atomic::Ordering::Relaxed);
}

/// How many groups window `k` of [`HITS`] has copied so far.
#[cfg(test)]
pub(super) fn hits(k: usize) -> usize {
    HITS[k].load(std::sync::atomic::Ordering::Relaxed)
}

/// Bit `l` set where lane `l` of the mask `m` is set.
#[inline(always)]
unsafe fn lanes(m: __m256i) -> u32 {
    _mm256_movemask_ps(_mm256_castsi256_ps(m)) as u32
}

/// The lanes whose `d`, unsigned, is at most `max`.
#[inline(always)]
unsafe fn within(d: __m256i, max: i32) -> u32 {
    lanes(_mm256_cmpeq_epi32(
        _mm256_min_epu32(d, _mm256_set1_epi32(max)),
        d,
    ))
}

/// Lane `l` (below 8) of `v`.
#[inline(always)]
unsafe fn lane(v: __m256i, l: u32) -> i32 {
    if l == 0 {
        return _mm256_cvtsi256_si32(v);
    }
    _mm256_cvtsi256_si32(_mm256_permutevar8x32_epi32(v, _mm256_set1_epi32(l as i32)))
}

/// All ones in the lanes whose bit is set in `live`.
#[inline(always)]
unsafe fn live_lanes(live: u32) -> __m256i {
    let bit = _mm256_setr_epi32(1, 2, 4, 8, 16, 32, 64, 128);
    _mm256_cmpeq_epi32(_mm256_and_si256(_mm256_set1_epi32(live as i32), bit), bit)
}

/// The smallest lane of `v`.
#[inline(always)]
unsafe fn min_lane(v: __m256i) -> i32 {
    let x = _mm_min_epi32(_mm256_castsi256_si128(v), _mm256_extracti128_si256::<1>(v));
    let x = _mm_min_epi32(x, _mm_shuffle_epi32::<0b01_00_11_10>(x));
    let x = _mm_min_epi32(x, _mm_shuffle_epi32::<0b10_11_00_01>(x));
    _mm_cvtsi128_si32(x)
}

/// `window[k]` per lane from the sixteen values at `p` (`k` below 16): two loads, a
/// `vpermps` of each and a blend on `k > 7`.
#[inline(always)]
unsafe fn pick16(p: *const f32, k: __m256i, high: __m256i) -> __m256 {
    let (a, b) = (_mm256_loadu_ps(p), _mm256_loadu_ps(p.add(8)));
    _mm256_blendv_ps(
        _mm256_permutevar8x32_ps(a, k),
        _mm256_permutevar8x32_ps(b, k),
        _mm256_castsi256_ps(high),
    )
}

/// [`super::simd::Isa::window_row`] of the AVX2 copy: words `cb..cb + 16` of the row (`cb
/// = i of lane 0 - 4`, clamped into the row: `cb + 16 <= pitch`) as two loads, and per
/// lane a `vpermd` of each and a blend.
#[inline(always)]
pub(super) unsafe fn window_row(
    words: *const u32,
    pitch: i32,
    i: __m256i,
    j: __m256i,
) -> Option<__m256i> {
    const SPAN: i32 = ROW_WINDOW as i32;
    if pitch < SPAN {
        return None;
    }
    let c0 = _mm256_cvtsi256_si32(i);
    let r0 = _mm256_cvtsi256_si32(j);
    let cb = (c0 - 4).clamp(0, pitch - SPAN);
    let d = _mm256_sub_epi32(i, _mm256_set1_epi32(cb));
    let same_row = lanes(_mm256_cmpeq_epi32(j, _mm256_set1_epi32(r0)));
    if within(d, SPAN - 1) & same_row != 0xff {
        return None;
    }
    let row = words.add(r0 as usize * pitch as usize + cb as usize) as *const __m256i;
    let (a, b) = (_mm256_loadu_si256(row), _mm256_loadu_si256(row.add(1)));
    let high = _mm256_cmpgt_epi32(d, _mm256_set1_epi32(7));
    #[cfg(test)]
    hit(1);
    Some(_mm256_blendv_epi8(
        _mm256_permutevar8x32_epi32(a, d),
        _mm256_permutevar8x32_epi32(b, d),
        high,
    ))
}

/// The eight `[f32; 4]` texels at `p` as four channel vectors, texel `t` of the window in
/// lane `(t >> 1) + 4 (t & 1)` ([`slot`]): four 256-bit loads of two texels each and an
/// in-lane 4x4 transpose (eight shuffles; an in-order result would take eight more
/// inserts, where [`slot`] costs three integer operations per index vector shared by both
/// rows).
#[inline(always)]
unsafe fn channels(p: *const f32) -> [__m256; 4] {
    let m0 = _mm256_loadu_ps(p);
    let m1 = _mm256_loadu_ps(p.add(8));
    let m2 = _mm256_loadu_ps(p.add(16));
    let m3 = _mm256_loadu_ps(p.add(24));
    // Lane halves: [t0 | t1], [t2 | t3], [t4 | t5], [t6 | t7].
    let rg01 = _mm256_unpacklo_ps(m0, m1); // r0 r2 g0 g2 | r1 r3 g1 g3
    let rg23 = _mm256_unpacklo_ps(m2, m3); // r4 r6 g4 g6 | r5 r7 g5 g7
    let ba01 = _mm256_unpackhi_ps(m0, m1);
    let ba23 = _mm256_unpackhi_ps(m2, m3);
    [
        _mm256_shuffle_ps::<0x44>(rg01, rg23), // r0 r2 r4 r6 | r1 r3 r5 r7
        _mm256_shuffle_ps::<0xee>(rg01, rg23),
        _mm256_shuffle_ps::<0x44>(ba01, ba23),
        _mm256_shuffle_ps::<0xee>(ba01, ba23),
    ]
}

/// Where [`channels`] put texel `d` of the window: `(d >> 1) + 4 (d & 1)`.
#[inline(always)]
unsafe fn slot(d: __m256i) -> __m256i {
    let odd = _mm256_slli_epi32::<2>(_mm256_and_si256(d, _mm256_set1_epi32(1)));
    _mm256_or_si256(_mm256_srli_epi32::<1>(d), odd)
}

/// [`super::simd::Isa::window_f32`] of the AVX2 copy for the lanes of `live` only (the
/// others' values are unspecified): two rows of eight texels (`cb = i0 of the first live
/// lane - 2`, clamped into the row: `cb >= 0`, `cb + 8 <= w`), each as [`channels`], then
/// one `vpermps` per texel and channel. Also the tuned RGBA8 path's window
/// ([`super::lanes`]).
#[inline(always)]
pub(super) unsafe fn window_f32_masked(
    texels: *const f32,
    w: i32,
    (i0, i1): (__m256i, __m256i),
    (j0, j1): (__m256i, __m256i),
    live: u32,
) -> Option<[[__m256; 4]; 4]> {
    const SPAN: i32 = F32_WINDOW as i32;
    let live = live & 0xff;
    if w < SPAN || live == 0 {
        return None;
    }
    let first = live.trailing_zeros();
    let (c0, r0, r1) = (lane(i0, first), lane(j0, first), lane(j1, first));
    let rows = lanes(_mm256_and_si256(
        _mm256_cmpeq_epi32(j0, _mm256_set1_epi32(r0)),
        _mm256_cmpeq_epi32(j1, _mm256_set1_epi32(r1)),
    ));
    let cb = (c0 - 2).clamp(0, w - SPAN);
    let base = _mm256_set1_epi32(cb);
    let (d0, d1) = (_mm256_sub_epi32(i0, base), _mm256_sub_epi32(i1, base));
    let cols = within(d0, SPAN - 1) & within(d1, SPAN - 1);
    if rows & cols & live != live {
        return None;
    }
    let at = |r: i32| texels.add((r as usize * w as usize + cb as usize) * 4);
    let (a, b) = (channels(at(r0)), channels(at(r1)));
    let (k0, k1) = (slot(d0), slot(d1));
    let zero = _mm256_setzero_ps();
    let mut t = [[zero; 4]; 4];
    for c in 0..4 {
        t[0][c] = _mm256_permutevar8x32_ps(a[c], k0);
        t[1][c] = _mm256_permutevar8x32_ps(a[c], k1);
        t[2][c] = _mm256_permutevar8x32_ps(b[c], k0);
        t[3][c] = _mm256_permutevar8x32_ps(b[c], k1);
    }
    #[cfg(test)]
    hit(0);
    Some(t)
}

/// [`super::simd::Isa::plane_window`] of the AVX2 copy: where every live lane's `j` are
/// the same two rows and every `i - min(i)` is below 16, per row and channel one load and
/// one `vpermps` per texel column (spans below 8: coarser levels) or two of each and a
/// blend.
#[inline(always)]
pub(super) unsafe fn plane_window(
    planes: *const f32,
    stride: usize,
    pitch: i32,
    i: [__m256i; 2],
    j: [__m256i; 2],
    live: u32,
) -> Option<[[__m256; 4]; 4]> {
    let live = live & 0xff;
    if live == 0 {
        return None;
    }
    let first = live.trailing_zeros();
    let rows = [lane(j[0], first), lane(j[1], first)];
    let same = lanes(_mm256_and_si256(
        _mm256_cmpeq_epi32(j[0], _mm256_set1_epi32(rows[0])),
        _mm256_cmpeq_epi32(j[1], _mm256_set1_epi32(rows[1])),
    ));
    if same & live != live {
        return None;
    }
    let on = live_lanes(live);
    let big = _mm256_set1_epi32(i32::MAX);
    let lo = min_lane(_mm256_min_epi32(
        _mm256_blendv_epi8(big, i[0], on),
        _mm256_blendv_epi8(big, i[1], on),
    ));
    let base = _mm256_set1_epi32(lo);
    let k = [_mm256_sub_epi32(i[0], base), _mm256_sub_epi32(i[1], base)];
    let narrow = within(k[0], 7) & within(k[1], 7) & live == live;
    if !narrow && within(k[0], 15) & within(k[1], 15) & live != live {
        return None;
    }
    let seven = _mm256_set1_epi32(7);
    let high = [
        _mm256_cmpgt_epi32(k[0], seven),
        _mm256_cmpgt_epi32(k[1], seven),
    ];
    let mut t = [[_mm256_setzero_ps(); 4]; 4];
    for c in 0..4 {
        for (r, &row) in rows.iter().enumerate() {
            let at = planes.add(c * stride + (row * pitch + lo) as usize);
            if narrow {
                let a = _mm256_loadu_ps(at);
                t[2 * r][c] = _mm256_permutevar8x32_ps(a, k[0]);
                t[2 * r + 1][c] = _mm256_permutevar8x32_ps(a, k[1]);
            } else {
                t[2 * r][c] = pick16(at, k[0], high[0]);
                t[2 * r + 1][c] = pick16(at, k[1], high[1]);
            }
        }
    }
    #[cfg(test)]
    hit(2);
    Some(t)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ints(f: impl Fn(i32) -> i32) -> __m256i {
        let a: [i32; 8] = std::array::from_fn(|l| f(l as i32));
        // SAFETY: an unaligned load of eight i32 (the callers checked the CPU has AVX2).
        unsafe { _mm256_loadu_si256(a.as_ptr() as *const __m256i) }
    }

    fn of_ints(v: __m256i) -> [i32; 8] {
        let mut o = [0i32; 8];
        // SAFETY: as above.
        unsafe { _mm256_storeu_si256(o.as_mut_ptr() as *mut __m256i, v) };
        o
    }

    fn of_floats(v: __m256) -> [u32; 8] {
        let mut o = [0f32; 8];
        // SAFETY: as above.
        unsafe { _mm256_storeu_ps(o.as_mut_ptr(), v) };
        o.map(f32::to_bits)
    }

    /// Texel `(i, j)`'s channel `c` as bits: distinct, and -0.0, NaN and inf among them.
    fn texel(i: i32, j: i32, c: usize) -> f32 {
        let k = (j * 100 + i) as f32;
        match (i + j) % 7 {
            0 => [-0.0, f32::NAN, f32::INFINITY, -k][c],
            _ => [k, -k, k + 0.25, 1.0 / (k + 1.0)][c],
        }
    }

    /// The texels of `t` are the four footprint texels of every live lane.
    fn assert_footprints(t: &[[__m256; 4]; 4], i: [__m256i; 2], j: [__m256i; 2], live: u32) {
        let (i, j) = (i.map(of_ints), j.map(of_ints));
        for c in 0..4 {
            let got = [0, 1, 2, 3].map(|k| of_floats(t[k][c]));
            for l in (0..8).filter(|l| live >> l & 1 == 1) {
                for (k, (ci, rj)) in [(0, 0), (1, 0), (0, 1), (1, 1)].into_iter().enumerate() {
                    let want = texel(i[ci][l], j[rj][l], c).to_bits();
                    assert_eq!(got[k][l], want, "lane {l} texel {k} channel {c}");
                }
            }
        }
    }

    #[test]
    fn f32_windows_copy_live_lanes_at_row_edges_and_decline_the_rest() {
        if !is_x86_feature_detected!("avx2") {
            return;
        }
        let (w, h) = (20i32, 3i32);
        let texels: Vec<[f32; 4]> = (0..w * h)
            .map(|k| std::array::from_fn(|c| texel(k % w, k / w, c)))
            .collect();
        let p = texels.as_ptr() as *const f32;
        let (j0, j1) = (ints(|_| 1), ints(|_| 2));
        let far = |live: u32, v: i32, x: i32| move |l: i32| if live >> l & 1 == 1 { v } else { x };
        // SAFETY: AVX2 is present; every live lane's texels are inside `texels`.
        unsafe {
            for (start, live) in [(15, 0xff), (0, 0xff), (6, 0b0110_1101), (12, 0xfe)] {
                let i0 = ints(|l| (start + l / 2).min(w - 1));
                let i1 = ints(|l| (start + l / 2 + 1).min(w - 1));
                // Dead lanes read anywhere: far columns and rows outside the texture.
                let (i0, i1) = if live == 0xff {
                    (i0, i1)
                } else {
                    let (a, b) = (of_ints(i0), of_ints(i1));
                    let pick = |v: [i32; 8]| ints(|l| far(live, v[l as usize], 1 << 20)(l));
                    (pick(a), pick(b))
                };
                let rows = (ints(far(live, 1, -7)), ints(far(live, 2, 99)));
                let t = window_f32_masked(p, w, (i0, i1), rows, live).expect("a window");
                assert_footprints(&t, [i0, i1], [rows.0, rows.1], live);
            }
            // Columns 4..=7 (window 2..10); lane 7 of `wide` at 12, outside.
            let i0 = ints(|l| 4 + l / 2);
            let wide = ints(|l| if l == 7 { 12 } else { 4 + l / 2 });
            assert!(window_f32_masked(p, w, (i0, wide), (j0, j1), 0xff).is_none());
            assert!(window_f32_masked(p, w, (i0, wide), (j0, j1), 0x7f).is_some());
            let split = ints(|l| l / 4);
            assert!(window_f32_masked(p, w, (i0, i0), (split, j1), 0xff).is_none());
            assert!(window_f32_masked(p, w, (i0, i0), (split, j1), 0x0f).is_some());
            assert!(window_f32_masked(p, 7, (i0, i0), (j0, j1), 0xff).is_none());
            assert!(window_f32_masked(p, w, (i0, i0), (j0, j1), 0).is_none());
            let _ = h;
        }
    }

    #[test]
    fn row_windows_copy_words_at_row_edges_and_decline_the_rest() {
        if !is_x86_feature_detected!("avx2") {
            return;
        }
        let pitch = 21i32;
        let words: Vec<u32> = (0..pitch * 3).map(|k| 7000 + k as u32).collect();
        // SAFETY: AVX2 is present; every index is inside `words`.
        unsafe {
            let j = ints(|_| 2);
            for i in [
                ints(|l| l),
                ints(|l| 20 - l),
                ints(|l| 5 + 3 * l / 2),
                ints(|l| 9 + (l * 5) % 12),
            ] {
                let got = of_ints(window_row(words.as_ptr(), pitch, i, j).expect("a row"));
                let ci = of_ints(i);
                for l in 0..8 {
                    assert_eq!(
                        got[l] as u32,
                        words[(2 * pitch + ci[l]) as usize],
                        "lane {l}"
                    );
                }
            }
            let wide = ints(|l| l * 17 / 7);
            assert!(window_row(words.as_ptr(), pitch, wide, j).is_none());
            assert!(window_row(words.as_ptr(), pitch, ints(|l| l), ints(|l| l / 7)).is_none());
            assert!(window_row(words.as_ptr(), 15, ints(|l| l), j).is_none());
        }
    }

    #[test]
    fn plane_windows_copy_narrow_and_wide_spans_and_decline_wider() {
        if !is_x86_feature_detected!("avx2") {
            return;
        }
        let (w, h) = (40u32, 3u32);
        let texels: Vec<[f32; 4]> = (0..(w * h) as i32)
            .map(|k| std::array::from_fn(|c| texel(k % w as i32, k / w as i32, c)))
            .collect();
        let planes = super::super::mip::LevelPlanes::new(w, h, &texels);
        let (p, stride, pitch) = (planes.data.as_ptr(), planes.stride(), w as i32);
        let rows = [ints(|_| 1), ints(|_| 2)];
        // SAFETY: AVX2 is present; every live index is inside the planes, which are
        // readable 32 floats past any texel.
        unsafe {
            // Spans of 2, 9 and 16 columns; the last at the row's end; lanes right to left.
            for (lo, step) in [(3, 0), (10, 1), (24, 2), (32, 1)] {
                let i0 = ints(|l| lo + (7 - l) * step);
                let i1 = ints(|l| (lo + (7 - l) * step + 1).min(w as i32 - 1));
                let t = plane_window(p, stride, pitch, [i0, i1], rows, 0xff).expect("a window");
                assert_footprints(&t, [i0, i1], rows, 0xff);
            }
            // Dead lanes anywhere, even far outside the planes.
            let live = 0b1011_0110;
            let i0 = ints(|l| if live >> l & 1 == 1 { 30 + l } else { 1 << 24 });
            let i1 = ints(|l| if live >> l & 1 == 1 { 31 + l } else { -5 });
            let j = [ints(|l| 1 + (1 - (live >> l & 1) as i32) * 50), rows[1]];
            let t = plane_window(p, stride, pitch, [i0, i1], j, live).expect("a window");
            assert_footprints(&t, [i0, i1], j, live);
            // 17 columns, two rows among live lanes, no live lane: declined.
            let wide = ints(|l| 2 + l * 16 / 7);
            assert!(plane_window(p, stride, pitch, [wide, wide], rows, 0xff).is_none());
            let split = [ints(|l| 1 + l / 4), rows[1]];
            assert!(plane_window(p, stride, pitch, [i0, i0], split, 0xff).is_none());
            assert!(plane_window(p, stride, pitch, [i0, i0], rows, 0).is_none());
        }
    }
}
