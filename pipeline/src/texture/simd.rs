//! The vector operations the sampler kernels ([`super::kernel`]) are written in, with three
//! implementations: [`Portable`] (eight lanes of plain Rust, what the compiler makes of it
//! for the baseline target), [`Avx2`] (eight lanes, AVX2 and FMA) and [`Avx512`] (sixteen
//! lanes, AVX-512 F and BW). A kernel is one generic function; each copy is that function
//! instantiated for one [`Isa`] inside a `#[target_feature]` entry point, so every operation
//! inlines into the copy's own instructions.
//!
//! Every operation is the IEEE operation of the scalar reference ([`super::Texture::sample`]),
//! lane by lane, with the same NaN and signed-zero behaviour where a kernel can meet them:
//! `min(a, b)` is `if a < b { a } else { b }` and `max(a, b)` is `if a > b { a } else { b }`
//! (x86's `minps`/`maxps`), comparisons are ordered unless named otherwise, and nothing is
//! fused (no FMA) except in [`Isa::unorm_byte`], whose single rounding is proven exact there.

// Channels and lanes index several arrays at once.
#![allow(clippy::needless_range_loop)]

/// Whether the CPU runs each copy, and which one runs. Ordered narrowest first.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub(super) enum IsaKind {
    Portable,
    Avx2,
    Avx512,
}

impl IsaKind {
    /// The fastest copy the CPU runs up to the renderer's copy ([`Isa::detect`], which
    /// `TEXSHADE_ISA` forces), or the narrower one `TEXSHADE_TEXTURE_PATH` (`scalar`,
    /// `avx2`) names (the knob [`super::lanes::LanePath::best`] reads too). Decided once
    /// per process.
    ///
    /// [`Isa::detect`]: texshade_vm::exec::Isa::detect
    pub(super) fn best() -> IsaKind {
        static CHOSEN: std::sync::OnceLock<IsaKind> = std::sync::OnceLock::new();
        *CHOSEN.get_or_init(|| {
            let fastest = IsaKind::fastest();
            match std::env::var("TEXSHADE_TEXTURE_PATH").as_deref() {
                Ok("scalar") => IsaKind::Portable,
                Ok("avx2") if fastest != IsaKind::Portable => IsaKind::Avx2,
                _ => fastest,
            }
        })
    }

    /// The sampler's copy of the renderer's copy `isa`.
    pub(super) fn of(isa: texshade_vm::exec::Isa) -> IsaKind {
        use texshade_vm::exec::Isa;
        match isa {
            Isa::Portable => IsaKind::Portable,
            Isa::Avx2 => IsaKind::Avx2,
            Isa::Avx512 => IsaKind::Avx512,
        }
    }

    fn fastest() -> IsaKind {
        let cap = IsaKind::of(texshade_vm::exec::Isa::detect());
        let all = IsaKind::available();
        all.into_iter()
            .rfind(|&k| k <= cap)
            .unwrap_or(IsaKind::Portable)
    }

    /// Every copy this CPU runs, the portable one first.
    pub(super) fn available() -> Vec<IsaKind> {
        let mut v = vec![IsaKind::Portable];
        #[cfg(target_arch = "x86_64")]
        {
            if is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma") {
                v.push(IsaKind::Avx2);
                if is_x86_feature_detected!("avx512f") && is_x86_feature_detected!("avx512bw") {
                    v.push(IsaKind::Avx512);
                }
            }
        }
        v
    }
}

/// A set of lanes and the operations on them. Methods are `unsafe`: the caller runs them
/// only on a CPU with the implementation's features, and gathers only at valid indices.
#[allow(clippy::missing_safety_doc)]
pub(super) trait Isa: Copy {
    /// Lanes per vector.
    const W: usize;
    type F: Copy;
    type I: Copy;
    type M: Copy;

    unsafe fn load(p: *const f32) -> Self::F;
    unsafe fn store(p: *mut f32, v: Self::F);
    #[cfg_attr(not(test), allow(dead_code))]
    unsafe fn store_i(p: *mut i32, v: Self::I);
    #[cfg_attr(not(test), allow(dead_code))]
    unsafe fn load_i(p: *const i32) -> Self::I;
    unsafe fn splat(x: f32) -> Self::F;
    unsafe fn splat_i(x: i32) -> Self::I;
    unsafe fn add(a: Self::F, b: Self::F) -> Self::F;
    unsafe fn sub(a: Self::F, b: Self::F) -> Self::F;
    unsafe fn mul(a: Self::F, b: Self::F) -> Self::F;
    unsafe fn div(a: Self::F, b: Self::F) -> Self::F;
    /// `if a < b { a } else { b }`.
    unsafe fn min(a: Self::F, b: Self::F) -> Self::F;
    /// `if a > b { a } else { b }`.
    unsafe fn max(a: Self::F, b: Self::F) -> Self::F;
    /// Exact floor of every float (infinities stay).
    unsafe fn floor(a: Self::F) -> Self::F;
    unsafe fn sqrt(a: Self::F) -> Self::F;
    unsafe fn abs(a: Self::F) -> Self::F;
    unsafe fn neg(a: Self::F) -> Self::F;
    unsafe fn lt(a: Self::F, b: Self::F) -> Self::M;
    unsafe fn le(a: Self::F, b: Self::F) -> Self::M;
    unsafe fn gt(a: Self::F, b: Self::F) -> Self::M;
    unsafe fn ge(a: Self::F, b: Self::F) -> Self::M;
    unsafe fn eq(a: Self::F, b: Self::F) -> Self::M;
    /// `a != b` as Rust has it (true when either is NaN).
    unsafe fn ne(a: Self::F, b: Self::F) -> Self::M;
    unsafe fn finite(a: Self::F) -> Self::M;
    /// `if m { a } else { b }` per lane.
    unsafe fn sel(m: Self::M, a: Self::F, b: Self::F) -> Self::F;
    unsafe fn and_m(a: Self::M, b: Self::M) -> Self::M;
    unsafe fn not_m(a: Self::M) -> Self::M;
    /// Lane `l` set in bit `l`.
    unsafe fn bits(m: Self::M) -> u32;
    /// Truncation toward zero; the caller keeps the value in i32 range.
    unsafe fn to_i(a: Self::F) -> Self::I;
    unsafe fn add_i(a: Self::I, b: Self::I) -> Self::I;
    unsafe fn and_i(a: Self::I, b: Self::I) -> Self::I;
    unsafe fn mul_i(a: Self::I, b: Self::I) -> Self::I;
    /// `a * b` for `0 <= a, b < 2^15` (one 16-bit multiply-add).
    unsafe fn mul_small(a: Self::I, b: Self::I) -> Self::I;
    unsafe fn eq_i(a: Self::I, b: Self::I) -> Self::M;
    unsafe fn sel_i(m: Self::M, a: Self::I, b: Self::I) -> Self::I;
    unsafe fn min_i(a: Self::I, b: Self::I) -> Self::I;
    /// `base[idx]` per lane (f32 elements).
    unsafe fn gather_f(base: *const f32, idx: Self::I) -> Self::F;
    /// `base[idx]` per lane (u32 elements).
    unsafe fn gather_u(base: *const u32, idx: Self::I) -> Self::I;
    /// The two words at `base[idx]` and `base[idx + 1]` per lane (one 64-bit element).
    unsafe fn gather2(base: *const u32, idx: Self::I) -> (Self::I, Self::I);
    /// The bilinear footprints `[k, k + 1, k + pitch, k + pitch + 1]` (`k = j pitch + i`) of
    /// every lane from padded words (`pitch * (height + 1)` of them, `0 <= i < pitch - 1`,
    /// `0 <= j < height`) without a gather, where the copy can and the lanes' footprints fit
    /// one small window; `None` otherwise (the caller gathers).
    #[inline(always)]
    unsafe fn window(
        _words: *const u32,
        _pitch: i32,
        _height: i32,
        _i: Self::I,
        _j: Self::I,
    ) -> Option<[Self::I; 4]> {
        None
    }
    /// The bilinear footprints `[t(i0, j0), t(i1, j0), t(i0, j1), t(i1, j1)]` (four channels
    /// each) of every lane from `[f32; 4]` texels, `w` to a row (`w * h` of them, every
    /// index inside the level), without a gather, where the copy can and every lane reads
    /// the same two rows `j0`, `j1` and its columns `i0`, `i1` lie in one window of
    /// [`F32_WINDOW`] texels (neighbouring fragments of a magnified texture: fig2, clamp,
    /// the BRDF factors); `None` otherwise (the caller gathers). The texels are copied,
    /// not computed: the values are the reference's own.
    #[inline(always)]
    unsafe fn window_f32(
        _texels: *const f32,
        _w: i32,
        _i: (Self::I, Self::I),
        _j: (Self::I, Self::I),
    ) -> Option<[[Self::F; 4]; 4]> {
        None
    }
    /// `words[j pitch + i]` per lane (`0 <= i < pitch`, row `j` readable) without a gather,
    /// where the copy can and every lane reads the same row within one window of
    /// [`ROW_WINDOW`] words (nearest and depth lookups of neighbouring fragments); `None`
    /// otherwise.
    #[inline(always)]
    unsafe fn window_row(
        _words: *const u32,
        _pitch: i32,
        _i: Self::I,
        _j: Self::I,
    ) -> Option<Self::I> {
        None
    }
    /// The four channels of texels `[(i0, j0), (i1, j0), (i0, j1), (i1, j1)]` of every
    /// lane from channel planes (channel `c` of texel `(i, j)` at `planes[c * stride + j *
    /// pitch + i]`, each plane readable 32 floats past any texel: [`super::mip`]), without
    /// a gather, where the copy can and the live lanes (bits of `live`) read the same two
    /// rows and columns within 32 of each other; `None` otherwise (the caller gathers).
    /// Lanes outside `live` read any texel of those rows.
    #[inline(always)]
    unsafe fn plane_window(
        _planes: *const f32,
        _stride: usize,
        _pitch: i32,
        _i: [Self::I; 2],
        _j: [Self::I; 2],
        _live: u32,
    ) -> Option<[[Self::F; 4]; 4]> {
        None
    }
    /// The bits of each lane as an f32.
    unsafe fn cast_f(a: Self::I) -> Self::F;
    /// Byte `c` (0 = low) of each lane's word, as `byte as f32 / 255.0`, bit for bit.
    unsafe fn unorm_byte(words: Self::I, c: u32) -> Self::F;
    /// `g.rem_euclid(n)` of an integral `g` with `|g| <= 2^40` and `2 <= n <= 2^14`
    /// (`inv = 1 / n` in f64): in f64, `g - n floor(g inv)` is exact (every term is an
    /// integer below 2^53) and the floor is off by at most one (the quotient's error is
    /// below 2^-12), which one correction each way repairs.
    unsafe fn rem_any(g: Self::F, n: i32, inv: f64) -> Self::I;
}

/// Eight lanes of plain Rust.
#[derive(Clone, Copy)]
pub(super) struct Portable;

const PW: usize = 8;

#[inline(always)]
fn map<T: Copy, U: Copy + Default>(a: [T; PW], f: impl Fn(T) -> U) -> [U; PW] {
    let mut o = [U::default(); PW];
    for l in 0..PW {
        o[l] = f(a[l]);
    }
    o
}

#[inline(always)]
fn zip<T: Copy, U: Copy, V: Copy + Default>(
    a: [T; PW],
    b: [U; PW],
    f: impl Fn(T, U) -> V,
) -> [V; PW] {
    let mut o = [V::default(); PW];
    for l in 0..PW {
        o[l] = f(a[l], b[l]);
    }
    o
}

impl Isa for Portable {
    const W: usize = PW;
    type F = [f32; PW];
    type I = [i32; PW];
    type M = [bool; PW];

    #[inline(always)]
    unsafe fn load(p: *const f32) -> Self::F {
        std::ptr::read_unaligned(p as *const [f32; PW])
    }
    #[inline(always)]
    unsafe fn store(p: *mut f32, v: Self::F) {
        std::ptr::write_unaligned(p as *mut [f32; PW], v)
    }
    #[inline(always)]
    unsafe fn store_i(p: *mut i32, v: Self::I) {
        std::ptr::write_unaligned(p as *mut [i32; PW], v)
    }
    #[inline(always)]
    unsafe fn load_i(p: *const i32) -> Self::I {
        std::ptr::read_unaligned(p as *const [i32; PW])
    }
    #[inline(always)]
    unsafe fn splat(x: f32) -> Self::F {
        [x; PW]
    }
    #[inline(always)]
    unsafe fn splat_i(x: i32) -> Self::I {
        [x; PW]
    }
    #[inline(always)]
    unsafe fn add(a: Self::F, b: Self::F) -> Self::F {
        zip(a, b, |a, b| a + b)
    }
    #[inline(always)]
    unsafe fn sub(a: Self::F, b: Self::F) -> Self::F {
        zip(a, b, |a, b| a - b)
    }
    #[inline(always)]
    unsafe fn mul(a: Self::F, b: Self::F) -> Self::F {
        zip(a, b, |a, b| a * b)
    }
    #[inline(always)]
    unsafe fn div(a: Self::F, b: Self::F) -> Self::F {
        zip(a, b, |a, b| a / b)
    }
    #[inline(always)]
    unsafe fn min(a: Self::F, b: Self::F) -> Self::F {
        zip(a, b, |a, b| if a < b { a } else { b })
    }
    #[inline(always)]
    unsafe fn max(a: Self::F, b: Self::F) -> Self::F {
        zip(a, b, |a, b| if a > b { a } else { b })
    }
    #[inline(always)]
    unsafe fn floor(a: Self::F) -> Self::F {
        map(a, f32::floor)
    }
    #[inline(always)]
    unsafe fn sqrt(a: Self::F) -> Self::F {
        map(a, f32::sqrt)
    }
    #[inline(always)]
    unsafe fn abs(a: Self::F) -> Self::F {
        map(a, f32::abs)
    }
    #[inline(always)]
    unsafe fn neg(a: Self::F) -> Self::F {
        map(a, |a| -a)
    }
    #[inline(always)]
    unsafe fn lt(a: Self::F, b: Self::F) -> Self::M {
        zip(a, b, |a, b| a < b)
    }
    #[inline(always)]
    unsafe fn le(a: Self::F, b: Self::F) -> Self::M {
        zip(a, b, |a, b| a <= b)
    }
    #[inline(always)]
    unsafe fn gt(a: Self::F, b: Self::F) -> Self::M {
        zip(a, b, |a, b| a > b)
    }
    #[inline(always)]
    unsafe fn ge(a: Self::F, b: Self::F) -> Self::M {
        zip(a, b, |a, b| a >= b)
    }
    #[inline(always)]
    unsafe fn eq(a: Self::F, b: Self::F) -> Self::M {
        zip(a, b, |a, b| a == b)
    }
    #[inline(always)]
    unsafe fn ne(a: Self::F, b: Self::F) -> Self::M {
        zip(a, b, |a, b| a != b)
    }
    #[inline(always)]
    unsafe fn finite(a: Self::F) -> Self::M {
        map(a, f32::is_finite)
    }
    #[inline(always)]
    unsafe fn sel(m: Self::M, a: Self::F, b: Self::F) -> Self::F {
        let mut o = b;
        for l in 0..PW {
            if m[l] {
                o[l] = a[l];
            }
        }
        o
    }
    #[inline(always)]
    unsafe fn and_m(a: Self::M, b: Self::M) -> Self::M {
        zip(a, b, |a, b| a & b)
    }
    #[inline(always)]
    unsafe fn not_m(a: Self::M) -> Self::M {
        map(a, |a| !a)
    }
    #[inline(always)]
    unsafe fn bits(m: Self::M) -> u32 {
        (0..PW).map(|l| u32::from(m[l]) << l).sum()
    }
    #[inline(always)]
    unsafe fn to_i(a: Self::F) -> Self::I {
        map(a, |a| a as i32)
    }
    #[inline(always)]
    unsafe fn add_i(a: Self::I, b: Self::I) -> Self::I {
        zip(a, b, i32::wrapping_add)
    }
    #[inline(always)]
    unsafe fn and_i(a: Self::I, b: Self::I) -> Self::I {
        zip(a, b, |a, b| a & b)
    }
    #[inline(always)]
    unsafe fn mul_i(a: Self::I, b: Self::I) -> Self::I {
        zip(a, b, i32::wrapping_mul)
    }
    #[inline(always)]
    unsafe fn mul_small(a: Self::I, b: Self::I) -> Self::I {
        zip(a, b, i32::wrapping_mul)
    }
    #[inline(always)]
    unsafe fn eq_i(a: Self::I, b: Self::I) -> Self::M {
        zip(a, b, |a, b| a == b)
    }
    #[inline(always)]
    unsafe fn sel_i(m: Self::M, a: Self::I, b: Self::I) -> Self::I {
        let mut o = b;
        for l in 0..PW {
            if m[l] {
                o[l] = a[l];
            }
        }
        o
    }
    #[inline(always)]
    unsafe fn min_i(a: Self::I, b: Self::I) -> Self::I {
        zip(a, b, i32::min)
    }
    #[inline(always)]
    unsafe fn gather_f(base: *const f32, idx: Self::I) -> Self::F {
        map(idx, |k| *base.offset(k as isize))
    }
    #[inline(always)]
    unsafe fn gather_u(base: *const u32, idx: Self::I) -> Self::I {
        map(idx, |k| *base.offset(k as isize) as i32)
    }
    #[inline(always)]
    unsafe fn gather2(base: *const u32, idx: Self::I) -> (Self::I, Self::I) {
        let a = map(idx, |k| *base.offset(k as isize) as i32);
        let b = map(idx, |k| *base.offset(k as isize + 1) as i32);
        (a, b)
    }
    #[inline(always)]
    unsafe fn cast_f(a: Self::I) -> Self::F {
        map(a, |a| f32::from_bits(a as u32))
    }
    #[inline(always)]
    unsafe fn unorm_byte(words: Self::I, c: u32) -> Self::F {
        map(words, |w| ((w as u32 >> (8 * c)) & 0xff) as f32 / 255.0)
    }
    #[inline(always)]
    unsafe fn rem_any(g: Self::F, n: i32, _inv: f64) -> Self::I {
        map(g, |g| (g as i64).rem_euclid(n as i64) as i32)
    }
}

/// Texels per row of [`Isa::window_f32`]'s window (two 64-byte loads of `[f32; 4]`).
pub(super) const F32_WINDOW: usize = 8;
/// Words of [`Isa::window_row`]'s window (one 64-byte load).
pub(super) const ROW_WINDOW: usize = 16;

/// `1 / 255 - fl(1 / 255)`, rounded to f32 (see [`Isa::unorm_byte`] of [`Avx2`]).
#[cfg(target_arch = "x86_64")]
const UNORM_LO: f32 = (1.0f64 / 255.0 - (1.0f32 / 255.0) as f64) as f32;

#[cfg(target_arch = "x86_64")]
pub(super) use x86::{window_f32_masked, Avx2, Avx512};

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{Isa, UNORM_LO};
    use std::arch::x86_64::*;

    /// Eight lanes in AVX2 registers (the CPU also has FMA).
    #[derive(Clone, Copy)]
    pub(in crate::texture) struct Avx2;

    /// Sixteen lanes in AVX-512 registers (F and BW).
    #[derive(Clone, Copy)]
    pub(in crate::texture) struct Avx512;

    impl Isa for Avx2 {
        const W: usize = 8;
        type F = __m256;
        type I = __m256i;
        type M = __m256;

        #[inline(always)]
        unsafe fn load(p: *const f32) -> __m256 {
            _mm256_loadu_ps(p)
        }
        #[inline(always)]
        unsafe fn store(p: *mut f32, v: __m256) {
            _mm256_storeu_ps(p, v)
        }
        #[inline(always)]
        unsafe fn store_i(p: *mut i32, v: __m256i) {
            _mm256_storeu_si256(p as *mut __m256i, v)
        }
        #[inline(always)]
        unsafe fn load_i(p: *const i32) -> __m256i {
            _mm256_loadu_si256(p as *const __m256i)
        }
        #[inline(always)]
        unsafe fn splat(x: f32) -> __m256 {
            _mm256_set1_ps(x)
        }
        #[inline(always)]
        unsafe fn splat_i(x: i32) -> __m256i {
            _mm256_set1_epi32(x)
        }
        #[inline(always)]
        unsafe fn add(a: __m256, b: __m256) -> __m256 {
            _mm256_add_ps(a, b)
        }
        #[inline(always)]
        unsafe fn sub(a: __m256, b: __m256) -> __m256 {
            _mm256_sub_ps(a, b)
        }
        #[inline(always)]
        unsafe fn mul(a: __m256, b: __m256) -> __m256 {
            _mm256_mul_ps(a, b)
        }
        #[inline(always)]
        unsafe fn div(a: __m256, b: __m256) -> __m256 {
            _mm256_div_ps(a, b)
        }
        #[inline(always)]
        unsafe fn min(a: __m256, b: __m256) -> __m256 {
            _mm256_min_ps(a, b)
        }
        #[inline(always)]
        unsafe fn max(a: __m256, b: __m256) -> __m256 {
            _mm256_max_ps(a, b)
        }
        #[inline(always)]
        unsafe fn floor(a: __m256) -> __m256 {
            _mm256_round_ps::<{ _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC }>(a)
        }
        #[inline(always)]
        unsafe fn sqrt(a: __m256) -> __m256 {
            _mm256_sqrt_ps(a)
        }
        #[inline(always)]
        unsafe fn abs(a: __m256) -> __m256 {
            _mm256_and_ps(a, _mm256_castsi256_ps(_mm256_set1_epi32(0x7fff_ffff)))
        }
        #[inline(always)]
        unsafe fn neg(a: __m256) -> __m256 {
            _mm256_xor_ps(a, _mm256_set1_ps(-0.0))
        }
        #[inline(always)]
        unsafe fn lt(a: __m256, b: __m256) -> __m256 {
            _mm256_cmp_ps::<_CMP_LT_OQ>(a, b)
        }
        #[inline(always)]
        unsafe fn le(a: __m256, b: __m256) -> __m256 {
            _mm256_cmp_ps::<_CMP_LE_OQ>(a, b)
        }
        #[inline(always)]
        unsafe fn gt(a: __m256, b: __m256) -> __m256 {
            _mm256_cmp_ps::<_CMP_GT_OQ>(a, b)
        }
        #[inline(always)]
        unsafe fn ge(a: __m256, b: __m256) -> __m256 {
            _mm256_cmp_ps::<_CMP_GE_OQ>(a, b)
        }
        #[inline(always)]
        unsafe fn eq(a: __m256, b: __m256) -> __m256 {
            _mm256_cmp_ps::<_CMP_EQ_OQ>(a, b)
        }
        #[inline(always)]
        unsafe fn ne(a: __m256, b: __m256) -> __m256 {
            _mm256_cmp_ps::<_CMP_NEQ_UQ>(a, b)
        }
        #[inline(always)]
        unsafe fn finite(a: __m256) -> __m256 {
            Self::lt(Self::abs(a), _mm256_set1_ps(f32::INFINITY))
        }
        #[inline(always)]
        unsafe fn sel(m: __m256, a: __m256, b: __m256) -> __m256 {
            _mm256_blendv_ps(b, a, m)
        }
        #[inline(always)]
        unsafe fn and_m(a: __m256, b: __m256) -> __m256 {
            _mm256_and_ps(a, b)
        }
        #[inline(always)]
        unsafe fn not_m(a: __m256) -> __m256 {
            _mm256_xor_ps(a, _mm256_castsi256_ps(_mm256_set1_epi32(-1)))
        }
        #[inline(always)]
        unsafe fn bits(m: __m256) -> u32 {
            _mm256_movemask_ps(m) as u32
        }
        #[inline(always)]
        unsafe fn to_i(a: __m256) -> __m256i {
            _mm256_cvttps_epi32(a)
        }
        #[inline(always)]
        unsafe fn add_i(a: __m256i, b: __m256i) -> __m256i {
            _mm256_add_epi32(a, b)
        }
        #[inline(always)]
        unsafe fn and_i(a: __m256i, b: __m256i) -> __m256i {
            _mm256_and_si256(a, b)
        }
        #[inline(always)]
        unsafe fn mul_i(a: __m256i, b: __m256i) -> __m256i {
            _mm256_mullo_epi32(a, b)
        }
        #[inline(always)]
        unsafe fn mul_small(a: __m256i, b: __m256i) -> __m256i {
            _mm256_madd_epi16(a, b)
        }
        #[inline(always)]
        unsafe fn eq_i(a: __m256i, b: __m256i) -> __m256 {
            _mm256_castsi256_ps(_mm256_cmpeq_epi32(a, b))
        }
        #[inline(always)]
        unsafe fn sel_i(m: __m256, a: __m256i, b: __m256i) -> __m256i {
            _mm256_castps_si256(_mm256_blendv_ps(
                _mm256_castsi256_ps(b),
                _mm256_castsi256_ps(a),
                m,
            ))
        }
        #[inline(always)]
        unsafe fn min_i(a: __m256i, b: __m256i) -> __m256i {
            _mm256_min_epi32(a, b)
        }
        #[inline(always)]
        unsafe fn gather_f(base: *const f32, idx: __m256i) -> __m256 {
            _mm256_i32gather_ps::<4>(base, idx)
        }
        #[inline(always)]
        unsafe fn gather_u(base: *const u32, idx: __m256i) -> __m256i {
            _mm256_i32gather_epi32::<4>(base as *const i32, idx)
        }
        /// Two 64-bit gathers of four lanes each, the lanes permuted first so that
        /// `vshufps` of the two leaves them in order.
        #[inline(always)]
        unsafe fn gather2(base: *const u32, idx: __m256i) -> (__m256i, __m256i) {
            let k = _mm256_permutevar8x32_epi32(idx, _mm256_setr_epi32(0, 1, 4, 5, 2, 3, 6, 7));
            let b = base as *const i64;
            let lo = _mm256_castsi256_ps(_mm256_i32gather_epi64::<4>(b, _mm256_castsi256_si128(k)));
            let hi = _mm256_castsi256_ps(_mm256_i32gather_epi64::<4>(
                b,
                _mm256_extracti128_si256::<1>(k),
            ));
            (
                _mm256_castps_si256(_mm256_shuffle_ps::<0x88>(lo, hi)),
                _mm256_castps_si256(_mm256_shuffle_ps::<0xdd>(lo, hi)),
            )
        }
        /// Two rows' loads and a `vpermps` per texel and channel (`texture::avx2`).
        #[inline(always)]
        unsafe fn window_f32(
            texels: *const f32,
            w: i32,
            i: (__m256i, __m256i),
            j: (__m256i, __m256i),
        ) -> Option<[[__m256; 4]; 4]> {
            crate::texture::avx2::window_f32_masked(texels, w, i, j, 0xff)
        }
        /// Two loads of the row, a `vpermd` of each and a blend (`texture::avx2`).
        #[inline(always)]
        unsafe fn window_row(
            words: *const u32,
            pitch: i32,
            i: __m256i,
            j: __m256i,
        ) -> Option<__m256i> {
            crate::texture::avx2::window_row(words, pitch, i, j)
        }
        /// One or two loads per row and channel and a `vpermps` per texel (`texture::avx2`).
        #[inline(always)]
        unsafe fn plane_window(
            planes: *const f32,
            stride: usize,
            pitch: i32,
            i: [__m256i; 2],
            j: [__m256i; 2],
            live: u32,
        ) -> Option<[[__m256; 4]; 4]> {
            crate::texture::avx2::plane_window(planes, stride, pitch, i, j, live)
        }
        #[inline(always)]
        unsafe fn cast_f(a: __m256i) -> __m256 {
            _mm256_castsi256_ps(a)
        }
        /// `c / 255 = c k_hi + c k_lo` with `k_hi = fl(1 / 255)`, summed by one FMA: `c / 255`
        /// is never within 2^-9 ulp of a rounding boundary (its bits repeat `c` every 8), and
        /// the error of `c k_lo` is far below that, so the rounding is the division's
        /// (`lanes::unorm_fma_matches_division` and this module's tests check all 256).
        #[inline(always)]
        unsafe fn unorm_byte(words: __m256i, c: u32) -> __m256 {
            let b = _mm256_and_si256(
                _mm256_srlv_epi32(words, _mm256_set1_epi32(8 * c as i32)),
                _mm256_set1_epi32(0xff),
            );
            let x = _mm256_cvtepi32_ps(b);
            let lo = _mm256_mul_ps(x, _mm256_set1_ps(UNORM_LO));
            _mm256_fmadd_ps(x, _mm256_set1_ps(1.0 / 255.0), lo)
        }
        #[inline(always)]
        unsafe fn rem_any(g: __m256, n: i32, inv: f64) -> __m256i {
            let (nd, invd) = (_mm256_set1_pd(n as f64), _mm256_set1_pd(inv));
            let half = |d: __m256d| {
                let q = _mm256_round_pd::<{ _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC }>(
                    _mm256_mul_pd(d, invd),
                );
                _mm256_cvtpd_epi32(_mm256_sub_pd(d, _mm256_mul_pd(q, nd)))
            };
            let lo = half(_mm256_cvtps_pd(_mm256_castps256_ps128(g)));
            let hi = half(_mm256_cvtps_pd(_mm256_extractf128_ps::<1>(g)));
            let r = _mm256_set_m128i(hi, lo);
            let ni = _mm256_set1_epi32(n);
            // r in [-n, 2n): add n where negative, subtract it where n or more.
            let r = _mm256_add_epi32(
                r,
                _mm256_and_si256(_mm256_cmpgt_epi32(_mm256_setzero_si256(), r), ni),
            );
            let over = _mm256_cmpgt_epi32(r, _mm256_set1_epi32(n - 1));
            _mm256_sub_epi32(r, _mm256_and_si256(over, ni))
        }
    }

    const FLOOR: i32 = _MM_FROUND_TO_NEG_INF | _MM_FROUND_NO_EXC;

    /// [`Isa::window_f32`] of [`Avx512`] for the lanes of `live` only (the others' values
    /// are unspecified): also the fused RGBA8 pass's window (`avx512.rs`).
    #[inline(always)]
    pub(in crate::texture) unsafe fn window_f32_masked(
        texels: *const f32,
        w: i32,
        (i0, i1): (__m512i, __m512i),
        (j0, j1): (__m512i, __m512i),
        live: __mmask16,
    ) -> Option<[[__m512; 4]; 4]> {
        const SPAN: i32 = super::F32_WINDOW as i32;
        if w < SPAN {
            return None;
        }
        let c0 = _mm_cvtsi128_si32(_mm512_castsi512_si128(i0));
        let r0 = _mm_cvtsi128_si32(_mm512_castsi512_si128(j0));
        let r1 = _mm_cvtsi128_si32(_mm512_castsi512_si128(j1));
        let rows = _mm512_mask_cmpeq_epi32_mask(live, j0, _mm512_set1_epi32(r0))
            & _mm512_mask_cmpeq_epi32_mask(live, j1, _mm512_set1_epi32(r1));
        let cb = (c0 - 2).clamp(0, w - SPAN);
        let base = _mm512_set1_epi32(cb);
        let (d0, d1) = (_mm512_sub_epi32(i0, base), _mm512_sub_epi32(i1, base));
        let edge = _mm512_set1_epi32(SPAN - 1);
        let cols = _mm512_mask_cmple_epu32_mask(live, d0, edge)
            & _mm512_mask_cmple_epu32_mask(live, d1, edge);
        if rows & cols != live {
            return None;
        }
        let at = |r: i32| texels.add((r as usize * w as usize + cb as usize) * 4);
        let (p0, p1) = (at(r0), at(r1));
        let (a0, b0) = (_mm512_loadu_ps(p0), _mm512_loadu_ps(p0.add(16)));
        let (a1, b1) = (_mm512_loadu_ps(p1), _mm512_loadu_ps(p1.add(16)));
        let (k0, k1) = (_mm512_slli_epi32::<2>(d0), _mm512_slli_epi32::<2>(d1));
        let zero = _mm512_setzero_ps();
        let mut t = [[zero; 4]; 4];
        for c in 0..4 {
            let add = _mm512_set1_epi32(c as i32);
            let (k0, k1) = (_mm512_add_epi32(k0, add), _mm512_add_epi32(k1, add));
            t[0][c] = _mm512_permutex2var_ps(a0, k0, b0);
            t[1][c] = _mm512_permutex2var_ps(a0, k1, b0);
            t[2][c] = _mm512_permutex2var_ps(a1, k0, b1);
            t[3][c] = _mm512_permutex2var_ps(a1, k1, b1);
        }
        Some(t)
    }

    impl Isa for Avx512 {
        const W: usize = 16;
        type F = __m512;
        type I = __m512i;
        type M = __mmask16;

        #[inline(always)]
        unsafe fn load(p: *const f32) -> __m512 {
            _mm512_loadu_ps(p)
        }
        #[inline(always)]
        unsafe fn store(p: *mut f32, v: __m512) {
            _mm512_storeu_ps(p, v)
        }
        #[inline(always)]
        unsafe fn store_i(p: *mut i32, v: __m512i) {
            _mm512_storeu_si512(p as *mut __m512i, v)
        }
        #[inline(always)]
        unsafe fn load_i(p: *const i32) -> __m512i {
            _mm512_loadu_si512(p as *const __m512i)
        }
        #[inline(always)]
        unsafe fn splat(x: f32) -> __m512 {
            _mm512_set1_ps(x)
        }
        #[inline(always)]
        unsafe fn splat_i(x: i32) -> __m512i {
            _mm512_set1_epi32(x)
        }
        #[inline(always)]
        unsafe fn add(a: __m512, b: __m512) -> __m512 {
            _mm512_add_ps(a, b)
        }
        #[inline(always)]
        unsafe fn sub(a: __m512, b: __m512) -> __m512 {
            _mm512_sub_ps(a, b)
        }
        #[inline(always)]
        unsafe fn mul(a: __m512, b: __m512) -> __m512 {
            _mm512_mul_ps(a, b)
        }
        #[inline(always)]
        unsafe fn div(a: __m512, b: __m512) -> __m512 {
            _mm512_div_ps(a, b)
        }
        #[inline(always)]
        unsafe fn min(a: __m512, b: __m512) -> __m512 {
            _mm512_min_ps(a, b)
        }
        #[inline(always)]
        unsafe fn max(a: __m512, b: __m512) -> __m512 {
            _mm512_max_ps(a, b)
        }
        #[inline(always)]
        unsafe fn floor(a: __m512) -> __m512 {
            _mm512_roundscale_ps::<FLOOR>(a)
        }
        #[inline(always)]
        unsafe fn sqrt(a: __m512) -> __m512 {
            _mm512_sqrt_ps(a)
        }
        #[inline(always)]
        unsafe fn abs(a: __m512) -> __m512 {
            _mm512_castsi512_ps(_mm512_and_si512(
                _mm512_castps_si512(a),
                _mm512_set1_epi32(0x7fff_ffff),
            ))
        }
        #[inline(always)]
        unsafe fn neg(a: __m512) -> __m512 {
            _mm512_castsi512_ps(_mm512_xor_si512(
                _mm512_castps_si512(a),
                _mm512_set1_epi32(i32::MIN),
            ))
        }
        #[inline(always)]
        unsafe fn lt(a: __m512, b: __m512) -> __mmask16 {
            _mm512_cmp_ps_mask::<_CMP_LT_OQ>(a, b)
        }
        #[inline(always)]
        unsafe fn le(a: __m512, b: __m512) -> __mmask16 {
            _mm512_cmp_ps_mask::<_CMP_LE_OQ>(a, b)
        }
        #[inline(always)]
        unsafe fn gt(a: __m512, b: __m512) -> __mmask16 {
            _mm512_cmp_ps_mask::<_CMP_GT_OQ>(a, b)
        }
        #[inline(always)]
        unsafe fn ge(a: __m512, b: __m512) -> __mmask16 {
            _mm512_cmp_ps_mask::<_CMP_GE_OQ>(a, b)
        }
        #[inline(always)]
        unsafe fn eq(a: __m512, b: __m512) -> __mmask16 {
            _mm512_cmp_ps_mask::<_CMP_EQ_OQ>(a, b)
        }
        #[inline(always)]
        unsafe fn ne(a: __m512, b: __m512) -> __mmask16 {
            _mm512_cmp_ps_mask::<_CMP_NEQ_UQ>(a, b)
        }
        #[inline(always)]
        unsafe fn finite(a: __m512) -> __mmask16 {
            Self::lt(Self::abs(a), _mm512_set1_ps(f32::INFINITY))
        }
        #[inline(always)]
        unsafe fn sel(m: __mmask16, a: __m512, b: __m512) -> __m512 {
            _mm512_mask_blend_ps(m, b, a)
        }
        #[inline(always)]
        unsafe fn and_m(a: __mmask16, b: __mmask16) -> __mmask16 {
            a & b
        }
        #[inline(always)]
        unsafe fn not_m(a: __mmask16) -> __mmask16 {
            !a
        }
        #[inline(always)]
        unsafe fn bits(m: __mmask16) -> u32 {
            m as u32
        }
        #[inline(always)]
        unsafe fn to_i(a: __m512) -> __m512i {
            _mm512_cvttps_epi32(a)
        }
        #[inline(always)]
        unsafe fn add_i(a: __m512i, b: __m512i) -> __m512i {
            _mm512_add_epi32(a, b)
        }
        #[inline(always)]
        unsafe fn and_i(a: __m512i, b: __m512i) -> __m512i {
            _mm512_and_si512(a, b)
        }
        #[inline(always)]
        unsafe fn mul_i(a: __m512i, b: __m512i) -> __m512i {
            _mm512_mullo_epi32(a, b)
        }
        #[inline(always)]
        unsafe fn mul_small(a: __m512i, b: __m512i) -> __m512i {
            _mm512_madd_epi16(a, b)
        }
        #[inline(always)]
        unsafe fn eq_i(a: __m512i, b: __m512i) -> __mmask16 {
            _mm512_cmpeq_epi32_mask(a, b)
        }
        #[inline(always)]
        unsafe fn sel_i(m: __mmask16, a: __m512i, b: __m512i) -> __m512i {
            _mm512_mask_blend_epi32(m, b, a)
        }
        #[inline(always)]
        unsafe fn min_i(a: __m512i, b: __m512i) -> __m512i {
            _mm512_min_epi32(a, b)
        }
        #[inline(always)]
        unsafe fn gather_f(base: *const f32, idx: __m512i) -> __m512 {
            _mm512_i32gather_ps::<4>(idx, base)
        }
        #[inline(always)]
        unsafe fn gather_u(base: *const u32, idx: __m512i) -> __m512i {
            _mm512_i32gather_epi32::<4>(idx, base as *const i32)
        }
        /// Columns `cb..cb + 16` of rows `rb..rb + 3` as three 64-byte loads (centred on
        /// lane 0's column where the row allows), each lane's four words picked by
        /// `vpermt2d`: for groups whose columns lie within 15 of each other and whose rows
        /// are two adjacent ones, as neighbouring fragments' are (the fused RGBA8 path in
        /// `avx512.rs` does the same with bytes). Every load is inside the words: `cb + 16
        /// <= pitch`, and the third row is clamped to the padding row `height`.
        #[inline(always)]
        unsafe fn window(
            words: *const u32,
            pitch: i32,
            height: i32,
            i: __m512i,
            j: __m512i,
        ) -> Option<[__m512i; 4]> {
            if pitch < 16 {
                return None;
            }
            let c0 = _mm_cvtsi128_si32(_mm512_castsi512_si128(i));
            let r0 = _mm_cvtsi128_si32(_mm512_castsi512_si128(j));
            let cb = (c0 - 7).clamp(0, pitch - 16);
            let dc = _mm512_sub_epi32(i, _mm512_set1_epi32(cb));
            if _mm512_cmple_epu32_mask(dc, _mm512_set1_epi32(14)) != 0xffff {
                return None;
            }
            let one = _mm512_set1_epi32(1);
            let mut rb = r0;
            let mut dr = _mm512_sub_epi32(j, _mm512_set1_epi32(r0));
            if _mm512_cmple_epu32_mask(dr, one) != 0xffff {
                rb = r0 - 1;
                dr = _mm512_add_epi32(dr, one);
                if rb < 0 || _mm512_cmple_epu32_mask(dr, one) != 0xffff {
                    return None;
                }
            }
            // Written out: a closure's body would not inline the loads.
            let at = |r: i32| words.add((r.min(height) * pitch + cb) as usize) as *const __m512i;
            let a = _mm512_loadu_si512(at(rb));
            let b = _mm512_loadu_si512(at(rb + 1));
            let c = _mm512_loadu_si512(at(rb + 2));
            let k = _mm512_add_epi32(dc, _mm512_slli_epi32::<4>(dr));
            let k1 = _mm512_add_epi32(k, one);
            Some([
                _mm512_permutex2var_epi32(a, k, b),
                _mm512_permutex2var_epi32(a, k1, b),
                _mm512_permutex2var_epi32(b, k, c),
                _mm512_permutex2var_epi32(b, k1, c),
            ])
        }
        /// Two rows of eight texels (`cb = i0 of lane 0 - 2`, clamped into the row) as two
        /// 64-byte loads each; each channel of each lane's texel picked by one `vpermt2ps`
        /// (index `4 (i - cb) + c`). The loads stay inside rows `j0` and `j1`: `cb >= 0`
        /// and `cb + 8 <= w`.
        #[inline(always)]
        unsafe fn window_f32(
            texels: *const f32,
            w: i32,
            (i0, i1): (__m512i, __m512i),
            (j0, j1): (__m512i, __m512i),
        ) -> Option<[[__m512; 4]; 4]> {
            window_f32_masked(texels, w, (i0, i1), (j0, j1), 0xffff)
        }
        /// One 64-byte load of words `cb..cb + 16` of the row (`cb = i of lane 0 - 4`,
        /// clamped into the row: `cb + 16 <= pitch`) and one `vpermd`.
        #[inline(always)]
        unsafe fn window_row(
            words: *const u32,
            pitch: i32,
            i: __m512i,
            j: __m512i,
        ) -> Option<__m512i> {
            const SPAN: i32 = super::ROW_WINDOW as i32;
            if pitch < SPAN {
                return None;
            }
            let c0 = _mm_cvtsi128_si32(_mm512_castsi512_si128(i));
            let r0 = _mm_cvtsi128_si32(_mm512_castsi512_si128(j));
            let cb = (c0 - 4).clamp(0, pitch - SPAN);
            let d = _mm512_sub_epi32(i, _mm512_set1_epi32(cb));
            let fit = _mm512_cmple_epu32_mask(d, _mm512_set1_epi32(SPAN - 1))
                & _mm512_cmpeq_epi32_mask(j, _mm512_set1_epi32(r0));
            if fit != 0xffff {
                return None;
            }
            let row = words.add(r0 as usize * pitch as usize + cb as usize);
            Some(_mm512_permutexvar_epi32(
                d,
                _mm512_loadu_si512(row as *const __m512i),
            ))
        }
        /// Two rows of 32 floats per channel from `min(i)` and one two-source permute per
        /// texel and channel (`vpermt2ps`), where every live lane's `j` are the same two
        /// rows and every `i - min(i)` is below 32.
        #[inline(always)]
        unsafe fn plane_window(
            planes: *const f32,
            stride: usize,
            pitch: i32,
            i: [__m512i; 2],
            j: [__m512i; 2],
            live: u32,
        ) -> Option<[[__m512; 4]; 4]> {
            let m = live as __mmask16;
            if m == 0 {
                return None;
            }
            // No closures: their bodies lose the copy's target features.
            let rows = [
                _mm512_mask_reduce_min_epi32(m, j[0]),
                _mm512_mask_reduce_min_epi32(m, j[1]),
            ];
            let off_row = _mm512_mask_cmpneq_epi32_mask(m, j[0], _mm512_set1_epi32(rows[0]))
                | _mm512_mask_cmpneq_epi32_mask(m, j[1], _mm512_set1_epi32(rows[1]));
            if off_row != 0 {
                return None;
            }
            let lo =
                _mm512_mask_reduce_min_epi32(m, i[0]).min(_mm512_mask_reduce_min_epi32(m, i[1]));
            let k = [
                _mm512_sub_epi32(i[0], _mm512_set1_epi32(lo)),
                _mm512_sub_epi32(i[1], _mm512_set1_epi32(lo)),
            ];
            let wide = _mm512_mask_cmpgt_epu32_mask(m, k[0], _mm512_set1_epi32(31))
                | _mm512_mask_cmpgt_epu32_mask(m, k[1], _mm512_set1_epi32(31));
            if wide != 0 {
                return None;
            }
            let mut t = [[_mm512_setzero_ps(); 4]; 4];
            for c in 0..4 {
                for (r, &row) in rows.iter().enumerate() {
                    let at = planes.add(c * stride + (row * pitch + lo) as usize);
                    let (a, b) = (_mm512_loadu_ps(at), _mm512_loadu_ps(at.add(16)));
                    t[2 * r][c] = _mm512_permutex2var_ps(a, k[0], b);
                    t[2 * r + 1][c] = _mm512_permutex2var_ps(a, k[1], b);
                }
            }
            Some(t)
        }
        /// Two 64-bit gathers of eight lanes each, split into first and second words.
        #[inline(always)]
        unsafe fn gather2(base: *const u32, idx: __m512i) -> (__m512i, __m512i) {
            let b = base as *const i64;
            let lo = _mm512_i32gather_epi64::<4>(_mm512_castsi512_si256(idx), b);
            let hi = _mm512_i32gather_epi64::<4>(_mm512_extracti64x4_epi64::<1>(idx), b);
            let even = _mm512_setr_epi32(0, 2, 4, 6, 8, 10, 12, 14, 16, 18, 20, 22, 24, 26, 28, 30);
            let odd = _mm512_add_epi32(even, _mm512_set1_epi32(1));
            (
                _mm512_permutex2var_epi32(lo, even, hi),
                _mm512_permutex2var_epi32(lo, odd, hi),
            )
        }
        #[inline(always)]
        unsafe fn cast_f(a: __m512i) -> __m512 {
            _mm512_castsi512_ps(a)
        }
        /// The FMA conversion of [`Avx2`]'s `unorm_byte`, sixteen lanes.
        #[inline(always)]
        unsafe fn unorm_byte(words: __m512i, c: u32) -> __m512 {
            let b = _mm512_and_si512(
                _mm512_srlv_epi32(words, _mm512_set1_epi32(8 * c as i32)),
                _mm512_set1_epi32(0xff),
            );
            let x = _mm512_cvtepi32_ps(b);
            let lo = _mm512_mul_ps(x, _mm512_set1_ps(UNORM_LO));
            _mm512_fmadd_ps(x, _mm512_set1_ps(1.0 / 255.0), lo)
        }
        #[inline(always)]
        unsafe fn rem_any(g: __m512, n: i32, inv: f64) -> __m512i {
            let (nd, invd) = (_mm512_set1_pd(n as f64), _mm512_set1_pd(inv));
            let half = |d: __m512d| {
                let q = _mm512_roundscale_pd::<FLOOR>(_mm512_mul_pd(d, invd));
                _mm512_cvtpd_epi32(_mm512_sub_pd(d, _mm512_mul_pd(q, nd)))
            };
            let lo = half(_mm512_cvtps_pd(_mm512_castps512_ps256(g)));
            let upper = _mm512_castpd_ps(_mm512_castpd256_pd512(_mm256_castsi256_pd(
                _mm512_extracti64x4_epi64::<1>(_mm512_castps_si512(g)),
            )));
            let hi = half(_mm512_cvtps_pd(_mm512_castps512_ps256(upper)));
            let r = _mm512_inserti64x4::<1>(_mm512_castsi256_si512(lo), hi);
            let ni = _mm512_set1_epi32(n);
            let neg = _mm512_cmplt_epi32_mask(r, _mm512_setzero_si512());
            let r = _mm512_mask_add_epi32(r, neg, r, ni);
            let over = _mm512_cmpge_epi32_mask(r, ni);
            _mm512_mask_sub_epi32(r, over, r, ni)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every copy's byte conversion is the f32 division, for all 256 bytes in every byte
    /// position of a word.
    #[test]
    fn unorm_bytes_are_divisions_on_every_copy() {
        fn check<S: Isa>() {
            let mut words = vec![0i32; 256];
            for (k, w) in words.iter_mut().enumerate() {
                *w = i32::from_le_bytes([k as u8, (k as u8) ^ 0x5a, 255 - k as u8, (k * 7) as u8]);
            }
            for chunk in words.chunks(S::W) {
                let mut got = vec![0.0f32; S::W];
                for c in 0..4u32 {
                    // SAFETY: the caller checked the CPU runs `S`; the gather reads `chunk`.
                    unsafe {
                        let idx: Vec<i32> = (0..S::W as i32).collect();
                        let w = S::gather_u(chunk.as_ptr() as *const u32, S::load_i(idx.as_ptr()));
                        S::store(got.as_mut_ptr(), S::unorm_byte(w, c));
                    }
                    for (l, g) in got.iter().enumerate() {
                        let b = chunk[l].to_le_bytes()[c as usize];
                        assert_eq!(g.to_bits(), (b as f32 / 255.0).to_bits(), "byte {b}");
                    }
                }
            }
        }
        check::<Portable>();
        #[cfg(target_arch = "x86_64")]
        {
            let all = IsaKind::available();
            if all.contains(&IsaKind::Avx2) {
                check::<Avx2>();
            }
            if all.contains(&IsaKind::Avx512) {
                check::<Avx512>();
            }
        }
    }

    /// Euclidean remainders of integers up to 2^40 by sizes up to 2^14, every copy against
    /// `i64::rem_euclid`.
    #[test]
    fn remainders_are_euclidean_on_every_copy() {
        fn check<S: Isa>() {
            let mut gs = vec![];
            for e in 0..=40 {
                let p = (1i64 << e) as f32;
                for g in [p, -p, p - 1.0, 1.0 - p, p + 1.0, -p - 1.0] {
                    gs.push(g.clamp(-((1u64 << 40) as f32), (1u64 << 40) as f32));
                }
            }
            gs.extend((-300..300).map(|k| k as f32 * 3.0 + 0.0));
            for n in [2, 3, 5, 7, 12, 100, 255, 300, 1000, 4095, 16383, 16384] {
                for chunk in gs.chunks(S::W) {
                    let mut lanes = vec![0.0f32; S::W];
                    lanes[..chunk.len()].copy_from_slice(chunk);
                    let mut got = vec![0i32; S::W];
                    // SAFETY: the caller checked the CPU runs `S`.
                    unsafe {
                        let r = S::rem_any(S::load(lanes.as_ptr()), n, 1.0 / n as f64);
                        S::store_i(got.as_mut_ptr(), r);
                    }
                    for (l, &g) in lanes.iter().enumerate() {
                        assert_eq!(
                            got[l] as i64,
                            (g as i64).rem_euclid(n as i64),
                            "{g} mod {n}"
                        );
                    }
                }
            }
        }
        check::<Portable>();
        #[cfg(target_arch = "x86_64")]
        {
            let all = IsaKind::available();
            if all.contains(&IsaKind::Avx2) {
                check::<Avx2>();
            }
            if all.contains(&IsaKind::Avx512) {
                check::<Avx512>();
            }
        }
    }
}
