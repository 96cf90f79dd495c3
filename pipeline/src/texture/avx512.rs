//! The power-of-two repeat bilinear lookup of a padded RGBA8 texture ([`PackedRgba8`]) in
//! one AVX-512 pass, sixteen lanes at a time: the coordinates are read once and nothing
//! goes through memory between the position and the blend (the two-pass AVX2 path of
//! [`super::lanes`] stores floors and fractions and zeroes its arrays per call). Bit for
//! bit the values of [`Grid::bilinear_masked`], for these reasons:
//!
//! - projection, texel-space position and fractions are the same IEEE operations in the
//!   same order; the floor is `vrndscaleps` toward -inf, exact for every float, where the
//!   reference's magic-number floor is exact below [`SMALL`]; a group of sixteen with a
//!   lane at or above it is done lane by lane by the reference.
//! - the texels come from the padded bytes: one 64-bit gather fetches a lane's two texels
//!   of a row (they are adjacent, see [`PackedRgba8`]), so a lane costs two gathered
//!   elements instead of four. One `vpermt2b` per (texel, channel) spreads byte `c` of
//!   sixteen lanes into every byte of a dword, `N = c * 0x01010101`, and `vcvtudq2ps`
//!   rounding *up* makes `fl(c / 255) * 2^32` of it exactly: `c / 255 = N / 2^32 * (1 +
//!   2^-32 + ...)` is a little above `N`, and the bits of `N` a float drops are `c`'s own,
//!   whose top bit is set, so the correctly rounded result always rounds `N` up (at
//!   `c = 2^k`, `N` sits on the tie that `c / 255` is just above; `c = 0` is exact).
//!   `texel_bytes_convert_exactly` checks all 256 bytes through the kernel's steps.
//! - the blend is [`Grid::blend`]'s separate multiplies and adds in its order, on values
//!   `2^32` times the texels, then one multiply by `2^-32` per channel. Scaling by a power
//!   of two commutes with every rounding as long as nothing is subnormal: a non-zero texel
//!   is at least `2^-8`, a non-zero weight at least `2^-26` (a fraction of
//!   `x = fl(u W) - 0.5`, a multiple of `2^-26` or 0), so the smallest non-zero product
//!   is near `2^-60`, far above `2^-126`.
//!
//! Needs AVX-512 F, BW (`vpmaddwd`), DQ (`vfpclassps`) and VBMI (`vpermt2b`); without them
//! [`super::lanes::LanePath::best`] picks the AVX2 path.
//!
//! Groups whose footprints fit a 16-texel x 3-row window ([`window`], nearly all of them:
//! neighbouring fragments read neighbouring texels) skip the gathers: three 64-byte row
//! loads, and per-lane `vpermt2b` indices made from the offsets in the window. Before that,
//! groups that read one pair of rows within 8 texels (fig2 at 2048x2048: 8 pixels a texel,
//! every group but those at a seam) skip the bytes too: [`window_f32_masked`] copies the
//! decoded `[f32; 4]` texels out of two rows' loads with one `vpermt2ps` per texel and
//! channel, the blend as below without the scaling (16 conversions and 4 multiplies fewer
//! per 16 lanes; fig2's CPU time in the sampler 301-306 -> 229-237 ms, docs/perf.md).
//!
//! Measured on fig2 at 2048x2048, machine shared (load 10-11 on its 2 cores), so as CPU
//! time from `perf record -e cpu-clock -F 999` of `texshade bench
//! examples/scenes/peer-fig2.toml --size 2048x2048 --frames 5 --json` (the sampled CPU
//! time in `texture::` functions, which the load hardly changes), two runs each:
//!
//! | texture lookups | CPU ms in `texture::` | share of the run |
//! | --- | --- | --- |
//! | before (two-pass AVX2, 32-bit gathers) | 585, 572 | 45 % |
//! | two-pass AVX2 now (`TEXSHADE_TEXTURE_PATH=avx2`) | 565, 555 | 52-55 % |
//! | this pass | 329, 385 | 38-42 % |
//!
//! The fused pass with gathers only (before [`window`]) took fig2's frame from 644-991 ms
//! to 516-810 ms back to back; the window took it to 608-694 from 719-784 (same load).
//! With both, fig2 ran at 0.57-0.65x llvmpipe's speed back to back (`LP_NUM_THREADS=2
//! python3 shared/peers/llvmpipe_fig2.py --json --frames 10`), from 0.39x before (the
//! other engineers' raster and VM work landed in the same hour, so not all of it is this).
//! `perf annotate` puts most of the remaining samples on the blend's multiplies and adds
//! (36 of about 120 operations per sixteen lanes), which exactness fixes.
//!
//! Weighed and not built: converting the window's rows to f32 once per group and picking
//! texels with `vpermt2ps` (12 spreads and conversions plus 16 picks against 16 + 16);
//! zero-extending bytes (masked `vpermt2b`) and the AVX2 path's FMA `c / 255` (4 operations
//! per texel and channel against 2); converting `c * 0x01010101 | 1` to nearest (wrong at
//! `c = 0` and `c = 1`, which rounding up has not).

use std::arch::x86_64::*;

use super::lanes::SMALL;
use super::packed::PackedRgba8;
use super::simd::window_f32_masked;
use super::{project, Grid};

/// Whether the CPU runs [`bilinear_rgba8`].
pub(super) fn available() -> bool {
    is_x86_feature_detected!("avx512f")
        && is_x86_feature_detected!("avx512bw")
        && is_x86_feature_detected!("avx512dq")
        && is_x86_feature_detected!("avx512vbmi")
}

/// `vfpclassps` categories: quiet NaN, +inf, -inf, signalling NaN.
const NOT_FINITE: i32 = 0x01 | 0x08 | 0x10 | 0x80;
const FLOOR: i32 = _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC;
const ROUND_UP: i32 = _MM_FROUND_TO_POS_INF | _MM_FROUND_NO_EXC;

/// `vpermt2b` indices over two gathers of eight lanes' `[texel | texel + 1]` qwords
/// (128 bytes): dword `l` of the result is byte `channel` of texel `right` of lane `l`,
/// in all four of its bytes.
const fn spread(right: usize, channel: usize) -> [u8; 64] {
    let mut idx = [0u8; 64];
    let mut b = 0;
    while b < 64 {
        idx[b] = ((b / 4) * 8 + right * 4 + channel) as u8;
        b += 1;
    }
    idx
}

const SPREAD: [[[u8; 64]; 4]; 2] = {
    let mut t = [[[0u8; 64]; 4]; 2];
    let mut c = 0;
    while c < 4 {
        t[0][c] = spread(0, c);
        t[1][c] = spread(1, c);
        c += 1;
    }
    t
};

/// Lanes `0..n` (`n <= N`) of a power-of-two repeat bilinear lookup (`mask` = sides - 1)
/// of `packed`, whose decoded texels are `texels` (read for lanes beyond [`SMALL`], and by
/// groups whose footprints fit the f32 window, [`window_f32_masked`]).
///
/// # Safety
///
/// The CPU has the features [`available`] checks, and `packed.fits(mask.0 + 1, mask.1 + 1,
/// Wrap::Repeat)`: every gathered index `(j & my) * pitch + (i & mx) + {0, 1}` and the
/// same plus `pitch` is then below `packed.texels.len()`.
#[target_feature(enable = "avx512f,avx512bw,avx512dq,avx512vbmi")]
pub(super) unsafe fn bilinear_rgba8<const N: usize>(
    packed: &PackedRgba8,
    texels: &[[f32; 4]],
    g: Grid,
    mask: (i64, i64),
    coords: [&[f32; N]; 4],
    n: usize,
    out: &mut [[f32; N]; 4],
) {
    let n = n.min(N);
    let [s, t, _, q] = coords;
    let base = packed.texels.as_ptr() as *const i64;
    let (mx, my) = (
        _mm512_set1_epi32(mask.0 as i32),
        _mm512_set1_epi32(mask.1 as i32),
    );
    let pitch = _mm512_set1_epi32(packed.pitch as i32);
    let (wf, hf) = (_mm512_set1_ps(g.wf), _mm512_set1_ps(g.hf));
    let (zero, half, one) = (
        _mm512_setzero_ps(),
        _mm512_set1_ps(0.5),
        _mm512_set1_ps(1.0),
    );
    let small = _mm512_set1_ps(SMALL);
    let unscale = _mm512_set1_ps(1.0 / 4_294_967_296.0);
    let ld = |r: usize, c: usize| _mm512_loadu_si512(SPREAD[r][c].as_ptr() as *const __m512i);
    let spread = [
        [ld(0, 0), ld(0, 1), ld(0, 2), ld(0, 3)],
        [ld(1, 0), ld(1, 1), ld(1, 2), ld(1, 3)],
    ];
    let outs = [0, 1, 2, 3].map(|c| out[c].as_mut_ptr());
    let f32s = texels.as_ptr() as *const f32;
    // The window reads rows of `texels`: only where they are the whole level.
    let w = if texels.len() == (g.w * g.h) as usize {
        g.w as i32
    } else {
        0
    };
    let mut i = 0;
    while i < n {
        let m = (n - i).min(16);
        let live: __mmask16 = (((1u32 << m) - 1) & 0xffff) as u16;
        // Masked loads: lanes past `n` read 0, which makes a valid (discarded) lookup.
        let sv = _mm512_maskz_loadu_ps(live, s.as_ptr().add(i));
        let tv = _mm512_maskz_loadu_ps(live, t.as_ptr().add(i));
        let qv = _mm512_maskz_loadu_ps(live, q.as_ptr().add(i));
        // project: divide where q is finite, not 0 and not 1; non-finite results read 0.
        let divide = !_mm512_fpclass_ps_mask::<NOT_FINITE>(qv)
            & _mm512_cmp_ps_mask::<_CMP_NEQ_UQ>(qv, zero)
            & _mm512_cmp_ps_mask::<_CMP_NEQ_UQ>(qv, one);
        let (mut u, mut v) = (sv, tv);
        if divide != 0 {
            u = _mm512_mask_div_ps(sv, divide, sv, qv);
            v = _mm512_mask_div_ps(tv, divide, tv, qv);
        }
        u = _mm512_mask_mov_ps(u, _mm512_fpclass_ps_mask::<NOT_FINITE>(u), zero);
        v = _mm512_mask_mov_ps(v, _mm512_fpclass_ps_mask::<NOT_FINITE>(v), zero);
        let x = _mm512_sub_ps(_mm512_mul_ps(u, wf), half);
        let y = _mm512_sub_ps(_mm512_mul_ps(v, hf), half);
        let far = _mm512_cmp_ps_mask::<_CMP_NLT_UQ>(_mm512_abs_ps(x), small)
            | _mm512_cmp_ps_mask::<_CMP_NLT_UQ>(_mm512_abs_ps(y), small);
        if far & live != 0 {
            for l in i..i + m {
                let (u, v) = project([s[l], t[l], 0.0, q[l]]);
                let x = g.bilinear_masked(texels, u, v, mask);
                for (c, &dst) in outs.iter().enumerate() {
                    *dst.add(l) = x[c];
                }
            }
            i += 16;
            continue;
        }
        let (fx, fy) = (
            _mm512_roundscale_ps::<FLOOR>(x),
            _mm512_roundscale_ps::<FLOOR>(y),
        );
        let (ax, ay) = (_mm512_sub_ps(x, fx), _mm512_sub_ps(y, fy));
        let (bx, by) = (_mm512_sub_ps(one, ax), _mm512_sub_ps(one, ay));
        let col = _mm512_and_si512(_mm512_cvttps_epi32(fx), mx);
        let row = _mm512_and_si512(_mm512_cvttps_epi32(fy), my);
        // Magnified (fig2: 8 pixels per texel): the f32 texels of two rows, no conversion.
        let one_i = _mm512_set1_epi32(1);
        let col1 = _mm512_and_si512(_mm512_add_epi32(col, one_i), mx);
        let row1 = _mm512_and_si512(_mm512_add_epi32(row, one_i), my);
        if let Some(t) = window_f32_masked(f32s, w, (col, col1), (row, row1), live) {
            count(|g| &mut g.f32_window);
            let [t00, t10, t01, t11] = t;
            for (c, &dst) in outs.iter().enumerate() {
                let bottom = _mm512_add_ps(_mm512_mul_ps(t00[c], bx), _mm512_mul_ps(t10[c], ax));
                let top = _mm512_add_ps(_mm512_mul_ps(t01[c], bx), _mm512_mul_ps(t11[c], ax));
                let v = _mm512_add_ps(_mm512_mul_ps(bottom, by), _mm512_mul_ps(top, ay));
                _mm512_mask_storeu_ps(dst.add(i), live, v);
            }
            i += 16;
            continue;
        }
        // The texels as two pairs of byte tables (bottom row, top row) and, per texel of
        // a row and channel, the `vpermt2b` indices that spread that byte of each lane.
        let (bottom, top, spread) = match window(packed, col, row, live) {
            Some(w) => {
                count(|g| &mut g.window);
                w
            }
            None => {
                count(|g| &mut g.gathered);
                // Row and pitch are below 2^15 (MAX_TEXTURE_SIDE + 1): one 16-bit
                // multiply-add is their product.
                let k0 = _mm512_add_epi32(_mm512_madd_epi16(row, pitch), col);
                let k1 = _mm512_add_epi32(k0, pitch);
                let gather = |k: __m512i| {
                    let lo = _mm512_i32gather_epi64::<4>(_mm512_castsi512_si256(k), base);
                    let hi = _mm512_i32gather_epi64::<4>(_mm512_extracti64x4_epi64::<1>(k), base);
                    (lo, hi)
                };
                (gather(k0), gather(k1), spread)
            }
        };
        for (c, &dst) in outs.iter().enumerate() {
            let texel = |(lo, hi): (__m512i, __m512i), right: usize| {
                let n = _mm512_permutex2var_epi8(lo, spread[right][c], hi);
                _mm512_cvt_roundepu32_ps::<ROUND_UP>(n)
            };
            let (t00, t10) = (texel(bottom, 0), texel(bottom, 1));
            let (t01, t11) = (texel(top, 0), texel(top, 1));
            let bottom = _mm512_add_ps(_mm512_mul_ps(t00, bx), _mm512_mul_ps(t10, ax));
            let top = _mm512_add_ps(_mm512_mul_ps(t01, bx), _mm512_mul_ps(t11, ax));
            let v = _mm512_add_ps(_mm512_mul_ps(bottom, by), _mm512_mul_ps(top, ay));
            _mm512_mask_storeu_ps(dst.add(i), live, _mm512_mul_ps(v, unscale));
        }
        i += 16;
    }
}

/// Groups each path of [`bilinear_rgba8`] took on this thread (counted in tests only:
/// the sweeps check that the windows they mean to reach ran; per thread, so that tests
/// running beside each other do not count each other's groups).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(super) struct Groups {
    pub f32_window: usize,
    pub window: usize,
    pub gathered: usize,
}

#[cfg(test)]
thread_local! {
    pub(super) static GROUPS: std::cell::Cell<Groups> = const {
        std::cell::Cell::new(Groups { f32_window: 0, window: 0, gathered: 0 })
    };
}

#[inline(always)]
fn count(_path: fn(&mut Groups) -> &mut usize) {
    #[cfg(test)]
    GROUPS.with(|g| {
        let mut x = g.get();
        *_path(&mut x) += 1;
        g.set(x);
    });
}

/// Byte tables and spread indices for a group whose live lanes' footprints all lie in
/// one window of 16 texels by three rows of the padded texture (columns `cb..cb + 16` of
/// rows `rb..rb + 3`): the rows are then three plain 64-byte loads instead of four gathers
/// of eight qwords. Neighbouring fragments read neighbouring texels, so this is the usual
/// case (fig2: every group but those straddling a wrap seam). `None` when the footprints
/// spread wider, or the texture is narrower than the window.
///
/// Every load is inside the texels: `rb + 2` is read only when at most `height` (the
/// padding row), and `cb + 16 <= pitch`.
#[target_feature(enable = "avx512f,avx512bw,avx512dq,avx512vbmi")]
#[inline]
#[allow(clippy::type_complexity)]
unsafe fn window(
    packed: &PackedRgba8,
    col: __m512i,
    row: __m512i,
    live: __mmask16,
) -> Option<((__m512i, __m512i), (__m512i, __m512i), [[__m512i; 4]; 2])> {
    let pitch = packed.pitch as i32;
    if pitch < 16 {
        return None;
    }
    let (c0, r0) = (
        _mm_cvtsi128_si32(_mm512_castsi512_si128(col)),
        _mm_cvtsi128_si32(_mm512_castsi512_si128(row)),
    );
    // Centred on lane 0 where the texture allows; every lane's column and column + 1
    // must fall inside (unsigned compares also reject lanes left of the window).
    let cb = (c0 - 7).clamp(0, pitch - 16);
    let dc = _mm512_sub_epi32(col, _mm512_set1_epi32(cb));
    if _mm512_mask_cmple_epu32_mask(live, dc, _mm512_set1_epi32(14)) != live {
        return None;
    }
    // The bottom rows must be lane 0's and the next, or the previous and lane 0's.
    let one = _mm512_set1_epi32(1);
    let mut rb = r0;
    let mut dr = _mm512_sub_epi32(row, _mm512_set1_epi32(r0));
    if _mm512_mask_cmple_epu32_mask(live, dr, one) != live {
        rb = r0 - 1;
        dr = _mm512_add_epi32(dr, one);
        if rb < 0 || _mm512_mask_cmple_epu32_mask(live, dr, one) != live {
            return None;
        }
    }
    let texels = packed.texels.as_ptr();
    let at = |r: i32| {
        let r = r.min(packed.height as i32);
        _mm512_loadu_si512(texels.add((r * pitch + cb) as usize) as *const __m512i)
    };
    let rows = [at(rb), at(rb + 1), at(rb + 2)];
    // Byte `(dr << 6) | (dc << 2)` of the table pair is the lane's left texel's red, in
    // every byte of the lane's dword; `+ 4 right + channel` moves to the others.
    let first = _mm512_or_si512(_mm512_slli_epi32::<6>(dr), _mm512_slli_epi32::<2>(dc));
    let first = _mm512_shuffle_epi8(first, _mm512_loadu_si512(REPLICATE.as_ptr() as *const _));
    // Written out: `array::from_fn` here left calls in the loop (seen in `perf report`).
    let to = |k: i32| _mm512_add_epi32(first, _mm512_set1_epi32(k * 0x0101_0101));
    let spread = [[to(0), to(1), to(2), to(3)], [to(4), to(5), to(6), to(7)]];
    Some(((rows[0], rows[1]), (rows[1], rows[2]), spread))
}

/// `vpshufb` control copying byte 0 of every dword into its four bytes.
const REPLICATE: [u8; 64] = {
    let mut t = [0u8; 64];
    let mut b = 0;
    while b < 64 {
        t[b] = (b % 16 / 4 * 4) as u8;
        b += 1;
    }
    t
};

#[cfg(test)]
mod tests {
    use super::*;

    /// The kernel's byte conversion (spread, convert rounding up, scale by 2^-32) gives
    /// `c as f32 / 255.0` for every byte.
    #[test]
    fn texel_bytes_convert_exactly() {
        if !available() {
            return;
        }
        for c0 in (0..256).step_by(16) {
            // One lane's qword per byte value: the byte as red of the left texel.
            let words: [u64; 16] = std::array::from_fn(|k| (c0 + k) as u64);
            let mut got = [0.0f32; 16];
            // SAFETY: the features are present (checked above).
            unsafe { convert(&words, &mut got) };
            for (k, g) in got.iter().enumerate() {
                let want = (c0 + k) as f32 / 255.0;
                assert_eq!(g.to_bits(), want.to_bits(), "byte {}", c0 + k);
            }
        }
    }

    /// Not a test: nanoseconds per lookup of this pass on the peer scenes' coordinate
    /// sets at 2048x2048 (a quarter of the image's bands, in the raster's order: 32x32
    /// tiles, 128 fragments a batch), 256x256 textures, best of interleaved rounds, and the
    /// groups each path took.
    /// `cargo test --release -p texshade-pipeline --lib tuned_rgba8_speed -- --ignored --nocapture`
    #[test]
    #[ignore]
    fn tuned_rgba8_speed() {
        use super::super::{Filter, Format, Texture, Wrap};
        use std::hint::black_box;
        use std::time::Instant;
        const N: usize = 128;
        if !available() {
            return;
        }
        let bytes: Vec<u8> = (0..256 * 256 * 4u32)
            .map(|k| (k.wrapping_mul(2_654_435_761) >> 11) as u8)
            .collect();
        let tex = Texture::from_rgba8(
            256,
            256,
            &bytes,
            Format::Unsigned,
            Filter::Bilinear,
            Wrap::Repeat,
        )
        .unwrap();
        type Set = fn(f32, f32) -> [f32; 3];
        let sets: [(&str, Set); 5] = [
            ("projective set 1 divided before", |u, v| {
                let q = 1.5 - 0.5 * u + 0.25 * v;
                [(2.0 * u + v) / q, (2.0 * v - u) / q, 1.0]
            }),
            ("projective set 0", |u, v| {
                [3.0 * u, 3.0 * v, 0.5 + u + 0.5 * v]
            }),
            ("projective set 1", |u, v| {
                [2.0 * u + v, 2.0 * v - u, 1.5 - 0.5 * u + 0.25 * v]
            }),
            ("fig2 set 0", |u, v| [u, v, 1.0]),
            ("fig2 set 1", |u, v| [1.7 * u + 0.1, 1.7 * v + 0.1, 1.0]),
        ];
        let size = 2048;
        for (name, set) in sets {
            let mut batches: Vec<[[f32; N]; 4]> = Vec::new();
            let mut lane = N;
            for ty in (0..size / 32).step_by(4) {
                for tx in 0..size / 32 {
                    for y in ty * 32..ty * 32 + 32 {
                        for x in tx * 32..tx * 32 + 32 {
                            if lane == N {
                                batches.push([[0.0; N]; 4]);
                                lane = 0;
                            }
                            let (u, v) = (
                                (x as f32 + 0.5) / size as f32,
                                1.0 - (y as f32 + 0.5) / size as f32,
                            );
                            let [s, t, q] = set(u, v);
                            let b = batches.last_mut().unwrap();
                            (b[0][lane], b[1][lane], b[3][lane]) = (s, t, q);
                            lane += 1;
                        }
                    }
                }
            }
            let lookups = (batches.len() * N) as f64;
            let path = super::super::lanes::LanePath::Avx512;
            let mut out = [[0.0f32; N]; 4];
            let before = GROUPS.with(|g| g.get());
            for c in &batches {
                tex.bilinear_lanes(path, c.each_ref(), N, &mut out);
            }
            let after = GROUPS.with(|g| g.get());
            // Chunks of 32 batches (~50 us), each timed many times, the best of each
            // summed: a chunk is short enough to run between the other processes'.
            let mut best = 0.0f64;
            for chunk in batches.chunks(32) {
                let mut b = f64::INFINITY;
                for _ in 0..9 {
                    let t = Instant::now();
                    for c in chunk {
                        tex.bilinear_lanes(path, black_box(c.each_ref()), N, &mut out);
                        black_box(&out);
                    }
                    b = b.min(t.elapsed().as_secs_f64());
                }
                best += b * 1e9 / lookups;
            }
            let groups = (batches.len() * N / 16) as f64;
            let pct = |a: usize, b: usize| 100.0 * (a - b) as f64 / groups;
            println!(
                "{name}: {best:.2} ns/lookup; groups: f32 window {:.1} %, 16x3 window {:.1} %, gathered {:.1} %",
                pct(after.f32_window, before.f32_window),
                pct(after.window, before.window),
                pct(after.gathered, before.gathered),
            );
        }
    }

    #[target_feature(enable = "avx512f,avx512bw,avx512dq,avx512vbmi")]
    unsafe fn convert(words: &[u64; 16], got: &mut [f32; 16]) {
        let lo = _mm512_loadu_si512(words.as_ptr() as *const __m512i);
        let hi = _mm512_loadu_si512(words.as_ptr().add(8) as *const __m512i);
        let idx = _mm512_loadu_si512(SPREAD[0][0].as_ptr() as *const __m512i);
        let n = _mm512_permutex2var_epi8(lo, idx, hi);
        let x = _mm512_cvt_roundepu32_ps::<ROUND_UP>(n);
        let x = _mm512_mul_ps(x, _mm512_set1_ps(1.0 / 4_294_967_296.0));
        _mm512_storeu_ps(got.as_mut_ptr(), x);
    }
}
