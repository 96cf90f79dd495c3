//! The `unorm8` sampler precision: bilinear and trilinear filtering of 8-bit textures in
//! fixed point, as graphics hardware and llvmpipe filter them (8 bits of subtexel weight,
//! 16-bit lane arithmetic), instead of the f32 arithmetic of [`Texture::sample`] (the
//! `exact` precision, the default and the oracle).
//!
//! # Which textures
//!
//! A [`Unorm8Texture`] is made ([`Unorm8Texture::new`]) for a flat `unsigned` or `signed`
//! texture filtered `bilinear` or `trilinear` whose level-0 texels are all 8-bit (each
//! channel exactly `c / 255`, or `c / 127.5 - 1` for `signed`, for a byte `c`): PNG
//! textures and the 8-bit BRDF factor textures. Every other texture (float, depth and
//! stencil formats, environment maps, procedural texels off the byte grid, `nearest`
//! filtering) has none and is sampled exactly under either precision. `nearest` needs no
//! arithmetic: its exact result *is* a stored byte.
//!
//! # The arithmetic
//!
//! Position and projection are [`Texture::sample`]'s f32 operations: `x = u W - 0.5`,
//! `y = v H - 0.5`. Then, per axis, `X = round(256 x)` (ties to even), texel `i = X >> 8`,
//! weight `a = X & 255` (of 256); the wrap picks `i` and `i + 1` from the padded bytes
//! ([`PackedRgba8`], built for this texture's wrap; a clamp lookup left of texel 0 reads
//! texel 0 with weight 0). Per channel, on the bytes `t00 t10 t01 t11`, in 16-bit lanes
//! (no sum exceeds `255 * 256 + 128`):
//!
//! ```text
//! lerp(p, q, a) = (p (256 - a) + q a + 128) >> 8          (0..=255)
//! r = lerp(lerp(t00, t10, ax), lerp(t01, t11, ax), ay)
//! ```
//!
//! Trilinear filtering does that on the two nearest levels and `lerp`s the results by
//! `round(256 frac(lod))` (the level of detail clamped as [`Texture::sample`] clamps it).
//! Levels 1 and up are the exact mipmaps rounded to the nearest byte (as an 8-bit texture's
//! generated mipmaps are stored). The byte `r` reads `r / 255` (`unsigned`) or
//! `r / 127.5 - 1` (`signed`), the same f32 decoding as the texture's own texels, or in
//! Q2.13 for the lowp engine directly from the byte, with no f32 on the way:
//! `32 r + ((r + 4) >> 3)` (`unsigned`), `64 r + ((r + 2) >> 2) - 8192` (`signed`), which
//! are the nearest Q2.13 values of those reals (checked for every byte).
//!
//! # Error bound against `exact`, per channel
//!
//! In units of the format's byte step `s` (`1 / 255` unsigned, `2 / 255` signed), with the
//! texel values `t / 255` in [0, 1] (signed: an affine image of them, so everything scales
//! by 2):
//!
//! * **weights**: `|a / 256 - frac(x)| <= 1 / 512` per axis. The bilinear value is
//!   1-Lipschitz in each fraction (its partial derivative is a convex combination of
//!   texel differences, each at most 1 in magnitude), so the two axes cost at most
//!   `1 / 256` (in value units).
//! * **rounding**: each `lerp` is a convex combination rounded to the nearest byte
//!   (`+ 128 >> 8`, half up): at most `s / 2`, and a convex combination of values each
//!   within `e` is within `e`. The row lerps and the column lerp: at most `s`.
//! * **bilinear**: `1/256 + 1/255 < 2/255` unsigned, `< 4/255` signed ([`Unorm8Texture::bound`]).
//! * **trilinear**: each level's bilinear within `1/256 + 1/255` plus `1/510` for the byte
//!   rounding of the mipmaps (level 0 is exact), the level weight `1/512`, the last `lerp`'s
//!   rounding `1/510`: `3/512 + 2/255 < 3.5/255` unsigned, `< 7/255` signed.
//! * **nearest**: exact (no [`Unorm8Texture`]).
//!
//! The exact path's own f32 roundings (a few `2^-24`) fit in the margin of each bound.
//! The tests check the bound on sweeps of every filter and wrap, edges, specials and random
//! coordinates, and in the render of every example scene (`crate::batched`'s tests).
//!
//! # Kernels
//!
//! [`Kernel::best`] picks a copy once per process; each is bit for bit the scalar
//! [`Unorm8Texture::sample_bytes`] (tested on every copy the CPU runs, on full and partial
//! batches):
//!
//! * **portable** and **AVX2** run three passes: positions (texel index and weights per
//!   lane, branch-free, so the loop vectorises; the AVX2 copy is that loop compiled for
//!   AVX2), the blend (four texels per lane, gathered as two 64-bit pairs from the padded
//!   bytes, filtered in 16-bit lanes, one RGBA8 word per lane; AVX2 gathers eight lanes at
//!   a time), and the decoding into f32 or Q2.13 per channel;
//! * **AVX-512** (F + BW) fuses them (`fused`): sixteen lanes from coordinates to decoded
//!   channels in registers, the last group masked, the four corners from a 16 x 3 texel
//!   window (three row loads, four `vpermt2d`) when the group's footprints fit one, else
//!   from gathers.
//!
//! Every vector `lerp` is `p + vpmulhrsw(q - p, a << 7)`: the same rounded quotient as the
//! formula above in three operations (`fused::lerp16` has the proof). Lanes whose `|x|` or
//! `|y|` reach [`SMALL`] are redone by the scalar reference. A trilinear batch whose lanes
//! share one level floor runs each of its two levels through the three passes, then each
//! lane's level `lerp` (the mip peer case at 2048x2048: 5.3x faster than lane by lane);
//! a batch whose lanes span levels goes lane by lane through the scalar reference. The
//! fused pass's Q2.13 channels are decoded in the filter's 16-bit lanes and taken to
//! planes by two `vpermt2w` (docs/perf.md, "lowp against highp, session 8").
//!
//! Measured with `cargo test --release -p texshade-pipeline --lib unorm8_speed -- --ignored
//! --nocapture` (the exact sampler and each copy on the same texture and coordinates: fig2's
//! coordinate set 1 along rows of 512 or 2048 fragments, best of 30 interleaved rounds),
//! Intel Xeon with AVX-512, machine shared (load average 13-17 on its 2 cores), ns per
//! lookup (exact / unorm8 f32 / unorm8 Q2.13):
//!
//! | texture, fragments a row | exact | AVX2 | AVX-512 |
//! | --- | --- | --- | --- |
//! | 256x256 repeat, 512 | 2.61 | 1.99 / 2.07 | 1.55 / 1.73 (1.68x, 1.51x) |
//! | 256x256 repeat, 2048 | 2.25 | 2.02 / 2.11 | 1.57 / 1.74 (1.44x, 1.30x) |
//! | 300x300 clamp, 512 | 10.50 | 2.13 / 2.20 | 1.72 / 1.94 (6.1x, 5.4x) |
//!
//! (The exact sampler has a fused AVX-512 path of its own for power-of-two repeat RGBA8
//! textures only; a clamp or non-power-of-two texture takes its per-lane loop.) The portable
//! copy runs 10.7 ns, for machines without AVX2. Along the way: the fused pass before the
//! `vpmulhrsw` lerp and the per-group divide test ran 2.2-2.5 ns (1.0-1.2x exact), and the
//! three-pass AVX-512 copy it replaced 2.1 ns.

use super::packed::PackedRgba8;
use super::{project, Filter, Format, Shape, Texture, Wrap};

/// The sampler precision of a scene or a render: how 8-bit textures are filtered.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Precision {
    /// f32 filtering, [`Texture::sample`]: bit-exact with the naive engine's oracle.
    #[default]
    Exact,
    /// Fixed-point filtering of 8-bit textures ([`Unorm8Texture`]), within its bound.
    Unorm8,
}

impl Precision {
    /// Every precision by name, as the scene file and `--sampler` spell them.
    pub const ALL: [(&'static str, Precision); 2] =
        [("exact", Precision::Exact), ("unorm8", Precision::Unorm8)];

    pub fn name(self) -> &'static str {
        match self {
            Precision::Exact => "exact",
            Precision::Unorm8 => "unorm8",
        }
    }

    /// The precision named `s` (`exact` or `unorm8`).
    pub fn parse(s: &str) -> Result<Precision, String> {
        Precision::ALL
            .iter()
            .find(|(n, _)| *n == s)
            .map(|&(_, p)| p)
            .ok_or_else(|| format!("`{s}` is not a sampler precision (exact, unorm8)"))
    }
}

/// Below this magnitude of a texel-space position the vector passes compute `round(256 x)`
/// exactly in f32 and i32 (`256 x < 2^22`); other lanes take the scalar path.
pub const SMALL: f32 = 16_384.0;

/// 1.5 * 2^23: adding it to |t| < 2^22 rounds t to an integer (ties to even) held in the
/// low mantissa bits.
const MAGIC: f32 = 12_582_912.0;

/// The bound of bilinear filtering, unsigned, in [0, 1] units (see the module doc).
pub const BILINEAR_BOUND: f32 = 2.0 / 255.0;
/// The bound of trilinear filtering, unsigned.
pub const TRILINEAR_BOUND: f32 = 3.5 / 255.0;

/// An 8-bit texture's bytes, per level, padded for its wrap, sampled in fixed point.
#[derive(Clone, Debug, PartialEq)]
pub struct Unorm8Texture {
    signed: bool,
    wrap: Wrap,
    /// Level 0 as stored; levels 1 and up (trilinear only) rounded to bytes.
    levels: Vec<PackedRgba8>,
}

/// The implementation of the blend pass.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernel {
    Portable,
    /// AVX2: eight lanes per step.
    Avx2,
    /// AVX-512F + BW: sixteen lanes per step, in one fused pass (`fused`).
    Avx512,
}

impl Kernel {
    /// The fastest copy this CPU runs, decided once per process.
    pub fn best() -> Kernel {
        static BEST: std::sync::OnceLock<Kernel> = std::sync::OnceLock::new();
        *BEST.get_or_init(|| {
            Kernel::available()
                .last()
                .copied()
                .unwrap_or(Kernel::Portable)
        })
    }

    /// Every copy this CPU runs, the portable one first.
    pub fn available() -> Vec<Kernel> {
        let mut k = vec![Kernel::Portable];
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                k.push(Kernel::Avx2);
                if std::arch::is_x86_feature_detected!("avx512f")
                    && std::arch::is_x86_feature_detected!("avx512bw")
                {
                    k.push(Kernel::Avx512);
                }
            }
        }
        k
    }
}

/// The byte of channel value `t` of a level, and whether it decodes back to `t` exactly.
fn to_byte(t: f32, signed: bool) -> (u8, bool) {
    let c = if signed {
        ((t + 1.0) * 127.5).round()
    } else {
        (t * 255.0).round()
    };
    let c = if c.is_nan() {
        0
    } else {
        c.clamp(0.0, 255.0) as u8
    };
    (c, decode(c as u32, signed).to_bits() == t.to_bits())
}

/// A byte as the texture's format reads it (the f32 decoding of `Texture::from_rgba8`).
#[inline(always)]
fn decode(c: u32, signed: bool) -> f32 {
    if signed {
        c as f32 / 127.5 - 1.0
    } else {
        c as f32 / 255.0
    }
}

/// A byte in Q2.13: the nearest value to [`decode`]'s real.
#[inline(always)]
fn decode_q(c: u32, signed: bool) -> i16 {
    let c = c as i32;
    if signed {
        (64 * c + ((c + 2) >> 2) - 8192) as i16
    } else {
        (32 * c + ((c + 4) >> 3)) as i16
    }
}

/// `(p (256 - a) + q a + 128) >> 8` per byte of two RGBA8 words.
#[inline(always)]
fn lerp_rgba(p: u32, q: u32, a: u32) -> u32 {
    let mut r = 0;
    for c in 0..4 {
        let (x, y) = ((p >> (8 * c)) & 255, (q >> (8 * c)) & 255);
        r |= ((x * (256 - a) + y * a + 128) >> 8) << (8 * c);
    }
    r
}

/// Whether a level is addressed with a mask (power-of-two repeat), a reciprocal (other
/// repeat) or a clamp: the three position kernels.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Axes {
    Pow2,
    Repeat,
    Clamp,
}

impl Unorm8Texture {
    /// The fixed-point view of `tex`, or `None` where the precision does not apply (see the
    /// module doc): not flat, not `unsigned`/`signed`, `nearest`, or texels off the byte grid.
    pub fn new(tex: &Texture) -> Option<Unorm8Texture> {
        let signed = match tex.format {
            Format::Unsigned => false,
            Format::Signed => true,
            _ => return None,
        };
        if tex.shape != Shape::Flat || tex.filter == Filter::Nearest {
            return None;
        }
        let base = tex.levels.first()?;
        let count = if tex.filter == Filter::Trilinear {
            tex.levels.len()
        } else {
            1
        };
        let mut levels = Vec::with_capacity(count);
        // An RGBA8 texture's own padded bytes are level 0 (their invariant: they decode to
        // its texels exactly).
        let packed = tex
            .packed
            .as_ref()
            .filter(|p| !signed && p.fits(base.width, base.height, tex.wrap));
        for (l, level) in tex.levels.iter().take(count).enumerate() {
            if let (0, Some(p)) = (l, packed) {
                levels.push(p.clone());
                continue;
            }
            let mut bytes = Vec::with_capacity(level.texels.len() * 4);
            for t in &level.texels {
                for &x in t {
                    let (c, exact) = to_byte(x, signed);
                    if l == 0 && !exact {
                        return None;
                    }
                    bytes.push(c);
                }
            }
            if bytes.len() != level.width as usize * level.height as usize * 4 {
                return None;
            }
            levels.push(PackedRgba8::new(
                level.width,
                level.height,
                &bytes,
                tex.wrap,
            ));
        }
        if levels[0].width != base.width || levels[0].height != base.height {
            return None;
        }
        Some(Unorm8Texture {
            signed,
            wrap: tex.wrap,
            levels,
        })
    }

    /// The largest |unorm8 - exact| of a channel of this texture's lookups, in the
    /// format's units (module doc).
    pub fn bound(&self) -> f32 {
        let b = if self.levels.len() > 1 {
            TRILINEAR_BOUND
        } else {
            BILINEAR_BOUND
        };
        if self.signed {
            2.0 * b
        } else {
            b
        }
    }

    pub fn is_signed(&self) -> bool {
        self.signed
    }

    /// One lookup's filtered RGBA8 word (red in the low byte): the reference of every
    /// kernel.
    pub fn sample_bytes(&self, coord: [f32; 4], lod: f32) -> u32 {
        let (u, v) = project(coord);
        let top = self.levels.len() - 1;
        if top == 0 {
            return self.bilinear(0, u, v);
        }
        let lod = if lod.is_nan() {
            0.0
        } else {
            lod.clamp(0.0, top as f32)
        };
        let l0 = lod.floor();
        let a = ((lod - l0) * 256.0).round_ties_even() as u32;
        let l0 = l0 as usize;
        let lo = self.bilinear(l0, u, v);
        let hi = self.bilinear((l0 + 1).min(top), u, v);
        lerp_rgba(lo, hi, a)
    }

    /// One lookup decoded as the texture's format reads a byte.
    pub fn sample(&self, coord: [f32; 4], lod: f32) -> [f32; 4] {
        let w = self.sample_bytes(coord, lod);
        std::array::from_fn(|c| decode((w >> (8 * c)) & 255, self.signed))
    }

    /// One lookup in Q2.13.
    pub fn sample_q(&self, coord: [f32; 4], lod: f32) -> [i16; 4] {
        let w = self.sample_bytes(coord, lod);
        std::array::from_fn(|c| decode_q((w >> (8 * c)) & 255, self.signed))
    }

    fn bilinear(&self, level: usize, u: f32, v: f32) -> u32 {
        let p = &self.levels[level];
        let x = u * p.width as f32 - 0.5;
        let y = v * p.height as f32 - 0.5;
        let (i, ax) = self.axis(x, p.width);
        let (j, ay) = self.axis(y, p.height);
        let k = j * p.pitch as usize + i;
        let t = &p.texels;
        let pitch = p.pitch as usize;
        let bottom = lerp_rgba(t[k], t[k + 1], ax);
        let top = lerp_rgba(t[k + pitch], t[k + pitch + 1], ax);
        lerp_rgba(bottom, top, ay)
    }

    /// Texel index (into the padded row) and weight of position `x` on a side of `n`.
    fn axis(&self, x: f32, n: u32) -> (usize, u32) {
        const LIMIT: f64 = (1u64 << 50) as f64;
        let big = (x as f64 * 256.0).round_ties_even();
        let big = if big.is_nan() {
            0
        } else {
            big.clamp(-LIMIT, LIMIT) as i64
        };
        let (i, a) = (big >> 8, (big & 255) as u32);
        let n = n as i64;
        match self.wrap {
            Wrap::Repeat => (i.rem_euclid(n) as usize, a),
            Wrap::Clamp | Wrap::Border if i < 0 => (0, 0),
            Wrap::Clamp | Wrap::Border => (i.min(n - 1) as usize, a),
        }
    }

    /// [`Unorm8Texture::sample`] for lanes `0..n` of a batch (`lod[i]` as in
    /// [`Texture::sample_lanes`]), bit for bit.
    pub fn sample_lanes<const N: usize>(
        &self,
        coords: [&[f32; N]; 4],
        n: usize,
        lod: Option<&[f32]>,
        out: &mut [[f32; N]; 4],
    ) {
        self.sample_lanes_on(Kernel::best(), coords, n, lod, out)
    }

    /// [`Unorm8Texture::sample_q`] for lanes `0..n` of a batch, bit for bit.
    pub fn sample_lanes_q<const N: usize>(
        &self,
        coords: [&[f32; N]; 4],
        n: usize,
        lod: Option<&[f32]>,
        out: &mut [[i16; N]; 4],
    ) {
        self.sample_lanes_q_on(Kernel::best(), coords, n, lod, out)
    }

    /// [`Unorm8Texture::sample_lanes`] on the blend kernel `k` (which the CPU must run).
    pub fn sample_lanes_on<const N: usize>(
        &self,
        k: Kernel,
        coords: [&[f32; N]; 4],
        n: usize,
        lod: Option<&[f32]>,
        out: &mut [[f32; N]; 4],
    ) {
        let n = n.min(N);
        #[cfg(target_arch = "x86_64")]
        if k == Kernel::Avx512 && self.fused(coords, n, &mut fused::Sink::F32(out)) {
            return;
        }
        let mut px = [0u32; N];
        self.words(k, coords, n, lod, &mut px);
        decode_lanes(k, self.signed, &px, n, out);
    }

    /// [`Unorm8Texture::sample_lanes_q`] on the blend kernel `k`.
    pub fn sample_lanes_q_on<const N: usize>(
        &self,
        k: Kernel,
        coords: [&[f32; N]; 4],
        n: usize,
        lod: Option<&[f32]>,
        out: &mut [[i16; N]; 4],
    ) {
        let n = n.min(N);
        #[cfg(target_arch = "x86_64")]
        if k == Kernel::Avx512 && self.fused(coords, n, &mut fused::Sink::Q(out)) {
            return;
        }
        let mut px = [0u32; N];
        self.words(k, coords, n, lod, &mut px);
        decode_lanes_q(k, self.signed, &px, n, out);
    }

    /// Lanes `0..n` of a one-level lookup by the fused AVX-512 pass ([`fused`]), the
    /// lanes beyond [`SMALL`] by the scalar reference; `false` (nothing
    /// written) where it does not apply. Only called with [`Kernel::Avx512`].
    #[cfg(target_arch = "x86_64")]
    fn fused<const N: usize>(
        &self,
        coords: [&[f32; N]; 4],
        n: usize,
        sink: &mut fused::Sink<'_, N>,
    ) -> bool {
        let level = &self.levels[0];
        let sound = self.levels.len() == 1
            && level.fits(level.width, level.height, level.wrap)
            && level.texels.len() < i32::MAX as usize / 4;
        if !sound {
            return false;
        }
        let signed = self.signed;
        // SAFETY: `Kernel::Avx512` is only listed where the CPU has AVX-512F, BW, AVX2 and
        // FMA, and the level fits its own size (checked above).
        let far = unsafe {
            use fused::sample;
            match self.axes() {
                Axes::Pow2 => sample::<N, 0>(level, signed, coords, n, sink),
                Axes::Repeat => sample::<N, 1>(level, signed, coords, n, sink),
                Axes::Clamp => sample::<N, 2>(level, signed, coords, n, sink),
            }
        };
        if far > 0 {
            let [s, t, _, q] = coords;
            for i in 0..n {
                let (u, v) = project([s[i], t[i], 0.0, q[i]]);
                let x = u * level.width as f32 - 0.5;
                let y = v * level.height as f32 - 0.5;
                if !(x.abs() < SMALL && y.abs() < SMALL) {
                    sink.put(i, self.bilinear(0, u, v), signed);
                }
            }
        }
        true
    }

    /// The position kernel of level 0.
    fn axes(&self) -> Axes {
        self.axes_of(0)
    }

    /// The position kernel of level `l`.
    fn axes_of(&self, l: usize) -> Axes {
        let level = &self.levels[l];
        match self.wrap {
            Wrap::Repeat if level.width.is_power_of_two() && level.height.is_power_of_two() => {
                Axes::Pow2
            }
            Wrap::Repeat => Axes::Repeat,
            Wrap::Clamp | Wrap::Border => Axes::Clamp,
        }
    }

    /// The filtered RGBA8 word of lanes `0..n`.
    fn words<const N: usize>(
        &self,
        kernel: Kernel,
        coords: [&[f32; N]; 4],
        n: usize,
        lod: Option<&[f32]>,
        px: &mut [u32; N],
    ) {
        let [s, t, _, q] = coords;
        if self.levels.len() > 1 {
            if !self.trilinear_words(kernel, coords, n, lod, px) {
                for i in 0..n {
                    let l = lod.and_then(|l| l.get(i)).copied().unwrap_or(0.0);
                    px[i] = self.sample_bytes([s[i], t[i], 0.0, q[i]], l);
                }
            }
            return;
        }
        self.level_words(kernel, 0, coords, n, px);
    }

    /// The bilinear words of level `l` for lanes `0..n` ([`Unorm8Texture::bilinear`] of
    /// each), by the position and blend passes, the lanes beyond [`SMALL`] by the scalar
    /// reference.
    fn level_words<const N: usize>(
        &self,
        kernel: Kernel,
        l: usize,
        coords: [&[f32; N]; 4],
        n: usize,
        px: &mut [u32; N],
    ) {
        let [s, t, _, q] = coords;
        let level = &self.levels[l];
        let axes = self.axes_of(l);
        let mut k = [0i32; N];
        let mut w = [[0i32; N]; 2];
        let far = positions(kernel, level, axes, coords, n, &mut k, &mut w);
        blend(kernel, level, &k, &w, n, px);
        if far > 0 {
            for i in 0..n {
                let (u, v) = project([s[i], t[i], 0.0, q[i]]);
                let x = u * level.width as f32 - 0.5;
                let y = v * level.height as f32 - 0.5;
                if !(x.abs() < SMALL && y.abs() < SMALL) {
                    px[i] = self.bilinear(l, u, v);
                }
            }
        }
    }

    /// A trilinear lookup whose lanes `0..n` all read the same two levels (the level of
    /// detail's floor is one value: a batch of one triangle at a steady minification):
    /// both levels' words by the vector passes, then each lane's [`lerp_rgba`] by its own
    /// level weight, which is [`Unorm8Texture::sample_bytes`] lane for lane. `false`
    /// (nothing written) when the lanes' levels differ.
    fn trilinear_words<const N: usize>(
        &self,
        kernel: Kernel,
        coords: [&[f32; N]; 4],
        n: usize,
        lod: Option<&[f32]>,
        px: &mut [u32; N],
    ) -> bool {
        let top = self.levels.len() - 1;
        let mut a = [0u32; N];
        let mut first = None;
        for (i, a) in a.iter_mut().enumerate().take(n) {
            // As `sample_bytes` clamps, floors and weighs the level of detail.
            let l = lod.and_then(|l| l.get(i)).copied().unwrap_or(0.0);
            let l = if l.is_nan() {
                0.0
            } else {
                l.clamp(0.0, top as f32)
            };
            let l0 = l.floor();
            *a = ((l - l0) * 256.0).round_ties_even() as u32;
            match first {
                None => first = Some(l0),
                Some(f) if f != l0 => return false,
                Some(_) => {}
            }
        }
        let Some(l0) = first else {
            return true;
        };
        let l0 = l0 as usize;
        let mut hi = [0u32; N];
        self.level_words(kernel, l0, coords, n, px);
        self.level_words(kernel, (l0 + 1).min(top), coords, n, &mut hi);
        for i in 0..n {
            px[i] = lerp_rgba(px[i], hi[i], a[i]);
        }
        true
    }
}

/// Pass 1 for lanes `0..n`: `k` the padded index of each lane's `t00`, `w` its weights.
/// Returns how many lanes were at or beyond [`SMALL`] (given index 0: their caller redoes
/// them). Every index stays in `[0, (h - 1) pitch + w - 1]`, whatever the coordinates.
#[allow(clippy::too_many_arguments)]
fn positions<const N: usize>(
    kernel: Kernel,
    level: &PackedRgba8,
    axes: Axes,
    coords: [&[f32; N]; 4],
    n: usize,
    k: &mut [i32; N],
    w: &mut [[i32; N]; 2],
) -> u32 {
    #[cfg(target_arch = "x86_64")]
    if kernel != Kernel::Portable {
        // SAFETY: the AVX2 and AVX-512 kernels are only chosen where the CPU has AVX2.
        return unsafe { positions_avx2(level, axes, coords, n, k, w) };
    }
    let _ = kernel;
    positions_in(level, axes, coords, n, k, w)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn positions_avx2<const N: usize>(
    level: &PackedRgba8,
    axes: Axes,
    coords: [&[f32; N]; 4],
    n: usize,
    k: &mut [i32; N],
    w: &mut [[i32; N]; 2],
) -> u32 {
    positions_in(level, axes, coords, n, k, w)
}

#[inline(always)]
fn positions_in<const N: usize>(
    level: &PackedRgba8,
    axes: Axes,
    coords: [&[f32; N]; 4],
    n: usize,
    k: &mut [i32; N],
    w: &mut [[i32; N]; 2],
) -> u32 {
    let dividing = divides(&coords[3][..n]);
    match (axes, dividing) {
        (Axes::Pow2, false) => positions_for::<N, 0, false>(level, coords, n, k, w),
        (Axes::Repeat, false) => positions_for::<N, 1, false>(level, coords, n, k, w),
        (Axes::Clamp, false) => positions_for::<N, 2, false>(level, coords, n, k, w),
        (Axes::Pow2, true) => positions_for::<N, 0, true>(level, coords, n, k, w),
        (Axes::Repeat, true) => positions_for::<N, 1, true>(level, coords, n, k, w),
        (Axes::Clamp, true) => positions_for::<N, 2, true>(level, coords, n, k, w),
    }
}

/// Whether some lane's `q` asks for the projective divide. Texture coordinates from `uv`
/// have q = 1: without a lane that divides, the position loops leave the divisions out
/// (the same values: the selects would pick `(s, t)`). A count rather than `any`, so the
/// scan vectorises.
#[inline(always)]
fn divides(q: &[f32]) -> bool {
    q.iter()
        .map(|&q| u32::from(q.is_finite() & (q != 0.0) & (q != 1.0)))
        .sum::<u32>()
        > 0
}

/// `(index, weight, small)` of position `x` along a side of `n` texels, wrapped per
/// `AXES` (0: mask `n - 1`, 1: repeat by the reciprocal `inv`, 2: clamp), in selects.
#[inline(always)]
fn axis_lane<const AXES: u8>(x: f32, n: i32, inv: f32) -> (i32, i32, bool) {
    let small = x.abs() < SMALL;
    let t = if small { x * 256.0 } else { 0.0 };
    let big = ((t + MAGIC).to_bits() as i32).wrapping_sub(MAGIC.to_bits() as i32);
    let (i, a) = (big >> 8, big & 255);
    match AXES {
        0 => (i & (n - 1), a, small),
        1 => {
            // round(i / n) is within 1.5 of floor(i / n): one correction each way.
            let qf = i as f32 * inv;
            let q = ((qf + MAGIC).to_bits() as i32).wrapping_sub(MAGIC.to_bits() as i32);
            let r = i - q * n;
            let r = if r < 0 { r + n } else { r };
            let r = if r >= n { r - n } else { r };
            (r.clamp(0, n - 1), a, small)
        }
        _ => {
            let left = i < 0;
            (i.clamp(0, n - 1), if left { 0 } else { a }, small)
        }
    }
}

#[inline(always)]
fn positions_for<const N: usize, const AXES: u8, const DIVIDE: bool>(
    level: &PackedRgba8,
    coords: [&[f32; N]; 4],
    n: usize,
    k: &mut [i32; N],
    w: &mut [[i32; N]; 2],
) -> u32 {
    let [s, t, _, q] = coords;
    let (wi, hi) = (level.width as i32, level.height as i32);
    let (wf, hf) = (level.width as f32, level.height as f32);
    let (iw, ih) = (1.0 / wf, 1.0 / hf);
    let pitch = level.pitch as i32;
    let [wx, wy] = w;
    let mut far = 0u32;
    let lanes = s[..n]
        .iter()
        .zip(&t[..n])
        .zip(&q[..n])
        .zip(k[..n].iter_mut())
        .zip(wx[..n].iter_mut().zip(wy[..n].iter_mut()));
    for ((((&s, &t), &q), k), (wx, wy)) in lanes {
        let (u, v) = if DIVIDE {
            let divide = q.is_finite() & (q != 0.0) & (q != 1.0);
            let (qs, qt) = (s / q, t / q);
            (if divide { qs } else { s }, if divide { qt } else { t })
        } else {
            (s, t)
        };
        let u = if u.is_finite() { u } else { 0.0 };
        let v = if v.is_finite() { v } else { 0.0 };
        let (i, ax, sx) = axis_lane::<AXES>(u * wf - 0.5, wi, iw);
        let (j, ay, sy) = axis_lane::<AXES>(v * hf - 0.5, hi, ih);
        let small = sx & sy;
        far += u32::from(!small);
        *k = if small { j * pitch + i } else { 0 };
        *wx = ax;
        *wy = ay;
    }
    far
}

/// Pass 2 for lanes `0..n`: the filtered word of each lane from `k` and `w`.
fn blend<const N: usize>(
    kernel: Kernel,
    level: &PackedRgba8,
    k: &[i32; N],
    w: &[[i32; N]; 2],
    n: usize,
    px: &mut [u32; N],
) {
    let mut done = 0;
    #[cfg(target_arch = "x86_64")]
    {
        // The gathers read `k, k + 1, k + pitch, k + pitch + 1` unchecked: positions keeps
        // every k at most `(h - 1) pitch + w - 1`, so the last is at most
        // `h pitch + w = pitch (h + 1) - 1`, inside a level that `fits` its own size.
        let sound = level.fits(level.width, level.height, level.wrap)
            && level.texels.len() < i32::MAX as usize / 4;
        // (The AVX-512 kernel's lookups take the fused pass; what reaches here runs AVX2.)
        if sound && kernel != Kernel::Portable {
            // SAFETY: both vector kernels are only listed where the CPU has AVX2; indices
            // as above.
            done = unsafe { avx2::blend(level, k, w, n, px) };
        }
    }
    let _ = kernel;
    let t = &level.texels;
    let pitch = level.pitch as usize;
    for i in done..n {
        let k = k[i] as usize;
        let (ax, ay) = (w[0][i] as u32, w[1][i] as u32);
        let bottom = lerp_rgba(t[k], t[k + 1], ax);
        let top = lerp_rgba(t[k + pitch], t[k + pitch + 1], ax);
        px[i] = lerp_rgba(bottom, top, ay);
    }
}

/// Pass 3 into f32 per channel: [`decode`] of each byte, in the portable loop compiled for
/// the kernel's features (`c / 255` by one product and one FMA where FMA is there:
/// `unorm_by_fma`, exact for every byte).
fn decode_lanes<const N: usize>(
    kernel: Kernel,
    signed: bool,
    px: &[u32; N],
    n: usize,
    out: &mut [[f32; N]; 4],
) {
    #[cfg(target_arch = "x86_64")]
    if kernel != Kernel::Portable {
        // SAFETY: the AVX2 and AVX-512 kernels are only listed where the CPU has AVX2 and FMA.
        unsafe { decode_fma(signed, px, n, out) };
        return;
    }
    let _ = kernel;
    for (c, o) in out.iter_mut().enumerate() {
        for (o, &p) in o[..n].iter_mut().zip(&px[..n]) {
            *o = decode((p >> (8 * c)) & 255, signed);
        }
    }
}

/// `1 / 255 - fl(1 / 255)`, rounded to f32.
const UNORM_LO: f32 = (1.0f64 / 255.0 - (1.0f32 / 255.0) as f64) as f32;

/// `c / 255` for a byte value `c` as `fma(c, fl(1/255), c * lo)`: one rounding of a sum
/// within far less than an ulp's fraction of `c / 255`, which is never near a rounding
/// boundary (its binary digits repeat `c`'s). Checked for all 256 bytes.
#[inline(always)]
fn unorm_by_fma(c: f32) -> f32 {
    c.mul_add(1.0 / 255.0, c * UNORM_LO)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn decode_fma<const N: usize>(
    signed: bool,
    px: &[u32; N],
    n: usize,
    out: &mut [[f32; N]; 4],
) {
    for (c, o) in out.iter_mut().enumerate() {
        let lanes = o[..n].iter_mut().zip(&px[..n]);
        if signed {
            // c / 127.5 = 2 (c / 255) exactly (both correctly rounded, 2 is exact).
            for (o, &p) in lanes {
                *o = 2.0 * unorm_by_fma(((p >> (8 * c)) & 255) as f32) - 1.0;
            }
        } else {
            for (o, &p) in lanes {
                *o = unorm_by_fma(((p >> (8 * c)) & 255) as f32);
            }
        }
    }
}

/// Pass 3 into Q2.13 per channel: [`decode_q`] of each byte.
fn decode_lanes_q<const N: usize>(
    kernel: Kernel,
    signed: bool,
    px: &[u32; N],
    n: usize,
    out: &mut [[i16; N]; 4],
) {
    #[cfg(target_arch = "x86_64")]
    if kernel != Kernel::Portable {
        // SAFETY: the AVX2 and AVX-512 kernels are only listed where the CPU has AVX2.
        unsafe { decode_q_avx2(signed, px, n, out) };
        return;
    }
    let _ = kernel;
    decode_q_in(signed, px, n, out);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn decode_q_avx2<const N: usize>(
    signed: bool,
    px: &[u32; N],
    n: usize,
    out: &mut [[i16; N]; 4],
) {
    decode_q_in(signed, px, n, out);
}

#[inline(always)]
fn decode_q_in<const N: usize>(signed: bool, px: &[u32; N], n: usize, out: &mut [[i16; N]; 4]) {
    for (c, o) in out.iter_mut().enumerate() {
        let lanes = o[..n].iter_mut().zip(&px[..n]);
        if signed {
            for (o, &p) in lanes {
                *o = decode_q((p >> (8 * c)) & 255, true);
            }
        } else {
            for (o, &p) in lanes {
                *o = decode_q((p >> (8 * c)) & 255, false);
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;

    use super::PackedRgba8;

    /// Eight lanes' four texels, as pairs: `(t00, t10)` and `(t01, t11)` of each lane from
    /// two 64-bit gathers per row, returned in lane order (the indices are permuted first
    /// so that `vshufps` of the two gathers puts lanes 0-3 in the low half).
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn corners(base: *const i64, k: __m256i, pitch: __m256i) -> [__m256i; 4] {
        let split = _mm256_setr_epi32(0, 1, 4, 5, 2, 3, 6, 7);
        let k0 = _mm256_permutevar8x32_epi32(k, split);
        let k1 = _mm256_add_epi32(k0, pitch);
        let (t00, t10) = pairs(base, k0);
        let (t01, t11) = pairs(base, k1);
        [t00, t10, t01, t11]
    }

    /// The `(first, second)` texels of the rows at the permuted indices `k`.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn pairs(base: *const i64, k: __m256i) -> (__m256i, __m256i) {
        let lo = _mm256_i32gather_epi64::<4>(base, _mm256_castsi256_si128(k));
        let hi = _mm256_i32gather_epi64::<4>(base, _mm256_extracti128_si256::<1>(k));
        let (lo, hi) = (_mm256_castsi256_ps(lo), _mm256_castsi256_ps(hi));
        (
            _mm256_castps_si256(_mm256_shuffle_ps::<0x88>(lo, hi)),
            _mm256_castps_si256(_mm256_shuffle_ps::<0xdd>(lo, hi)),
        )
    }

    /// `(p (256 - a) + q a + 128) >> 8` on 16-bit lanes given `a7 = a << 7`, as
    /// `p + vpmulhrsw(q - p, a7)` (the proof is `fused::lerp16`'s).
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn lerp16(p: __m256i, q: __m256i, a7: __m256i) -> __m256i {
        _mm256_add_epi16(p, _mm256_mulhrs_epi16(_mm256_sub_epi16(q, p), a7))
    }

    /// A lane's weight (an i32 of at most 255) as `a << 7` in each of its four 16-bit
    /// channels, for the low and high unpacked halves (lanes 0, 1, 4, 5 and 2, 3, 6, 7).
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn spread(w: __m256i) -> (__m256i, __m256i) {
        let w = _mm256_slli_epi32::<7>(w);
        let w2 = _mm256_or_si256(w, _mm256_slli_epi32::<16>(w));
        (_mm256_unpacklo_epi32(w2, w2), _mm256_unpackhi_epi32(w2, w2))
    }

    /// The filtered words of eight lanes from their corners and weights.
    #[target_feature(enable = "avx2")]
    #[inline]
    unsafe fn filter8(t: [__m256i; 4], wx: __m256i, wy: __m256i) -> __m256i {
        let z = _mm256_setzero_si256();
        let (xl, xh) = spread(wx);
        let (yl, yh) = spread(wy);
        let [t00, t10, t01, t11] = t;
        let (l00, l10) = (_mm256_unpacklo_epi8(t00, z), _mm256_unpacklo_epi8(t10, z));
        let (l01, l11) = (_mm256_unpacklo_epi8(t01, z), _mm256_unpacklo_epi8(t11, z));
        let (h00, h10) = (_mm256_unpackhi_epi8(t00, z), _mm256_unpackhi_epi8(t10, z));
        let (h01, h11) = (_mm256_unpackhi_epi8(t01, z), _mm256_unpackhi_epi8(t11, z));
        let rl = lerp16(lerp16(l00, l10, xl), lerp16(l01, l11, xl), yl);
        let rh = lerp16(lerp16(h00, h10, xh), lerp16(h01, h11, xh), yh);
        _mm256_packus_epi16(rl, rh)
    }

    /// Lanes `0..n` eight at a time; returns how many it did (a multiple of 8).
    ///
    /// # Safety
    /// AVX2 must be present, and every `k[i]` of the lanes done must satisfy
    /// `k + pitch + 1 < level.texels.len()`.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn blend<const N: usize>(
        level: &PackedRgba8,
        k: &[i32; N],
        w: &[[i32; N]; 2],
        n: usize,
        px: &mut [u32; N],
    ) -> usize {
        let base = level.texels.as_ptr() as *const i64;
        let pitch = _mm256_set1_epi32(level.pitch as i32);
        let mut i = 0;
        while i + 8 <= n.min(N) {
            let kk = _mm256_loadu_si256(k.as_ptr().add(i) as *const __m256i);
            let wx = _mm256_loadu_si256(w[0].as_ptr().add(i) as *const __m256i);
            let wy = _mm256_loadu_si256(w[1].as_ptr().add(i) as *const __m256i);
            let r = filter8(corners(base, kk, pitch), wx, wy);
            _mm256_storeu_si256(px.as_mut_ptr().add(i) as *mut __m256i, r);
            i += 8;
        }
        i
    }
}

#[cfg(target_arch = "x86_64")]
mod fused;

#[cfg(test)]
mod tests;
