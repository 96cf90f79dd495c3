//! Bilinear lookups of a power-of-two repeat texture for a batch of lanes, in two passes:
//! positions (projection, texel-space position, floor and fractions, branch-free so it
//! vectorises) into small arrays, then wrap, fetch and blend eight lanes at a time with
//! AVX2, the leftover lanes one at a time. Every value is bit for bit [`Grid::bilinear`]'s
//! (separate multiplies and adds in the same order, no FMA in the blend). Where the CPU has
//! AVX-512 and the texture its padded RGBA8 bytes, [`super::avx512`] does both passes in
//! one instead; [`LanePath`] says which implementation runs, decided per call. The AVX2
//! pass copies the decoded f32 texels of groups that read two rows within eight texels
//! (a magnified texture) out of row loads, as the AVX-512 pass does, and gathers the rest.
//! The positions are a function of the coordinates and the texture's size alone, so the
//! lookups of several textures of one size at one coordinate set can share them: the
//! first keeps them ([`keeping`], into the VM's memo of the set), the others run pass 2
//! alone ([`kept`]); fig2's four lookups make two position passes instead of four
//! (docs/perf.md, "The AVX2 bilinear path, session 9").
//!
//! RGBA8 `unsigned` textures are read from their padded bytes ([`PackedRgba8`]): one 64-bit
//! gather element per lane and row for both texels of the row (adjacent thanks to the
//! padding), instead of four f32 gathers per texel, each channel's `c / 255` rebuilt
//! exactly ([`unorm_avx2`], two operations). Against the previous 32-bit gather per texel
//! (three-operation conversion, unpadded) this measured 565 and 555 CPU ms in `texture::`
//! against 585 and 572 (fig2 2048x2048, `perf record -e cpu-clock` of 5 bench frames,
//! `TEXSHADE_TEXTURE_PATH=avx2`, machine under load 10): a few percent, within the noise;
//! kept because it halves the gathered elements and was no slower. Measured on fig2 at
//! 2048x2048 when the bytes were first gathered (`texshade bench examples/scenes/peer-fig2.toml --size 2048x2048 --frames 10
//! --json`, before/after binaries alternated, machine under load 5 on 2 cores): seven
//! before/after pairs, Mfrag/s 4.8/7.0, 9.1/7.7, 9.5/9.9, 14.5/15.4, 15.1/10.8, 9.5/10.1,
//! 9.3/10.0: about +6 % in the steady pairs.
//!
//! Tried and dropped: loading each lane's four f32 texels whole (16-byte loads, blending
//! `[t00 | t01]` and `[t10 | t11]` in one 8-wide multiply-add, then a 4x4 transpose): the
//! per-lane index extraction costs more than the gathers save (fig2 at 2048x2048,
//! `perf record -e cpu-clock` of `texshade bench`: 40 % of the samples against 32 %).

use super::packed::PackedRgba8;
use super::{project, Grid, Wrap};

/// The implementation of the lane lookups. [`LanePath::best`] is what the CPU can run;
/// tests run every available one against the one-sample reference.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum LanePath {
    /// Plain Rust (what the compiler makes of it for the baseline target).
    Scalar,
    /// The positions pass compiled for AVX2, the blend in AVX2 gathers (RGBA8 textures
    /// also need FMA for their byte conversion, else they take the f32 texels).
    Avx2,
    /// One fused AVX-512 pass for padded RGBA8 textures ([`super::avx512`]); others as
    /// [`LanePath::Avx2`].
    Avx512,
}

impl LanePath {
    /// The fastest path the CPU runs up to the renderer's copy (`TEXSHADE_ISA`,
    /// [`texshade_vm::exec::Isa::detect`]), or the narrower one `TEXSHADE_TEXTURE_PATH`
    /// (`scalar`, `avx2`) names: a knob for measuring each path on one machine. Decided
    /// once per process.
    pub(super) fn best() -> LanePath {
        static CHOSEN: std::sync::OnceLock<LanePath> = std::sync::OnceLock::new();
        *CHOSEN.get_or_init(|| {
            let fastest = LanePath::fastest();
            let asked = match std::env::var("TEXSHADE_TEXTURE_PATH").as_deref() {
                Ok("scalar") => LanePath::Scalar,
                Ok("avx2") => LanePath::Avx2,
                _ => fastest,
            };
            // The paths are ordered by what they need: any one up to the fastest runs.
            match (asked, fastest) {
                (LanePath::Avx512, LanePath::Avx2 | LanePath::Scalar)
                | (LanePath::Avx2, LanePath::Scalar) => fastest,
                _ => asked,
            }
        })
    }

    fn fastest() -> LanePath {
        #[cfg(target_arch = "x86_64")]
        {
            use texshade_vm::exec::Isa;
            let cap = Isa::detect();
            if super::avx512::available() && cap >= Isa::Avx512 {
                return LanePath::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2") && cap >= Isa::Avx2 {
                return LanePath::Avx2;
            }
        }
        LanePath::Scalar
    }

    /// Every path this CPU can run, the scalar one first.
    #[cfg(test)]
    pub(super) fn available() -> Vec<LanePath> {
        let mut paths = vec![LanePath::Scalar];
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                paths.push(LanePath::Avx2);
            }
            if super::avx512::available() {
                paths.push(LanePath::Avx512);
            }
        }
        paths
    }
}

/// Bilinear lookups of lanes `0..n` (`n <= N`) of a level whose sides are powers of two
/// (`mask` = sides - 1), repeat wrap: the values of [`Grid::bilinear_masked`] per lane.
#[allow(clippy::too_many_arguments)]
pub(super) fn bilinear_pow2<const N: usize>(
    path: LanePath,
    texels: &[[f32; 4]],
    packed: Option<&PackedRgba8>,
    g: Grid,
    mask: (i64, i64),
    coords: [&[f32; N]; 4],
    n: usize,
    out: &mut [[f32; N]; 4],
) {
    let n = n.min(N);
    let (w, h) = (g.w as u32, g.h as u32);
    let packed = packed.filter(|p| p.fits(w, h, Wrap::Repeat));
    #[cfg(target_arch = "x86_64")]
    if let (LanePath::Avx512, Some(p)) = (path, packed) {
        // SAFETY: `Avx512` is only chosen when `avx512::available()` said so, and `fits`
        // checked the padded layout the unchecked gathers rely on.
        unsafe { super::avx512::bilinear_rgba8(p, texels, g, mask, coords, n, out) };
        return;
    }
    let mut ij = [[0i32; N]; 2];
    let mut a = [[0.0f32; N]; 2];
    both_passes(
        path,
        texels,
        packed,
        g,
        mask,
        coords,
        n,
        (&mut ij, &mut a),
        out,
    );
}

/// Pass 1 of [`bilinear_pow2`] into `ij` and `a`, then pass 2 from them; returns whether
/// every position was below [`SMALL`]. `packed` is already filtered for the layout.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn both_passes<const N: usize>(
    path: LanePath,
    texels: &[[f32; 4]],
    packed: Option<&PackedRgba8>,
    g: Grid,
    mask: (i64, i64),
    coords: [&[f32; N]; 4],
    n: usize,
    (ij, a): (&mut [[i32; N]; 2], &mut [[f32; N]; 2]),
    out: &mut [[f32; N]; 4],
) -> bool {
    let [s, t, _, q] = coords;
    let fractional = positions_for(path, s, t, q, (g.wf, g.hf), n, ij, a);
    blend_at(
        path,
        texels,
        packed,
        g,
        mask,
        coords,
        (ij, a, fractional),
        n,
        out,
    );
    fractional
}

/// Pass 2 of [`bilinear_pow2`] for lanes `0..n`: the blend at the positions pass 1 made
/// (`ij`, `a`, and whether every position was [`SMALL`]; where not, the reference lane
/// by lane at `coords`).
#[allow(clippy::too_many_arguments)]
#[inline]
fn blend_at<const N: usize>(
    path: LanePath,
    texels: &[[f32; 4]],
    packed: Option<&PackedRgba8>,
    g: Grid,
    mask: (i64, i64),
    coords: [&[f32; N]; 4],
    (ij, a, fractional): (&[[i32; N]; 2], &[[f32; N]; 2], bool),
    n: usize,
    out: &mut [[f32; N]; 4],
) {
    let n = n.min(N);
    let [s, t, _, q] = coords;
    let put = |out: &mut [[f32; N]; 4], i: usize, x: [f32; 4]| {
        for (o, v) in out.iter_mut().zip(x) {
            o[i] = v;
        }
    };
    if !fractional {
        for i in 0..n {
            let (u, v) = project([s[i], t[i], 0.0, q[i]]);
            put(out, i, g.bilinear_masked(texels, u, v, mask));
        }
        return;
    }
    let (mx, my) = (mask.0 as i32, mask.1 as i32);
    let done = blend_lanes_simd(path, texels, packed, g, (mx, my), ij, a, n, out);
    let w = g.w as usize;
    for i in done..n {
        let (xi, yi) = (ij[0][i], ij[1][i]);
        let idx = [
            (xi & mx) as usize,
            (xi.wrapping_add(1) & mx) as usize,
            (yi & my) as usize,
            (yi.wrapping_add(1) & my) as usize,
        ];
        put(out, i, Grid::blend(texels, w, idx, a[0][i], a[1][i]));
    }
}

/// Whether lookups of power-of-two repeat RGBA8 textures can keep their positions
/// ([`keeping`], [`kept`]): the chosen path runs the two passes ([`LanePath::Avx2`];
/// the AVX-512 pass is fused, and the scalar one has nothing to gain).
pub(super) fn keeps_positions() -> bool {
    LanePath::best() == LanePath::Avx2
}

/// The positions pass's results kept in four rows of lanes: the floors (as bits) and the
/// fractions.
fn kept_rows<const N: usize>(kept: &[[f32; N]; 4]) -> (&[[i32; N]; 2], &[[f32; N]; 2]) {
    let rows = kept.as_ptr();
    // SAFETY: `[[i32; N]; 2]` and `[[f32; N]; 2]` have the layout of two rows of `kept`,
    // every bit pattern is a valid i32 and f32, and the two halves do not overlap.
    unsafe {
        (
            &*(rows as *const [[i32; N]; 2]),
            &*(rows.add(2) as *const [[f32; N]; 2]),
        )
    }
}

/// [`kept_rows`], to write.
fn kept_rows_mut<const N: usize>(
    kept: &mut [[f32; N]; 4],
) -> (&mut [[i32; N]; 2], &mut [[f32; N]; 2]) {
    let rows = kept.as_mut_ptr();
    // SAFETY: as in `kept_rows`; the two halves are disjoint, so two `&mut` are sound.
    unsafe {
        (
            &mut *(rows as *mut [[i32; N]; 2]),
            &mut *(rows.add(2) as *mut [[f32; N]; 2]),
        )
    }
}

/// [`bilinear_pow2`] on `path`, its positions (pass 1) made into `kept` instead of
/// zeroed arrays of its own, for the lookups of other textures of the same size at the
/// same coordinates ([`kept`]); returns the word those need (whether every position was
/// below [`SMALL`]).
#[allow(clippy::too_many_arguments)]
pub(super) fn keeping<const N: usize>(
    path: LanePath,
    texels: &[[f32; 4]],
    packed: Option<&PackedRgba8>,
    g: Grid,
    mask: (i64, i64),
    coords: [&[f32; N]; 4],
    n: usize,
    kept: &mut [[f32; N]; 4],
    out: &mut [[f32; N]; 4],
) -> u64 {
    let n = n.min(N);
    let (w, h) = (g.w as u32, g.h as u32);
    let packed = packed.filter(|p| p.fits(w, h, Wrap::Repeat));
    let rows = kept_rows_mut(kept);
    u64::from(both_passes(
        path, texels, packed, g, mask, coords, n, rows, out,
    ))
}

/// [`bilinear_pow2`] on `path` from the positions [`keeping`] made of the same
/// coordinates, `n` and texture size (`word` what it returned): pass 2 alone, bit for
/// bit the same values, since the positions are a function of the coordinates and the
/// size only. Positions from anywhere else give wrong values but read nothing outside
/// the texture (every index is wrapped by the masks).
#[allow(clippy::too_many_arguments)]
pub(super) fn kept<const N: usize>(
    path: LanePath,
    texels: &[[f32; 4]],
    packed: Option<&PackedRgba8>,
    g: Grid,
    mask: (i64, i64),
    coords: [&[f32; N]; 4],
    kept: &[[f32; N]; 4],
    word: u64,
    n: usize,
    out: &mut [[f32; N]; 4],
) {
    let (w, h) = (g.w as u32, g.h as u32);
    let packed = packed.filter(|p| p.fits(w, h, Wrap::Repeat));
    let (ij, a) = kept_rows(kept);
    blend_at(
        path,
        texels,
        packed,
        g,
        mask,
        coords,
        (ij, a, word != 0),
        n,
        out,
    );
}

/// [`project`] of `(s, t, _, q)` written with selects instead of branches.
#[inline(always)]
fn project_lane(s: f32, t: f32, q: f32) -> (f32, f32) {
    let divide = q.is_finite() & (q != 0.0) & (q != 1.0);
    let (qs, qt) = (s / q, t / q);
    let u = if divide { qs } else { s };
    let v = if divide { qt } else { t };
    let fin = |x: f32| if x.is_finite() { x } else { 0.0 };
    (fin(u), fin(v))
}

/// Pass 1 of the power-of-two repeat bilinear lookup for lanes `0..n`: texel-space
/// position `(u W - 0.5, v H - 0.5)` of [`project_lane`]'s `(u, v)`, its floor (`ij`) and
/// fractions (`a`). Returns whether every position was below [`SMALL`] (so the floors are
/// exact). Compiled for AVX2 on the SIMD paths (8 lanes instead of SSE2's 4), and
/// without the two divisions when no lane's `q` asks for one (texture coordinates from
/// `uv` have q = 1): the same values either way, since [`project_lane`] then selects
/// `(s, t)` for every lane.
#[inline]
#[allow(clippy::too_many_arguments)]
fn positions_for<const N: usize>(
    path: LanePath,
    s: &[f32; N],
    t: &[f32; N],
    q: &[f32; N],
    size: (f32, f32),
    n: usize,
    ij: &mut [[i32; N]; 2],
    a: &mut [[f32; N]; 2],
) -> bool {
    let n = n.min(N);
    #[cfg(target_arch = "x86_64")]
    if path != LanePath::Scalar {
        // SAFETY: the AVX2 and AVX-512 paths are only chosen where the CPU has AVX2.
        return unsafe { positions_avx2(s, t, q, size, n, ij, a) };
    }
    positions(s, t, q, size, n, ij, a)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
unsafe fn positions_avx2<const N: usize>(
    s: &[f32; N],
    t: &[f32; N],
    q: &[f32; N],
    size: (f32, f32),
    n: usize,
    ij: &mut [[i32; N]; 2],
    a: &mut [[f32; N]; 2],
) -> bool {
    positions(s, t, q, size, n, ij, a)
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn positions<const N: usize>(
    s: &[f32; N],
    t: &[f32; N],
    q: &[f32; N],
    (wf, hf): (f32, f32),
    n: usize,
    ij: &mut [[i32; N]; 2],
    a: &mut [[f32; N]; 2],
) -> bool {
    // A count rather than `any`, so the scan vectorises (no early exit).
    let dividing = q[..n]
        .iter()
        .map(|&q| u32::from(q.is_finite() & (q != 0.0) & (q != 1.0)))
        .sum::<u32>();
    if dividing > 0 {
        positions_in(s, t, q, (wf, hf), n, true, ij, a)
    } else {
        positions_in(s, t, q, (wf, hf), n, false, ij, a)
    }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn positions_in<const N: usize>(
    s: &[f32; N],
    t: &[f32; N],
    q: &[f32; N],
    (wf, hf): (f32, f32),
    n: usize,
    divide: bool,
    ij: &mut [[i32; N]; 2],
    a: &mut [[f32; N]; 2],
) -> bool {
    let mut fractional = true;
    let [ix, iy] = ij;
    let [ax, ay] = a;
    let lanes = s[..n]
        .iter()
        .zip(&t[..n])
        .zip(&q[..n])
        .zip(ix[..n].iter_mut().zip(&mut iy[..n]))
        .zip(ax[..n].iter_mut().zip(&mut ay[..n]));
    for ((((&s, &t), &q), (xi, yi)), (fxo, fyo)) in lanes {
        let (u, v) = if divide {
            project_lane(s, t, q)
        } else {
            let fin = |x: f32| if x.is_finite() { x } else { 0.0 };
            (fin(s), fin(t))
        };
        let x = u * wf - 0.5;
        let y = v * hf - 0.5;
        fractional &= (x.abs() < SMALL) & (y.abs() < SMALL);
        let (fx, i) = floor_small(x);
        let (fy, j) = floor_small(y);
        *xi = i;
        *yi = j;
        *fxo = x - fx;
        *fyo = y - fy;
    }
    fractional
}

/// Pass 2, eight lanes at a time with AVX2 on the SIMD paths: wrap by mask, gather the four
/// texels, and blend in exactly [`Grid::blend`]'s order (separate multiplies and adds, no
/// FMA), so every value is bit for bit the scalar one. Returns how many lanes it did (a
/// multiple of 8; 0 on the scalar path); the caller does the rest.
#[inline]
#[allow(clippy::too_many_arguments)]
fn blend_lanes_simd<const N: usize>(
    path: LanePath,
    texels: &[[f32; 4]],
    packed: Option<&PackedRgba8>,
    g: Grid,
    mask: (i32, i32),
    ij: &[[i32; N]; 2],
    a: &[[f32; N]; 2],
    n: usize,
    out: &mut [[f32; N]; 4],
) -> usize {
    #[cfg(target_arch = "x86_64")]
    {
        let (w, h) = (g.w as usize, g.h as usize);
        // The masks keep every index below w * h; the gathers rely on it.
        let sized = texels.len() >= w * h
            && mask.0 as usize + 1 == w
            && mask.1 as usize + 1 == h
            && texels.len() < (i32::MAX as usize) / 4;
        if sized && path != LanePath::Scalar {
            if let Some(packed) = packed {
                if std::arch::is_x86_feature_detected!("fma") {
                    // SAFETY: AVX2 (the path) and FMA are present, and the caller checked
                    // `packed.fits` the level, so the 8-byte reads at `k = (j & my) * pitch
                    // + (i & mx)` and `k + pitch` end at texel `k + pitch + 1`, below
                    // `pitch * (h + 1) = packed.texels.len()`.
                    // `texels` holds `w * h` texels (checked above) for the f32 window.
                    return unsafe {
                        blend_lanes_u8_avx2(packed, texels, mask, ij, a, n.min(N), out)
                    };
                }
            }
            // SAFETY: AVX2 is present (the path), and every gathered index is
            // `(j & my) * w + (i & mx) < w * h <= texels.len()` texels (checked above).
            return unsafe { blend_lanes_avx2(texels, w, mask, ij, a, n.min(N), out) };
        }
    }
    let _ = (path, texels, packed, g, mask, ij, a, n, out);
    0
}

/// `c / 255` (f32 division, correctly rounded) of eight byte values `c` held as floats,
/// without a division: `c / 255 = c k_hi + c k_lo` with `k_hi = fl(1 / 255)` and `k_lo`
/// the rest, summed by one FMA (one rounding). `c / 255` is never within 2^-9 ulp of a
/// rounding boundary (its bits repeat `c` every 8), and the error of `c k_lo` is far below
/// that, so the rounding is the division's. Exact for all 256 bytes:
/// `unorm_fma_matches_division` checks every one, through this function. (It was a
/// product and a two-FMA residual correction before: three operations instead of two.)
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
unsafe fn unorm_avx2(c: std::arch::x86_64::__m256) -> std::arch::x86_64::__m256 {
    use std::arch::x86_64::*;
    let lo = _mm256_mul_ps(c, _mm256_set1_ps(UNORM_LO));
    _mm256_fmadd_ps(c, _mm256_set1_ps(1.0 / 255.0), lo)
}

/// `1 / 255 - fl(1 / 255)`, rounded to f32.
const UNORM_LO: f32 = (1.0f64 / 255.0 - (1.0f32 / 255.0) as f64) as f32;

/// [`blend_lanes_avx2`] reading the padded RGBA8 bytes ([`PackedRgba8`]): one 64-bit
/// gather element per lane and row fetches both texels of the row (adjacent thanks to the
/// padding), so eight lanes gather 16 elements instead of 32; `vshufps` splits the pairs,
/// `vpshufb` zero-extends each channel's byte (one operation instead of a shift and a
/// mask), [`unorm_avx2`] makes exactly the stored f32 `c / 255`, then the same blend, in
/// the same order, so every output is bit for bit the f32 path's. Groups whose footprints
/// read one pair of rows within eight texels (a magnified texture: fig2, projective) copy
/// the decoded `[f32; 4]` texels out of two rows' loads instead
/// ([`super::avx2::window_f32_masked`], the AVX-512 pass's window in eight lanes): no
/// gather, no conversion, the same texel values.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn blend_lanes_u8_avx2<const N: usize>(
    packed: &PackedRgba8,
    texels: &[[f32; 4]],
    mask: (i32, i32),
    ij: &[[i32; N]; 2],
    a: &[[f32; N]; 2],
    n: usize,
    out: &mut [[f32; N]; 4],
) -> usize {
    use std::arch::x86_64::*;
    let base = packed.texels.as_ptr() as *const i64;
    let (mx, my) = (_mm256_set1_epi32(mask.0), _mm256_set1_epi32(mask.1));
    let one = _mm256_set1_ps(1.0);
    let pitch = _mm256_set1_epi32(packed.pitch as i32);
    // `vshufps` of two gathers of lanes (0, 1, 4, 5) and (2, 3, 6, 7) yields lanes in order.
    let split = _mm256_setr_epi32(0, 1, 4, 5, 2, 3, 6, 7);
    // Byte `c` of each dword, zero-extended (0x80 selects zero).
    let channel: [__m256i; 4] = [0, 1, 2, 3].map(|c| {
        let z = -128i8;
        let b = c as i8;
        _mm256_setr_epi8(
            b,
            z,
            z,
            z,
            b + 4,
            z,
            z,
            z,
            b + 8,
            z,
            z,
            z,
            b + 12,
            z,
            z,
            z, //
            b,
            z,
            z,
            z,
            b + 4,
            z,
            z,
            z,
            b + 8,
            z,
            z,
            z,
            b + 12,
            z,
            z,
            z,
        )
    });
    let outs = [0, 1, 2, 3].map(|c| out[c].as_mut_ptr());
    let (f32s, w) = (texels.as_ptr() as *const f32, mask.0 + 1);
    let one_i = _mm256_set1_epi32(1);
    let mut i = 0;
    while i + 8 <= n {
        let xi = _mm256_loadu_si256(ij[0].as_ptr().add(i) as *const __m256i);
        let yi = _mm256_loadu_si256(ij[1].as_ptr().add(i) as *const __m256i);
        let ax = _mm256_loadu_ps(a[0].as_ptr().add(i));
        let ay = _mm256_loadu_ps(a[1].as_ptr().add(i));
        let bx = _mm256_sub_ps(one, ax);
        let by = _mm256_sub_ps(one, ay);
        let cols = (
            _mm256_and_si256(xi, mx),
            _mm256_and_si256(_mm256_add_epi32(xi, one_i), mx),
        );
        let rows = (
            _mm256_and_si256(yi, my),
            _mm256_and_si256(_mm256_add_epi32(yi, one_i), my),
        );
        if let Some(t) = super::avx2::window_f32_masked(f32s, w, cols, rows, 0xff) {
            for (c, &dst) in outs.iter().enumerate() {
                let (t00, t10, t01, t11) = (t[0][c], t[1][c], t[2][c], t[3][c]);
                let bottom = _mm256_add_ps(_mm256_mul_ps(t00, bx), _mm256_mul_ps(t10, ax));
                let top = _mm256_add_ps(_mm256_mul_ps(t01, bx), _mm256_mul_ps(t11, ax));
                let v = _mm256_add_ps(_mm256_mul_ps(bottom, by), _mm256_mul_ps(top, ay));
                _mm256_storeu_ps(dst.add(i), v);
            }
            i += 8;
            continue;
        }
        let row = rows.0;
        // The pitch and the row are below 2^15: one 16-bit multiply-add is the product.
        let k0 = _mm256_add_epi32(_mm256_madd_epi16(row, pitch), _mm256_and_si256(xi, mx));
        let k0 = _mm256_permutevar8x32_epi32(k0, split);
        let k1 = _mm256_add_epi32(k0, pitch);
        let pairs = |k: __m256i| {
            let lo = _mm256_i32gather_epi64::<4>(base, _mm256_castsi256_si128(k));
            let hi = _mm256_i32gather_epi64::<4>(base, _mm256_extracti128_si256::<1>(k));
            let (lo, hi) = (_mm256_castsi256_ps(lo), _mm256_castsi256_ps(hi));
            let left = _mm256_shuffle_ps::<0x88>(lo, hi);
            let right = _mm256_shuffle_ps::<0xdd>(lo, hi);
            (_mm256_castps_si256(left), _mm256_castps_si256(right))
        };
        let (p00, p10) = pairs(k0);
        let (p01, p11) = pairs(k1);
        for (c, &dst) in outs.iter().enumerate() {
            let texel =
                |p: __m256i| unorm_avx2(_mm256_cvtepi32_ps(_mm256_shuffle_epi8(p, channel[c])));
            let (t00, t10) = (texel(p00), texel(p10));
            let (t01, t11) = (texel(p01), texel(p11));
            let bottom = _mm256_add_ps(_mm256_mul_ps(t00, bx), _mm256_mul_ps(t10, ax));
            let top = _mm256_add_ps(_mm256_mul_ps(t01, bx), _mm256_mul_ps(t11, ax));
            let v = _mm256_add_ps(_mm256_mul_ps(bottom, by), _mm256_mul_ps(top, ay));
            _mm256_storeu_ps(dst.add(i), v);
        }
        i += 8;
    }
    i
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn blend_lanes_avx2<const N: usize>(
    texels: &[[f32; 4]],
    w: usize,
    mask: (i32, i32),
    ij: &[[i32; N]; 2],
    a: &[[f32; N]; 2],
    n: usize,
    out: &mut [[f32; N]; 4],
) -> usize {
    use std::arch::x86_64::*;
    let base = texels.as_ptr() as *const f32;
    let (mx, my) = (_mm256_set1_epi32(mask.0), _mm256_set1_epi32(mask.1));
    let one_i = _mm256_set1_epi32(1);
    let one = _mm256_set1_ps(1.0);
    let w4 = _mm256_set1_epi32(w as i32 * 4);
    let outs: [*mut f32; 4] = std::array::from_fn(|c| out[c].as_mut_ptr());
    let mut i = 0;
    while i + 8 <= n {
        let xi = _mm256_loadu_si256(ij[0].as_ptr().add(i) as *const __m256i);
        let yi = _mm256_loadu_si256(ij[1].as_ptr().add(i) as *const __m256i);
        let ax = _mm256_loadu_ps(a[0].as_ptr().add(i));
        let ay = _mm256_loadu_ps(a[1].as_ptr().add(i));
        let bx = _mm256_sub_ps(one, ax);
        let by = _mm256_sub_ps(one, ay);
        // Float offsets (4 per texel) of the columns and rows.
        let c0 = _mm256_slli_epi32(_mm256_and_si256(xi, mx), 2);
        let c1 = _mm256_slli_epi32(_mm256_and_si256(_mm256_add_epi32(xi, one_i), mx), 2);
        let r0 = _mm256_mullo_epi32(_mm256_and_si256(yi, my), w4);
        let r1 = _mm256_mullo_epi32(_mm256_and_si256(_mm256_add_epi32(yi, one_i), my), w4);
        let (k00, k10) = (_mm256_add_epi32(r0, c0), _mm256_add_epi32(r0, c1));
        let (k01, k11) = (_mm256_add_epi32(r1, c0), _mm256_add_epi32(r1, c1));
        for (c, &dst) in outs.iter().enumerate() {
            let p = base.add(c);
            let t00 = _mm256_i32gather_ps::<4>(p, k00);
            let t10 = _mm256_i32gather_ps::<4>(p, k10);
            let t01 = _mm256_i32gather_ps::<4>(p, k01);
            let t11 = _mm256_i32gather_ps::<4>(p, k11);
            let bottom = _mm256_add_ps(_mm256_mul_ps(t00, bx), _mm256_mul_ps(t10, ax));
            let top = _mm256_add_ps(_mm256_mul_ps(t01, bx), _mm256_mul_ps(t11, ax));
            let v = _mm256_add_ps(_mm256_mul_ps(bottom, by), _mm256_mul_ps(top, ay));
            _mm256_storeu_ps(dst.add(i), v);
        }
        i += 8;
    }
    i
}

/// 1.5 * 2^23: adding it to |x| < 2^22 rounds x to an integer held in the low mantissa bits.
const MAGIC: f32 = 12_582_912.0;
/// Below this magnitude [`floor_small`] is exact.
pub(super) const SMALL: f32 = 4_194_304.0;

/// `(floor(x), floor(x) as i32)` for |x| < 2^22 (other values give garbage, which the
/// caller discards), in float and integer operations only, so a loop of it vectorises:
/// round to an integer by the magic-number addition, then one down where that rounded up.
#[inline(always)]
fn floor_small(x: f32) -> (f32, i32) {
    let m = x + MAGIC;
    let r = m - MAGIC;
    let i = (m.to_bits() as i32).wrapping_sub(MAGIC.to_bits() as i32);
    let down = r > x;
    (if down { r - 1.0 } else { r }, i - i32::from(down))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn unorm_fma_matches_division() {
        use std::arch::x86_64::*;
        if !(is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma")) {
            return;
        }
        for c0 in (0..256).step_by(8) {
            let lanes: [f32; 8] = std::array::from_fn(|k| (c0 + k) as f32);
            let mut got = [0.0f32; 8];
            // SAFETY: AVX2 and FMA are present (checked above).
            unsafe {
                let v = unorm_avx2(_mm256_loadu_ps(lanes.as_ptr()));
                _mm256_storeu_ps(got.as_mut_ptr(), v);
            }
            for (k, g) in got.iter().enumerate() {
                let want = (c0 + k) as f32 / 255.0;
                assert_eq!(g.to_bits(), want.to_bits(), "byte {}", c0 + k);
            }
        }
    }
}

/// The timing harness of the AVX2 pass: the lookups of the peer scenes fig2 (four 256x256
/// textures, two coordinate sets, in the VM's order per batch) and projective (two, their
/// sets divided beforehand as the shared projection does), 2048x2048, a quarter of the
/// bands in the raster's order; each chunk of 16 batches timed nine times and the best of
/// each summed; each lookup's own two passes and the positions shared between the
/// lookups of one set (as `batched` does) alternated chunk by chunk in one binary:
/// `cargo test --release -p texshade-pipeline --lib avx2_rgba8_speed -- --ignored --nocapture`
#[cfg(all(test, target_arch = "x86_64"))]
mod speed {
    use super::super::{Filter, Format, Texture, Wrap};
    use super::*;
    use std::hint::black_box;
    use std::time::Instant;

    const N: usize = 128;
    type Lookup<'a> = dyn Fn(&Texture, &[[f32; N]; 4], &mut [[f32; N]; 4]) + 'a;
    /// Both coordinate sets of a batch.
    type Sets = [[[f32; N]; 4]; 2];
    type Scene<'a> = dyn Fn(&Sets, &mut [[f32; N]; 4]) + 'a;

    #[test]
    #[ignore]
    fn avx2_rgba8_speed() {
        if !keeps_positions() {
            return;
        }
        let textures: Vec<Texture> = (0..4u32)
            .map(|seed| {
                let bytes: Vec<u8> = (0..256 * 256 * 4u32)
                    .map(|k| {
                        ((k ^ seed.wrapping_mul(0x9e37_79b9)).wrapping_mul(2_654_435_761) >> 11)
                            as u8
                    })
                    .collect();
                Texture::from_rgba8(
                    256,
                    256,
                    &bytes,
                    Format::Unsigned,
                    Filter::Bilinear,
                    Wrap::Repeat,
                )
                .unwrap()
            })
            .collect();
        // The two passes each lookup on its own (what `sample_lanes` runs).
        let two = |tex: &Texture, c: &[[f32; N]; 4], out: &mut [[f32; N]; 4]| {
            tex.bilinear_lanes(LanePath::Avx2, c.each_ref(), N, out)
        };
        type Set = fn(f32, f32) -> [f32; 3];
        let fig2: [Set; 2] = [
            |u, v| [u, v, 1.0],
            |u, v| [1.7 * u + 0.1, 1.7 * v + 0.1, 1.0],
        ];
        let projective: [Set; 2] = [
            |u, v| {
                let q = 0.5 + u + 0.5 * v;
                [3.0 * u / q, 3.0 * v / q, 1.0]
            },
            |u, v| {
                let q = 1.5 - 0.5 * u + 0.25 * v;
                [(2.0 * u + v) / q, (2.0 * v - u) / q, 1.0]
            },
        ];
        let scenes: [(&str, &[Set; 2], &[usize]); 2] = [
            ("fig2", &fig2, &[0, 1, 0, 1]),
            ("projective", &projective, &[0, 1]),
        ];
        for (name, sets, order) in scenes {
            let batches: Vec<[[[f32; N]; 4]; 2]> = batches(sets);
            let lookups = (batches.len() * N * order.len()) as f64;
            let mut out = [[0.0f32; N]; 4];
            // The pipeline's shared positions: the first lookup at a set keeps them, the
            // others read them.
            // Kept across batches, as the VM's memo is.
            let kept =
                std::cell::RefCell::new([Box::new([[0.0f32; N]; 4]), Box::new([[0.0f32; N]; 4])]);
            let shared = |c: &[[[f32; N]; 4]; 2], out: &mut [[f32; N]; 4]| {
                let kept = &mut *kept.borrow_mut();
                let mut word = [None; 2];
                for (x, &set) in order.iter().enumerate() {
                    let tex = &textures[x];
                    match word[set] {
                        None => {
                            word[set] = Some(tex.sample_lanes_keeping(
                                c[set].each_ref(),
                                N,
                                &mut kept[set],
                                out,
                            ))
                        }
                        Some(w) => tex.sample_lanes_kept(c[set].each_ref(), &kept[set], w, N, out),
                    }
                    black_box(&out);
                }
            };
            let textures = &textures;
            let each = |run: &Lookup, c: &[[[f32; N]; 4]; 2], out: &mut [[f32; N]; 4]| {
                for (x, &set) in order.iter().enumerate() {
                    run(&textures[x], &c[set], out);
                    black_box(&out);
                }
            };
            let two = |c: &[[[f32; N]; 4]; 2], out: &mut [[f32; N]; 4]| each(&two, c, out);
            let runs: [&Scene; 2] = [&two, &shared];
            let mut best = [0.0f64; 2];
            for chunk in batches.chunks(16) {
                for (k, run) in runs.iter().enumerate() {
                    let mut b = f64::INFINITY;
                    for _ in 0..9 {
                        let t = Instant::now();
                        for c in chunk {
                            run(black_box(c), &mut out);
                        }
                        b = b.min(t.elapsed().as_secs_f64());
                    }
                    best[k] += b * 1e9 / lookups;
                }
            }
            println!(
                "{name}: ns/lookup: each lookup its two passes {:.3}, positions shared {:.3} ({:.3}x)",
                best[0],
                best[1],
                best[0] / best[1],
            );
        }
    }

    /// Both coordinate sets of each batch of a 2048x2048 quad, for every fourth band of
    /// 32x32 tiles, each tile's pixels in rows.
    fn batches(sets: &[fn(f32, f32) -> [f32; 3]; 2]) -> Vec<[[[f32; N]; 4]; 2]> {
        let size = 2048;
        let mut batches: Vec<[[[f32; N]; 4]; 2]> = Vec::new();
        let mut lane = N;
        for ty in (0..size / 32).step_by(4) {
            for tx in 0..size / 32 {
                for y in ty * 32..ty * 32 + 32 {
                    for x in tx * 32..tx * 32 + 32 {
                        if lane == N {
                            batches.push([[[0.0; N]; 4]; 2]);
                            lane = 0;
                        }
                        let (u, v) = (
                            (x as f32 + 0.5) / size as f32,
                            1.0 - (y as f32 + 0.5) / size as f32,
                        );
                        let b = batches.last_mut().unwrap();
                        for (k, set) in sets.iter().enumerate() {
                            let [s, t, q] = set(u, v);
                            (b[k][0][lane], b[k][1][lane], b[k][3][lane]) = (s, t, q);
                        }
                        lane += 1;
                    }
                }
            }
        }
        batches
    }
}
