//! Textures: storage, formats, mipmaps, filtering and wrapping, PNG loading, procedurals.
//!
//! Every texel is stored decoded as `[f32; 4]`, whatever the format, so that sampling is
//! one code path and bilinear weights apply to the values the shader sees:
//!
//! | format | stored texel from an RGBA8 byte `c` |
//! | --- | --- |
//! | `unsigned` | `c / 255`, in [0, 1] |
//! | `signed` | `c / 127.5 - 1`, in [-1, 1] (0 -> -1, 255 -> 1; 127 and 128 straddle 0) |
//! | `float` | as given (procedural textures only) |
//! | `depth` | `c / 255` in the red channel of an 8-bit PNG, `v / 65535` of a 16-bit grey PNG, a PFM's float as read ([`files`]); compared, never filtered |
//! | `stencil` | `(1, 1, 1, c / 255)` from the red byte: SPEC's stencil form (1, 1, 1, s) |
//!
//! Conventions are OpenGL's: texel `(i, j)` has its centre at `((i + 0.5) / W, (j + 0.5) / H)`,
//! so bilinear filtering reads around `u * W - 0.5`; row 0 is `v = 0`, the bottom row of the
//! picture, which is the first row of a PNG file (as OpenGL's `glTexImage2D` reads it and as
//! the llvmpipe peer script loads it). Coordinates are `(s / q, t / q)` of the coordinate
//! set when `q` is finite and non-zero, `(s, t)` otherwise.
//!
//! `unsigned` and `depth` textures made from RGBA8 bytes also keep the bytes of level 0,
//! padded by a column and a row ([`Texture::packed`], [`packed`]), which the SIMD paths
//! read instead of the f32 texels, rebuilding each `c / 255` exactly (or, where a group of
//! lanes reads a few neighbouring texels of two rows, they copy the f32 texels from two
//! rows' loads); `depth` textures keep their depths one f32 a texel ([`Texture::depths`]).
//!
//! Batches of lookups ([`Texture::sample_lanes`], [`Texture::sample_depth_lanes`]) run on
//! the sampler kernels of `kernel` (every filter, wrap, size, format and shape, depth with
//! its border, written once over the vector operations of `simd` and compiled as portable,
//! AVX2 and AVX-512 copies), except power-of-two repeat bilinear RGBA8 lookups, which keep
//! their tuned paths in `lanes` (two passes, AVX2) and `avx512` (one fused pass with a
//! gather-free window). All bit for bit the values of [`Texture::sample`] and
//! [`Texture::sample_depth`]. The fastest copy the CPU runs is chosen once per process
//! up to the renderer's (`TEXSHADE_ISA=portable|avx2|avx512`, which the VM and the band
//! loop follow too; `TEXSHADE_TEXTURE_PATH=scalar|avx2` slows the sampler alone); the tests
//! (`sweep`) run every available one against the reference. Measurements: docs/perf.md,
//! "Sampler kernels".
//!
//! Trilinear filtering takes its level of detail from the rasteriser: the analytic
//! screen-space derivatives of the interpolated coordinate set at the fragment (see
//! [`crate::raster`]), `lod = log2(max(|d(sW, tH)/dx|, |d(sW, tH)/dy|))`. A lookup whose
//! coordinates come from a `texgen` of an earlier stage has no derivatives and uses level 0.

use std::fmt;
use std::io::Cursor;
use std::path::Path;

use glam::Vec4;

#[cfg(target_arch = "x86_64")]
mod avx2;
#[cfg(target_arch = "x86_64")]
mod avx512;
pub mod files;
mod kernel;
mod lanes;
pub mod layout;
pub mod mip;
pub mod packed;
pub mod shape;
mod simd;
#[cfg(test)]
mod sweep;
pub mod unorm8;

use lanes::LanePath;
pub use packed::PackedRgba8;
pub use shape::Shape;
use simd::IsaKind;
pub use unorm8::{Precision, Unorm8Texture};

/// Largest width or height a texture may have, and the largest texel count (both enforced
/// before any allocation, for loaded and procedural textures alike).
pub const MAX_TEXTURE_SIDE: u32 = 16384;
pub use crate::file_limit::MAX_TEXTURE_TEXELS;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Format {
    #[default]
    Unsigned,
    Signed,
    Float,
    Depth,
    Stencil,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Filter {
    Nearest,
    #[default]
    Bilinear,
    /// Bilinear within the two nearest mipmap levels, blended by the fractional LOD.
    Trilinear,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Wrap {
    #[default]
    Repeat,
    Clamp,
    /// Depth textures only (the generated shadow maps, [`crate::shadow`], and depth files
    /// with `wrap = "border"`): a lookup outside `[0, 1]^2`, or with `q <= 0` (behind the
    /// projector) or `q` not finite, reads `+inf` (nothing there occludes, so the compare
    /// says lit). On a colour texture it acts as `Clamp`; a scene that asks for it on one
    /// is refused.
    Border,
}

#[derive(Clone, Debug, PartialEq)]
pub enum TextureError {
    TooLarge { width: u32, height: u32 },
    Empty,
    Io(String),
    Decode(String),
}

impl fmt::Display for TextureError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TextureError::TooLarge { width, height } => write!(
                f,
                "texture of {width}x{height} texels is too large (at most {MAX_TEXTURE_SIDE} per side and {MAX_TEXTURE_TEXELS} texels)"
            ),
            TextureError::Empty => write!(f, "texture has no texels"),
            TextureError::Io(e) => write!(f, "{e}"),
            TextureError::Decode(e) => write!(f, "cannot decode the image: {e}"),
        }
    }
}

impl std::error::Error for TextureError {}

fn check_size(width: u32, height: u32) -> Result<(), TextureError> {
    if width == 0 || height == 0 {
        return Err(TextureError::Empty);
    }
    if width > MAX_TEXTURE_SIDE
        || height > MAX_TEXTURE_SIDE
        || width as u64 * height as u64 > MAX_TEXTURE_TEXELS
    {
        return Err(TextureError::TooLarge { width, height });
    }
    Ok(())
}

/// One mipmap level: `width * height` texels, row 0 first (v = 0).
#[derive(Clone, Debug, PartialEq)]
pub struct Level {
    pub width: u32,
    pub height: u32,
    pub texels: Vec<[f32; 4]>,
}

impl Level {
    fn texel(&self, i: i64, j: i64, wrap: Wrap) -> [f32; 4] {
        let i = wrap_index(i, self.width, wrap);
        let j = wrap_index(j, self.height, wrap);
        self.texels[j * self.width as usize + i]
    }

    fn nearest(&self, u: f32, v: f32, wrap: Wrap) -> [f32; 4] {
        let i = to_index(u * self.width as f32);
        let j = to_index(v * self.height as f32);
        self.texel(i, j, wrap)
    }

    fn bilinear(&self, u: f32, v: f32, wrap: Wrap) -> [f32; 4] {
        Grid::new(self, wrap).bilinear(&self.texels, u, v)
    }

    /// Half the size (at least 1), each texel the mean of the 2x2 (or fewer) it covers.
    fn downsample(&self) -> Level {
        let w = (self.width / 2).max(1);
        let h = (self.height / 2).max(1);
        let mut texels = Vec::with_capacity(w as usize * h as usize);
        for j in 0..h {
            for i in 0..w {
                let mut sum = [0.0f32; 4];
                let mut n = 0.0;
                for dj in 0..2 {
                    for di in 0..2 {
                        let (si, sj) = (2 * i + di, 2 * j + dj);
                        if si < self.width && sj < self.height {
                            let t = self.texels[(sj * self.width + si) as usize];
                            for c in 0..4 {
                                sum[c] += t[c];
                            }
                            n += 1.0;
                        }
                    }
                }
                texels.push(sum.map(|s| s / n));
            }
        }
        Level {
            width: w,
            height: h,
            texels,
        }
    }
}

/// A float index from a texel coordinate; NaN and huge values land somewhere harmless
/// (wrapping makes any index valid).
fn to_index(x: f32) -> i64 {
    if x.is_nan() {
        0
    } else {
        // `as` saturates; the clamp keeps `i + 1` from overflowing.
        (x.floor() as i64).clamp(-(1 << 40), 1 << 40)
    }
}

fn wrap_index(i: i64, n: u32, wrap: Wrap) -> usize {
    let n = n as i64;
    match wrap {
        Wrap::Repeat => i.rem_euclid(n) as usize,
        Wrap::Clamp | Wrap::Border => i.clamp(0, n - 1) as usize,
    }
}

/// A level's sampling constants, computed once per batch of lookups: the bilinear filter
/// with a floor that needs no libm call and wrapping without a division for power-of-two
/// repeat. Every result is bit for bit what the plain formulas give (`floor`, `rem_euclid`).
#[derive(Clone, Copy, Debug)]
struct Grid {
    wf: f32,
    hf: f32,
    w: i64,
    h: i64,
    /// `w - 1` and `h - 1` when both sides are powers of two and the wrap is repeat.
    mask: Option<(i64, i64)>,
    wrap: Wrap,
}

/// Below this magnitude an f32 may have a fraction and truncation fits an i32 exactly.
const FRACTIONAL: f32 = 8_388_608.0;

impl Grid {
    fn new(level: &Level, wrap: Wrap) -> Grid {
        let (w, h) = (level.width, level.height);
        let mask = (wrap == Wrap::Repeat && w.is_power_of_two() && h.is_power_of_two())
            .then(|| (w as i64 - 1, h as i64 - 1));
        Grid {
            wf: w as f32,
            hf: h as f32,
            w: w as i64,
            h: h as i64,
            mask,
            wrap,
        }
    }

    /// `(floor(x), to_index(floor(x)))`.
    #[inline(always)]
    fn floor(x: f32) -> (f32, i64) {
        if x.abs() < FRACTIONAL {
            let t = x as i32;
            let t = t - ((t as f32) > x) as i32;
            (t as f32, t as i64)
        } else {
            let f = x.floor();
            (f, to_index(f))
        }
    }

    /// Texel indices `i` and `i + 1` along a side of `n` texels.
    #[inline(always)]
    fn pair(&self, i: i64, n: i64, mask: Option<i64>) -> (usize, usize) {
        match (mask, self.wrap) {
            (Some(m), _) => ((i & m) as usize, ((i + 1) & m) as usize),
            (None, Wrap::Repeat) => {
                let a = i.rem_euclid(n);
                let b = if a + 1 == n { 0 } else { a + 1 };
                (a as usize, b as usize)
            }
            (None, Wrap::Clamp | Wrap::Border) => {
                (i.clamp(0, n - 1) as usize, (i + 1).clamp(0, n - 1) as usize)
            }
        }
    }

    #[inline(always)]
    fn bilinear(&self, texels: &[[f32; 4]], u: f32, v: f32) -> [f32; 4] {
        let x = u * self.wf - 0.5;
        let y = v * self.hf - 0.5;
        let (fx, i) = Grid::floor(x);
        let (fy, j) = Grid::floor(y);
        let (i0, i1) = self.pair(i, self.w, self.mask.map(|m| m.0));
        let (j0, j1) = self.pair(j, self.h, self.mask.map(|m| m.1));
        Grid::blend(texels, self.w as usize, [i0, i1, j0, j1], x - fx, y - fy)
    }

    /// [`Grid::bilinear`] for power-of-two repeat (`mask` is `self.mask`): the same
    /// values, with the wrap decided by the caller once for many lookups.
    #[inline(always)]
    fn bilinear_masked(&self, texels: &[[f32; 4]], u: f32, v: f32, mask: (i64, i64)) -> [f32; 4] {
        let x = u * self.wf - 0.5;
        let y = v * self.hf - 0.5;
        let (fx, i) = Grid::floor(x);
        let (fy, j) = Grid::floor(y);
        let (mx, my) = mask;
        let idx = [
            (i & mx) as usize,
            ((i + 1) & mx) as usize,
            (j & my) as usize,
            ((j + 1) & my) as usize,
        ];
        Grid::blend(texels, self.w as usize, idx, x - fx, y - fy)
    }

    /// The weighted sum of the four texels `[i0, i1, j0, j1]` at fractions `(ax, ay)`,
    /// per channel `(t00 (1 - ax) + t10 ax) (1 - ay) + (t01 (1 - ax) + t11 ax) ay`: four
    /// channels at once (glam's SSE2 vectors: separate multiplies and adds, never fused,
    /// so every channel is the same IEEE arithmetic as the scalar formula).
    #[inline(always)]
    fn blend(texels: &[[f32; 4]], w: usize, idx: [usize; 4], ax: f32, ay: f32) -> [f32; 4] {
        let [i0, i1, j0, j1] = idx;
        let fetch = |k: usize| Vec4::from_array(texels.get(k).copied().unwrap_or([0.0; 4]));
        let (r0, r1) = (j0 * w, j1 * w);
        let (t00, t10, t01, t11) = (
            fetch(r0 + i0),
            fetch(r0 + i1),
            fetch(r1 + i0),
            fetch(r1 + i1),
        );
        let (bx, by) = (Vec4::splat(1.0 - ax), Vec4::splat(1.0 - ay));
        let (ax, ay) = (Vec4::splat(ax), Vec4::splat(ay));
        let bottom = t00 * bx + t10 * ax;
        let top = t01 * bx + t11 * ax;
        (bottom * by + top * ay).to_array()
    }
}

/// A texture object: its levels (level 0 only unless trilinear), format and sampler state.
#[derive(Clone, Debug, PartialEq)]
pub struct Texture {
    pub format: Format,
    pub filter: Filter,
    pub wrap: Wrap,
    pub levels: Vec<Level>,
    /// Flat, or an environment map sampled by direction ([`shape`]).
    pub shape: Shape,
    /// Level 0's RGBA8 bytes, padded by one column and one row for `wrap`
    /// ([`PackedRgba8`] states the layout), kept for [`Format::Unsigned`] textures made by
    /// [`Texture::from_rgba8`], and for its [`Format::Depth`] ones as the bytes
    /// `(red, 0, 0, 255)` (what their texels decode to). Invariant:
    /// `levels[0].texels[j * w + i][c]` is `byte c of packed.texels[j * pitch + i] / 255`
    /// (f32 division); the SIMD paths gather these instead of the f32 texels (a quarter of
    /// the memory: a 1024x1024 depth map is 4 MiB instead of 16). `None` for every other
    /// texture, and whoever edits `levels[0]` must reset it (a changed `wrap` or size is
    /// detected; the kernels also take it only for those two formats).
    pub packed: Option<PackedRgba8>,
    /// Level 0's depths (the red channel), one f32 a texel, `width` to a row: kept for
    /// [`Format::Depth`] textures made by [`Texture::new`] (so also [`Texture::from_rgba8`]
    /// and depth files), which the depth kernels read instead of the `[f32; 4]` texels (a
    /// quarter of the memory: a 1024x1024 map is 4 MiB instead of 16). Invariant:
    /// `depths[k] == levels[0].texels[k][0]` bit for bit; `None` for other textures, and
    /// whoever edits `levels[0]` must reset it (the kernels take it only at the level's
    /// size).
    pub depths: Option<Vec<f32>>,
    /// Trilinear textures: levels `1..` again as channel planes ([`mip::MipPlanes`]), which
    /// the AVX-512 trilinear kernel reads without gathers. Whoever edits those levels'
    /// texels must reset it (a changed size is detected).
    pub planes: Option<mip::MipPlanes>,
}

impl Texture {
    /// A texture from decoded texels (row 0 = v = 0). Builds mipmaps for trilinear.
    pub fn new(
        width: u32,
        height: u32,
        texels: Vec<[f32; 4]>,
        format: Format,
        filter: Filter,
        wrap: Wrap,
    ) -> Result<Texture, TextureError> {
        check_size(width, height)?;
        if texels.len() != width as usize * height as usize {
            return Err(TextureError::Decode(format!(
                "{} texels given for {width}x{height}",
                texels.len()
            )));
        }
        let mut levels = vec![Level {
            width,
            height,
            texels,
        }];
        if filter == Filter::Trilinear && !matches!(format, Format::Depth | Format::Stencil) {
            while let Some(last) = levels.last() {
                if last.width == 1 && last.height == 1 {
                    break;
                }
                let next = last.downsample();
                levels.push(next);
            }
        }
        let depths =
            (format == Format::Depth).then(|| levels[0].texels.iter().map(|t| t[0]).collect());
        let planes = (levels.len() > 1).then(|| mip::MipPlanes::new(&levels));
        Ok(Texture {
            format,
            filter,
            wrap,
            levels,
            shape: Shape::Flat,
            packed: None,
            depths,
            planes,
        })
    }

    /// A texture from RGBA8 bytes (row 0 = v = 0), decoded per [`Format`].
    pub fn from_rgba8(
        width: u32,
        height: u32,
        bytes: &[u8],
        format: Format,
        filter: Filter,
        wrap: Wrap,
    ) -> Result<Texture, TextureError> {
        check_size(width, height)?;
        let texels = bytes
            .chunks_exact(4)
            .map(|p| decode_rgba8(p, format))
            .collect();
        let mut tex = Texture::new(width, height, texels, format, filter, wrap)?;
        match format {
            Format::Unsigned => tex.packed = Some(PackedRgba8::new(width, height, bytes, wrap)),
            Format::Depth => {
                let red: Vec<u8> = bytes
                    .chunks_exact(4)
                    .flat_map(|p| [p[0], 0, 0, 255])
                    .collect();
                tex.packed = Some(PackedRgba8::new(width, height, &red, wrap));
            }
            _ => {}
        }
        Ok(tex)
    }

    /// Load a PNG file, with decode limits so that a huge image is an error, not an OOM.
    pub fn load_png(
        path: &Path,
        format: Format,
        filter: Filter,
        wrap: Wrap,
    ) -> Result<Texture, TextureError> {
        let bytes = crate::file_limit::read_with_header(path, PNG_HEADER, png_limit)
            .map_err(|e| TextureError::Io(format!("cannot read `{}`: {e}", path.display())))?;
        Texture::decode_png(&bytes, format, filter, wrap)
    }

    pub fn decode_png(
        bytes: &[u8],
        format: Format,
        filter: Filter,
        wrap: Wrap,
    ) -> Result<Texture, TextureError> {
        let mut reader =
            image::ImageReader::with_format(Cursor::new(bytes), image::ImageFormat::Png);
        let mut limits = image::Limits::default();
        limits.max_image_width = Some(MAX_TEXTURE_SIDE);
        limits.max_image_height = Some(MAX_TEXTURE_SIDE);
        limits.max_alloc = Some(MAX_TEXTURE_TEXELS * 8);
        reader.limits(limits.clone());
        let (w, h) = reader
            .into_dimensions()
            .map_err(|e| TextureError::Decode(e.to_string()))?;
        check_size(w, h)?;
        let mut reader =
            image::ImageReader::with_format(Cursor::new(bytes), image::ImageFormat::Png);
        reader.limits(limits);
        let img = reader
            .decode()
            .map_err(|e| TextureError::Decode(e.to_string()))?
            .into_rgba8();
        let (w, h) = img.dimensions();
        Texture::from_rgba8(w, h, img.as_raw(), format, filter, wrap)
    }

    pub fn width(&self) -> u32 {
        self.levels[0].width
    }

    pub fn height(&self) -> u32 {
        self.levels[0].height
    }

    /// Filtered sample at `coord` (see the module docs for the coordinate rule), at level
    /// of detail `lod` (only trilinear textures use it).
    pub fn sample(&self, coord: [f32; 4], lod: f32) -> [f32; 4] {
        if self.shape != Shape::Flat {
            return shape::sample(self, coord);
        }
        let (u, v) = project(coord);
        let base = &self.levels[0];
        match self.filter {
            _ if matches!(self.format, Format::Depth) => base.nearest(u, v, self.wrap),
            Filter::Nearest => base.nearest(u, v, self.wrap),
            Filter::Bilinear => base.bilinear(u, v, self.wrap),
            Filter::Trilinear => {
                let top = (self.levels.len() - 1) as f32;
                let lod = if lod.is_nan() {
                    0.0
                } else {
                    lod.clamp(0.0, top)
                };
                let l0 = lod.floor();
                let t = lod - l0;
                let a = self.levels[l0 as usize].bilinear(u, v, self.wrap);
                if t == 0.0 {
                    return a;
                }
                let b = self.levels[(l0 as usize + 1).min(self.levels.len() - 1)]
                    .bilinear(u, v, self.wrap);
                std::array::from_fn(|c| a[c] * (1.0 - t) + b[c] * t)
            }
        }
    }

    /// [`Texture::sample`] for lanes `0..n` of a structure-of-arrays batch: lane `i` reads
    /// `coords[k][i]` and writes `out[k][i]`, at level of detail `lod[i]` (0 where `lod` is
    /// absent or short). The same values as one [`Texture::sample`] per lane, bit for bit;
    /// the filter and the level's constants are decided once for all lanes.
    pub fn sample_lanes<const N: usize>(
        &self,
        coords: [&[f32; N]; 4],
        n: usize,
        lod: Option<&[f32]>,
        out: &mut [[f32; N]; 4],
    ) {
        let n = n.min(N);
        if self.packed_pow2_bilinear() {
            self.bilinear_lanes(LanePath::best(), coords, n, out);
        } else {
            self.sample_lanes_on(IsaKind::best(), coords, n, lod, out);
        }
    }

    /// Whether this texture's lookups read their coordinates through `project` alone, so
    /// that [`Texture::sample_lanes`] at the coordinates [`Texture::project_lanes`] makes of
    /// `coords` gives, bit for bit, what it gives at `coords`: a flat texture (environment
    /// maps read a direction). Every path of a flat lookup (the reference
    /// [`Texture::sample`], the kernels, the power-of-two repeat paths) starts with
    /// `(u, v) = project(s, t, q)` and reads neither `r` nor `q` again, and `project` of
    /// `(u, v, 0, 1)` is `(u, v)`: q = 1 never divides, and `u`, `v` are already finite.
    pub fn reads_projected(&self) -> bool {
        self.shape == Shape::Flat
    }

    /// `(u, v, 0, 1)` for lanes `0..n` of `coords`, `(u, v)` the flat lookups' `project`
    /// of `(s, t, q)`: one projection for every lookup of a coordinate set (the division
    /// by q is the slowest step of a projective lookup). Lanes past `n` up to the end of
    /// the last group of 8 or 16 are written too, the rest of `out` left alone.
    pub fn project_lanes<const N: usize>(
        coords: [&[f32; N]; 4],
        n: usize,
        out: &mut [[f32; N]; 4],
    ) {
        kernel::project_lanes(IsaKind::best(), coords, n, out)
    }

    /// What lookups of this texture at one set of coordinates can share with other
    /// textures' lookups there ([`Texture::sample_lanes_keeping`],
    /// [`Texture::sample_lanes_kept`]): its size, a key below 2^48, where its lookups take
    /// the AVX2 tuned pass (a power-of-two repeat bilinear RGBA8 texture on a CPU whose
    /// widest copy is AVX2: its two passes, positions then blend, keep the positions
    /// between them); `None` elsewhere. The texel positions of a lookup are a function
    /// of its coordinates and the texture's size alone.
    pub fn position_key(&self) -> Option<u64> {
        if !(self.packed_pow2_bilinear() && lanes::keeps_positions()) {
            return None;
        }
        let base = &self.levels[0];
        let (w, h) = (u64::from(base.width), u64::from(base.height));
        (w < 1 << 24 && h < 1 << 24).then_some(w | h << 24)
    }

    /// [`Texture::sample_lanes`] (lanes `0..n`), keeping the texel positions in `kept`
    /// for [`Texture::sample_lanes_kept`] of a texture with the same
    /// [`Texture::position_key`] at the same coordinates; returns the word that call
    /// needs too. Where the key is `None` this is [`Texture::sample_lanes`], `kept` is
    /// left alone and the word says so (the later calls then read the coordinates).
    pub fn sample_lanes_keeping<const N: usize>(
        &self,
        coords: [&[f32; N]; 4],
        n: usize,
        kept: &mut [[f32; N]; 4],
        out: &mut [[f32; N]; 4],
    ) -> u64 {
        if let Some((texels, packed, g, mask)) = self.kept_level() {
            let path = LanePath::best();
            return lanes::keeping(path, texels, packed, g, mask, coords, n, kept, out);
        }
        self.sample_lanes(coords, n, None, out);
        u64::MAX
    }

    /// [`Texture::sample_lanes`] (lanes `0..n`) from the positions an earlier
    /// [`Texture::sample_lanes_keeping`] kept (`kept`, and `word` what it returned), of a
    /// texture with the same [`Texture::position_key`] at the same `coords` and `n`: the
    /// texel fetches and the blend only, bit for bit what [`Texture::sample_lanes`] gives
    /// then. (Positions from anywhere else give wrong values, never reads outside the
    /// texture: every index is wrapped by the size's mask.) Where the key is `None` this
    /// is [`Texture::sample_lanes`].
    pub fn sample_lanes_kept<const N: usize>(
        &self,
        coords: [&[f32; N]; 4],
        kept: &[[f32; N]; 4],
        word: u64,
        n: usize,
        out: &mut [[f32; N]; 4],
    ) {
        if let Some((texels, packed, g, mask)) = self.kept_level().filter(|_| word != u64::MAX) {
            let path = LanePath::best();
            return lanes::kept(path, texels, packed, g, mask, coords, kept, word, n, out);
        }
        self.sample_lanes(coords, n, None, out);
    }

    /// What the kept-position lookups read, where this texture has a
    /// [`Texture::position_key`]: the base level's texels, its packed words, its grid and
    /// the power-of-two masks.
    #[allow(clippy::type_complexity)]
    fn kept_level(&self) -> Option<(&[[f32; 4]], Option<&PackedRgba8>, Grid, (i64, i64))> {
        self.position_key()?;
        let base = &self.levels[0];
        let g = Grid::new(base, self.wrap);
        let mask = g.mask?;
        Some((&base.texels[..], self.packed.as_ref(), g, mask))
    }

    /// Whether [`Texture::sample_lanes`] takes the tuned power-of-two repeat RGBA8 bilinear
    /// paths ([`lanes`], [`avx512`]) rather than the general kernels ([`kernel`]).
    fn packed_pow2_bilinear(&self) -> bool {
        let bilinear = self.filter == Filter::Bilinear
            || (self.filter == Filter::Trilinear && self.levels.len() == 1);
        let base = &self.levels[0];
        let (w, h) = (base.width, base.height);
        bilinear
            && self.format == Format::Unsigned
            && self.shape == Shape::Flat
            && self.wrap == Wrap::Repeat
            && w.is_power_of_two()
            && h.is_power_of_two()
            && base.texels.len() == w as usize * h as usize
            && self
                .packed
                .as_ref()
                .is_some_and(|p| p.fits(w, h, Wrap::Repeat))
    }

    /// [`Texture::sample_lanes`] on the general kernels' copy `isa` (one the CPU runs),
    /// or lane by lane through [`Texture::sample`] where no kernel reads the texture (its
    /// texel arrays edited out of shape).
    fn sample_lanes_on<const N: usize>(
        &self,
        isa: IsaKind,
        coords: [&[f32; N]; 4],
        n: usize,
        lod: Option<&[f32]>,
        out: &mut [[f32; N]; 4],
    ) {
        let n = n.min(N);
        let mut plan = kernel::Plan::new();
        if plan.colour_for(self, lod.map(|l| (l, n))) {
            return kernel::sample(isa, &plan, coords, n, lod, out);
        }
        for i in 0..n {
            let c = [coords[0][i], coords[1][i], coords[2][i], coords[3][i]];
            let l = lod.and_then(|l| l.get(i)).copied().unwrap_or(0.0);
            let x = self.sample(c, l);
            for k in 0..4 {
                out[k][i] = x[k];
            }
        }
    }

    /// The bilinear part of [`Texture::sample_lanes`] (a flat, filtered texture at level
    /// 0), on the implementation `path`.
    fn bilinear_lanes<const N: usize>(
        &self,
        path: LanePath,
        coords: [&[f32; N]; 4],
        n: usize,
        out: &mut [[f32; N]; 4],
    ) {
        let base = &self.levels[0];
        let g = Grid::new(base, self.wrap);
        let texels = &base.texels[..];
        if let Some(mask) = g.mask {
            let packed = self.packed.as_ref();
            return lanes::bilinear_pow2(path, texels, packed, g, mask, coords, n, out);
        }
        let [s, t, _, q] = coords;
        for i in 0..n.min(N) {
            let (u, v) = project([s[i], t[i], 0.0, q[i]]);
            let x = g.bilinear(texels, u, v);
            for (o, v) in out.iter_mut().zip(x) {
                o[i] = v;
            }
        }
    }

    /// [`Texture::sample_depth`] for lanes `0..n`.
    pub fn sample_depth_lanes<const N: usize>(
        &self,
        coords: [&[f32; N]; 4],
        n: usize,
        out: &mut [f32; N],
    ) {
        self.sample_depth_lanes_on(IsaKind::best(), coords, n, out);
    }

    /// [`Texture::sample_depth_lanes`] on the copy `isa` (one the CPU runs).
    fn sample_depth_lanes_on<const N: usize>(
        &self,
        isa: IsaKind,
        coords: [&[f32; N]; 4],
        n: usize,
        out: &mut [f32; N],
    ) {
        let n = n.min(N);
        let mut plan = kernel::Plan::new();
        if plan.depth(self) {
            return kernel::sample_depth(isa, &plan, coords, n, out);
        }
        for (i, o) in out.iter_mut().enumerate().take(n) {
            *o = self.sample_depth([coords[0][i], coords[1][i], coords[2][i], coords[3][i]]);
        }
    }

    /// The stored depth at the nearest texel of level 0: compared, never filtered.
    /// With [`Wrap::Border`], `+inf` outside the map (see there).
    pub fn sample_depth(&self, coord: [f32; 4]) -> f32 {
        if self.wrap == Wrap::Border {
            let q = coord[3];
            // `!(q > 0)` also catches NaN; a finite q > 0 and finite s, t give finite u, v
            // unless the quotient overflows, which the range test then rejects.
            if !(q > 0.0 && q.is_finite()) {
                return f32::INFINITY;
            }
            let (u, v) = (coord[0] / q, coord[1] / q);
            if !((0.0..=1.0).contains(&u) && (0.0..=1.0).contains(&v)) {
                return f32::INFINITY;
            }
        }
        let (u, v) = project(coord);
        self.levels[0].nearest(u, v, self.wrap)[0]
    }
}

/// `(s/q, t/q)` (or `(s, t)`), with non-finite results read as 0 so no NaN can reach
/// the filter weights.
fn project(c: [f32; 4]) -> (f32, f32) {
    let q = c[3];
    let (u, v) = if q.is_finite() && q != 0.0 && q != 1.0 {
        (c[0] / q, c[1] / q)
    } else {
        (c[0], c[1])
    };
    let fin = |x: f32| if x.is_finite() { x } else { 0.0 };
    (fin(u), fin(v))
}

fn decode_rgba8(p: &[u8], format: Format) -> [f32; 4] {
    let unorm = |c: u8| c as f32 / 255.0;
    match format {
        Format::Unsigned | Format::Float => [unorm(p[0]), unorm(p[1]), unorm(p[2]), unorm(p[3])],
        Format::Signed => std::array::from_fn(|i| p[i] as f32 / 127.5 - 1.0),
        Format::Depth => [unorm(p[0]), 0.0, 0.0, 1.0],
        Format::Stencil => [1.0, 1.0, 1.0, unorm(p[0])],
    }
}

/// Procedural textures, for tests and scenes that need no files.
#[derive(Clone, Debug, PartialEq)]
pub enum Procedural {
    /// `cells` x `cells` squares alternating between two colours, (0, 0) taking `colors[0]`.
    Checker { cells: u32, colors: [[f32; 4]; 2] },
    /// From `colors[0]` at u = 0 to `colors[1]` at u = 1 (texel centres), constant in v.
    Gradient { colors: [[f32; 4]; 2] },
    /// The same texel everywhere.
    Solid { color: [f32; 4] },
    /// The slopes of the height field `h = a / (2 pi c) sin(2 pi c u) sin(2 pi c v)`
    /// (`c = cells`, `a = amplitude`): `(dh/du, dh/dv, 0, 1)`, each in [-a, a], for a
    /// signed texture that perturbs a normal along the tangent and bitangent.
    Bumps { cells: u32, amplitude: f32 },
}

impl Procedural {
    /// Texels of a `width` x `height` image, stored as given (no byte quantisation); a
    /// `stencil` format keeps (1, 1, 1, red).
    pub fn texels(
        &self,
        width: u32,
        height: u32,
        format: Format,
    ) -> Result<Vec<[f32; 4]>, TextureError> {
        check_size(width, height)?;
        let mut out = Vec::with_capacity(width as usize * height as usize);
        for j in 0..height {
            for i in 0..width {
                let c = match self {
                    Procedural::Checker { cells, colors } => {
                        let cells = (*cells).max(1) as u64;
                        let ci = i as u64 * cells / width as u64;
                        let cj = j as u64 * cells / height as u64;
                        colors[((ci + cj) % 2) as usize]
                    }
                    Procedural::Gradient { colors } => {
                        let t = if width > 1 {
                            i as f32 / (width - 1) as f32
                        } else {
                            0.0
                        };
                        std::array::from_fn(|c| colors[0][c] * (1.0 - t) + colors[1][c] * t)
                    }
                    Procedural::Solid { color } => *color,
                    Procedural::Bumps { cells, amplitude } => {
                        let k = std::f32::consts::TAU * (*cells).max(1) as f32;
                        let u = (i as f32 + 0.5) / width as f32;
                        let v = (j as f32 + 0.5) / height as f32;
                        let (su, cu) = (k * u).sin_cos();
                        let (sv, cv) = (k * v).sin_cos();
                        [amplitude * cu * sv, amplitude * su * cv, 0.0, 1.0]
                    }
                };
                out.push(match format {
                    Format::Stencil => [1.0, 1.0, 1.0, c[0]],
                    _ => c,
                });
            }
        }
        Ok(out)
    }
}

/// Bytes of a PNG's signature and its IHDR chunk, which every PNG starts with.
const PNG_HEADER: usize = 8 + 8 + 13 + 4;

/// The most bytes a PNG file with this header can sensibly have: its image data stored
/// uncompressed at the widest pixel (16-bit RGBA) with deflate's stored-block overhead,
/// plus a megabyte for other chunks; so a wrong file (`/dev/zero`) costs its header, and a
/// real one at most a little more than its pixels.
fn png_limit(header: &[u8]) -> Result<u64, String> {
    const SIGNATURE: &[u8] = b"\x89PNG\r\n\x1a\n";
    if header.len() < PNG_HEADER || !header.starts_with(SIGNATURE) || &header[12..16] != b"IHDR" {
        return Err("not a PNG file (no PNG signature and IHDR header)".into());
    }
    let be = |at: usize| {
        u32::from_be_bytes([header[at], header[at + 1], header[at + 2], header[at + 3]])
    };
    let (w, h) = (be(16) as u64, be(20) as u64);
    if w == 0 || h == 0 || w * h > crate::file_limit::MAX_TEXTURE_TEXELS {
        return Err(format!(
            "the PNG is {w}x{h}: a texture has 1 to {} texels",
            crate::file_limit::MAX_TEXTURE_TEXELS
        ));
    }
    let raw = h * (1 + 8 * w);
    Ok((raw + raw / 1024 + (1 << 20)).min(crate::file_limit::MAX_PNG_BYTES))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tex2x2(filter: Filter, wrap: Wrap) -> Texture {
        // Row 0 (v = 0): 0.0, 0.2 ; row 1: 0.4, 0.6 (red channel).
        let t = |r: f32| [r, 0.0, 0.0, 1.0];
        Texture::new(
            2,
            2,
            vec![t(0.0), t(0.2), t(0.4), t(0.6)],
            Format::Float,
            filter,
            wrap,
        )
        .unwrap()
    }

    #[test]
    fn nearest_picks_the_texel_containing_the_point() {
        let tx = tex2x2(Filter::Nearest, Wrap::Repeat);
        assert_eq!(tx.sample([0.25, 0.25, 0.0, 1.0], 0.0)[0], 0.0);
        assert_eq!(tx.sample([0.75, 0.25, 0.0, 1.0], 0.0)[0], 0.2);
        assert_eq!(tx.sample([0.25, 0.75, 0.0, 1.0], 0.0)[0], 0.4);
        // Repeat: u = 1.25 is u = 0.25.
        assert_eq!(tx.sample([1.25, -0.25, 0.0, 1.0], 0.0)[0], 0.4);
    }

    #[test]
    fn bilinear_uses_texel_centres() {
        let tx = tex2x2(Filter::Bilinear, Wrap::Clamp);
        // At a texel centre: that texel exactly.
        assert_eq!(tx.sample([0.25, 0.25, 0.0, 1.0], 0.0)[0], 0.0);
        // Centre of the texture: mean of four.
        let m = tx.sample([0.5, 0.5, 0.0, 1.0], 0.0)[0];
        assert!((m - 0.3).abs() < 1e-6, "{m}");
        // Clamp: past the edge the edge texels.
        assert_eq!(tx.sample([0.0, 0.0, 0.0, 1.0], 0.0)[0], 0.0);
        // u = 0.5, v = 0.25: halfway between 0.0 and 0.2.
        let h = tx.sample([0.5, 0.25, 0.0, 1.0], 0.0)[0];
        assert!((h - 0.1).abs() < 1e-6, "{h}");
    }

    #[test]
    fn bilinear_repeat_wraps_across_the_edge() {
        let tx = tex2x2(Filter::Bilinear, Wrap::Repeat);
        // u = 0, v = 0.25: halfway between texel 1 (wrapped, 0.2) and texel 0 (0.0).
        let h = tx.sample([0.0, 0.25, 0.0, 1.0], 0.0)[0];
        assert!((h - 0.1).abs() < 1e-6, "{h}");
    }

    #[test]
    fn trilinear_blends_levels() {
        let tx = tex2x2(Filter::Trilinear, Wrap::Clamp);
        assert_eq!(tx.levels.len(), 2);
        assert!((tx.levels[1].texels[0][0] - 0.3).abs() < 1e-6);
        let a = tx.sample([0.25, 0.25, 0.0, 1.0], 0.0)[0];
        let b = tx.sample([0.25, 0.25, 0.0, 1.0], 1.0)[0];
        let c = tx.sample([0.25, 0.25, 0.0, 1.0], 0.5)[0];
        assert_eq!(a, 0.0);
        assert!((b - 0.3).abs() < 1e-6);
        assert!((c - 0.15).abs() < 1e-6);
        // NaN and out-of-range LOD are clamped, never NaN.
        assert!(!tx.sample([0.25, 0.25, 0.0, 1.0], f32::NAN)[0].is_nan());
        assert!(!tx.sample([f32::NAN, 0.25, 0.0, 1.0], 9.0)[0].is_nan());
    }

    #[test]
    fn formats_decode_bytes() {
        assert_eq!(
            decode_rgba8(&[0, 255, 51, 255], Format::Unsigned),
            [0.0, 1.0, 0.2, 1.0]
        );
        assert_eq!(
            decode_rgba8(&[0, 255, 0, 255], Format::Signed)[..2],
            [-1.0, 1.0]
        );
        assert_eq!(
            decode_rgba8(&[51, 0, 0, 0], Format::Stencil),
            [1.0, 1.0, 1.0, 0.2]
        );
    }

    #[test]
    fn depth_is_never_filtered() {
        let d = |z: f32| [z, 0.0, 0.0, 1.0];
        let tx = Texture::new(
            2,
            1,
            vec![d(0.1), d(0.9)],
            Format::Depth,
            Filter::Bilinear,
            Wrap::Clamp,
        )
        .unwrap();
        assert_eq!(tx.sample_depth([0.49, 0.5, 0.0, 1.0]), 0.1);
        assert_eq!(tx.sample_depth([0.51, 0.5, 0.0, 1.0]), 0.9);
    }

    #[test]
    fn border_depth_reads_far_outside_the_map_and_behind_the_projector() {
        let d = |z: f32| [z, 0.0, 0.0, 1.0];
        let tx = Texture::new(
            2,
            1,
            vec![d(0.1), d(0.9)],
            Format::Depth,
            Filter::Nearest,
            Wrap::Border,
        )
        .unwrap();
        // Inside: the nearest texel, also projectively (s/q, t/q).
        assert_eq!(tx.sample_depth([0.25, 0.5, 0.0, 1.0]), 0.1);
        assert_eq!(tx.sample_depth([1.5, 1.0, 0.0, 2.0]), 0.9);
        for c in [
            [-0.01, 0.5, 0.0, 1.0],
            [0.5, 1.01, 0.0, 1.0],
            [0.25, 0.5, 0.0, -1.0], // behind the projector: mirrored inside, still far
            [-0.25, -0.5, 0.0, -1.0],
            [0.25, 0.5, 0.0, 0.0],
            [0.25, 0.5, 0.0, f32::NAN],
            [f32::NAN, 0.5, 0.0, 1.0],
            [f32::INFINITY, 0.5, 0.0, 1.0],
            [1e30, 0.5, 0.0, 1e-30],
        ] {
            assert_eq!(tx.sample_depth(c), f32::INFINITY, "{c:?}");
        }
        // Colour lookups of a border texture clamp.
        let mut c = tx.clone();
        c.format = Format::Float;
        assert_eq!(c.sample([-3.0, 0.5, 0.0, 1.0], 0.0)[0], 0.1);
    }

    #[test]
    fn sizes_are_limited() {
        assert!(matches!(
            Procedural::Solid { color: [0.0; 4] }.texels(100_000, 100_000, Format::Unsigned),
            Err(TextureError::TooLarge { .. })
        ));
        assert_eq!(
            Procedural::Solid { color: [0.0; 4] }.texels(0, 4, Format::Unsigned),
            Err(TextureError::Empty)
        );
    }

    #[test]
    fn lane_sampling_is_bit_exact_with_single_samples() {
        let texels = |w: u32, h: u32| -> Vec<[f32; 4]> {
            (0..w * h)
                .map(|k| {
                    let x = (k.wrapping_mul(2654435761) >> 8) as f32 / 16_777_216.0;
                    [x, 1.0 - x, x * x, 0.5]
                })
                .collect()
        };
        let specials = [
            0.0,
            0.5,
            -0.25,
            1.0,
            7.3,
            -1e6,
            1e7,
            3e38,
            f32::NAN,
            f32::INFINITY,
            -0.0,
        ];
        for (w, h) in [(8, 4), (5, 3), (1, 1)] {
            for wrap in [Wrap::Repeat, Wrap::Clamp] {
                for filter in [Filter::Bilinear, Filter::Nearest, Filter::Trilinear] {
                    let tx = Texture::new(w, h, texels(w, h), Format::Float, filter, wrap).unwrap();
                    const N: usize = 64;
                    let mut coords = [[0.0f32; N]; 4];
                    let mut lod = [0.0f32; N];
                    for i in 0..N {
                        let f = i as f32;
                        coords[0][i] = (f * 0.173).sin() * 2.0;
                        coords[1][i] = (f * 0.311).cos() * 3.0;
                        coords[3][i] = if i % 3 == 0 { 1.0 } else { 0.5 + f * 0.01 };
                        lod[i] = f * 0.05 - 0.5;
                    }
                    for (k, &x) in specials.iter().enumerate() {
                        coords[k % 2][k * 3] = x;
                        coords[3][k * 3 + 1] = x;
                    }
                    let mut out = [[0.0f32; N]; 4];
                    for n in [N, 37] {
                        tx.sample_lanes(coords.each_ref(), n, Some(&lod), &mut out);
                        assert_lanes_are_samples(&tx, coords.each_ref(), &lod, n, &out, &|i, c| {
                            format!("{w}x{h} {wrap:?} {filter:?} lane {i} {c:?}")
                        });
                    }
                }
            }
        }
    }

    /// Every lane path this CPU runs (the RGBA8 ones gathering [`Texture::packed`]) gives
    /// bit for bit the one-sample values, on textures holding every byte value in every
    /// channel, with batch lengths that leave tails.
    #[test]
    #[allow(clippy::needless_range_loop)]
    fn rgba8_lane_sampling_is_bit_exact_with_single_samples() {
        for (w, h) in [(16u32, 16u32), (32, 8), (1, 1), (6, 4), (256, 2)] {
            let bytes: Vec<u8> = (0..w * h * 4)
                .map(|k| (k.wrapping_mul(2654435761) >> 13) as u8 ^ (k as u8))
                .collect();
            for wrap in [Wrap::Repeat, Wrap::Clamp] {
                let tx =
                    Texture::from_rgba8(w, h, &bytes, Format::Unsigned, Filter::Bilinear, wrap)
                        .unwrap();
                assert!(tx.packed.is_some());
                const N: usize = 128;
                let mut coords = [[0.0f32; N]; 4];
                for i in 0..N {
                    let f = i as f32;
                    coords[0][i] = (f * 0.173).sin() * 2.0 + f * 0.01;
                    coords[1][i] = (f * 0.311).cos() * 3.0;
                    coords[3][i] = if i % 3 == 0 { 1.0 } else { 0.5 + f * 0.01 };
                }
                for path in LanePath::available() {
                    for n in [N, 61, 16, 7] {
                        let mut out = [[0.0f32; N]; 4];
                        tx.bilinear_lanes(path, coords.each_ref(), n, &mut out);
                        assert_lanes_are_samples(
                            &tx,
                            coords.each_ref(),
                            &[0.0; N],
                            n,
                            &out,
                            &|i, _| format!("{w}x{h} {wrap:?} {path:?} n {n} lane {i}"),
                        );
                        // Lanes past `n` are left alone.
                        assert!(out.iter().all(|o| o[n..].iter().all(|&x| x == 0.0)));
                    }
                }
            }
        }
    }

    /// A seeded sweep of random RGBA8 textures and coordinates, scattered with specials
    /// mixed in (NaN, infinities, huge, negative, q of 0, 1 and negative) or clustered:
    /// every lane path against the one-sample reference, bit for bit.
    #[test]
    #[allow(clippy::needless_range_loop)]
    fn rgba8_lane_paths_agree_on_random_lookups() {
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let specials = [
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            0.0,
            -0.0,
            1.0,
            -1.0,
            4_194_304.0 / 256.0,
            1e30,
            -3e38,
            0.5 / 256.0,
            1.0 - f32::EPSILON,
        ];
        const N: usize = 128;
        for case in 0..96 {
            let (w, h) = (1u32 << (next() % 9), 1u32 << (next() % 7));
            let bytes: Vec<u8> = (0..w * h * 4).map(|_| next() as u8).collect();
            let tx = Texture::from_rgba8(
                w,
                h,
                &bytes,
                Format::Unsigned,
                Filter::Bilinear,
                Wrap::Repeat,
            )
            .unwrap();
            let mut coords = [[0.0f32; N]; 4];
            // Odd cases: footprints close together, as neighbouring fragments have them
            // (within a few texels of a centre, a row apart at most: the AVX-512 window
            // path, sometimes just too wide for it, sometimes across the wrap seam).
            let coherent = case % 2 == 1;
            let centre = [next() as u32 as f32 / u32::MAX as f32 * 2.0 - 0.5, 0.0];
            let centre = [centre[0], next() as u32 as f32 / u32::MAX as f32];
            let reach = [(1 + next() % 12) as f32 / w as f32, 1.5 / h as f32];
            for i in 0..N {
                for k in [0, 1, 3] {
                    let r = next();
                    let unit = (r >> 16) as u32 as f32 / u32::MAX as f32;
                    coords[k][i] = match r % 16 {
                        0 if !coherent => specials[(r >> 8) as usize % specials.len()],
                        _ if k == 3 && coherent => 1.0,
                        1..=4 if k == 3 => 1.0,
                        _ if coherent => centre[k] + (unit - 0.5) * reach[k],
                        _ => (unit - 0.25) * 6.0,
                    };
                }
            }
            let n = if case % 3 == 0 {
                N
            } else {
                next() as usize % N
            };
            for path in LanePath::available() {
                let mut out = [[0.0f32; N]; 4];
                tx.bilinear_lanes(path, coords.each_ref(), n, &mut out);
                assert_lanes_are_samples(&tx, coords.each_ref(), &[0.0; N], n, &out, &|i, c| {
                    format!("case {case} {w}x{h} {path:?} lane {i} {c:?}")
                });
            }
        }
    }

    /// Asserts that the first `n` lanes of `out` are, bit for bit, `tx.sample` of each
    /// lane's coordinates at its `lod`; `what(lane, coords)` names a failing lane.
    fn assert_lanes_are_samples<const N: usize>(
        tx: &Texture,
        coords: [&[f32; N]; 4],
        lod: &[f32; N],
        n: usize,
        out: &[[f32; N]; 4],
        what: &dyn Fn(usize, [f32; 4]) -> String,
    ) {
        for i in 0..n {
            let c = [coords[0][i], coords[1][i], coords[2][i], coords[3][i]];
            let want = tx.sample(c, lod[i]);
            for k in 0..4 {
                assert_eq!(out[k][i].to_bits(), want[k].to_bits(), "{}", what(i, c));
            }
        }
    }

    #[test]
    fn checker_alternates() {
        let c = Procedural::Checker {
            cells: 2,
            colors: [[0.0; 4], [1.0; 4]],
        }
        .texels(4, 4, Format::Unsigned)
        .unwrap();
        assert_eq!(c[0], [0.0; 4]);
        assert_eq!(c[2], [1.0; 4]);
        assert_eq!(c[2 * 4], [1.0; 4]);
        assert_eq!(c[2 * 4 + 2], [0.0; 4]);
    }
}
