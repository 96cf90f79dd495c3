//! Clipping, triangle setup, rasterisation, depth test and shading by tiles.
//!
//! # Conventions (OpenGL's)
//!
//! * Window coordinates have y up; pixel (x, y) has its centre at (x + 0.5, y + 0.5).
//! * Vertices are snapped to fixed point with [`SUBPIXEL_BITS`] fractional bits and edge
//!   functions are evaluated exactly in i64, so the coverage test is exact.
//! * Fill rule: a pixel centre exactly on an edge belongs to the triangle when the edge is
//!   a top or left edge (of the triangle wound counter-clockwise in y-up window space:
//!   an edge going down, or a horizontal edge going left). Two triangles sharing an edge
//!   therefore cover each pixel along it exactly once, whatever their winding.
//! * Attributes are interpolated perspective-correctly: `a = sum(l_i a_i / w_i) /
//!   sum(l_i / w_i)` with screen-space barycentrics `l_i`; window depth linearly in screen
//!   space. The depth test is `less` against a buffer cleared to 1.
//! * Triangles are clipped against the near and far planes and a guard band of
//!   [`GUARD_BAND`] times the view volume in x and y (so fixed point never overflows).
//!   Degenerate triangles (zero area after snapping, or non-finite vertices) are dropped.
//!
//! # Tiles
//!
//! The screen is cut into [`TILE`] x [`TILE`] tiles, each shaded independently (rayon) in
//! two passes: visibility (depth test in submission order, keeping the winning triangle
//! per pixel), then one [`FragmentBatch`] per material of the visible fragments, handed
//! to that material's engine. Every pixel is shaded at most once, and the result does not
//! depend on the thread count.
//!
//! The visibility pass finds, per row of a tile, the span of pixels a triangle covers by
//! exact integer division of its edge functions ([`Tri::row_span`]) and depth-tests only
//! those: no per-pixel coverage test, so fully covered and fully missed rows cost one
//! division per edge. Measured on fig2 at 2048x2048 (`perf record -e cpu-clock` of
//! `texshade bench`, share of the samples in the rasteriser's band closure): 31 % with the
//! per-pixel test and edge stepping, 19 % with spans (together with skipping the f32
//! colour copy when no f32 target is kept and i32 counters in the span interpolation).
//!
//! Whole frame, fig2 at 2048x2048, `texshade bench examples/scenes/peer-fig2.toml --size
//! 2048x2048 --frames 10 --json` against `LP_NUM_THREADS=2 python3
//! shared/peers/llvmpipe_fig2.py --json --frames 10`, interleaved, on the shared 2-core
//! machine at load ~3 (so both got about one core): before these changes (3d52dee)
//! 9.0-9.4 Mfragments/s, after 11.8-12.7, llvmpipe 30.6-34.5: 0.27x -> 0.37x (one thread
//! each: 9.6 -> 12.9 against 35.9, 0.27x -> 0.36x). Where the frame goes now (cpu-clock
//! samples): bilinear gathers 36 %, this closure 21 %, the VM 21 %, sampling pass 1 8 %.
//!
//! Levels of detail for mipmapped textures come from the analytic screen-space
//! derivatives of the perspective-correct interpolant at the pixel centre (exact for the
//! triangle's plane, no 2x2 quads or helper fragments needed).

use glam::Vec4;
use rayon::prelude::*;

use crate::batch::FragmentBatch;
use crate::engine::{ShadeEngine, ShadeError};
use crate::framebuffer::{quantise4, Framebuffer};
use crate::needs::{Layout, Needs};
use crate::vertex::ClipMesh;

pub const SUBPIXEL_BITS: u32 = 8;
const ONE: i64 = 1 << SUBPIXEL_BITS;
const HALF: i64 = ONE / 2;
pub const TILE: u32 = 32;
pub const GUARD_BAND: f32 = 64.0;

/// A material as the rasteriser sees it: its engine and what its shader reads.
pub struct RasterMaterial<'a> {
    pub engine: &'a dyn ShadeEngine,
    pub needs: &'a Needs,
    pub layout: &'a Layout,
    /// Number of texture ids of the program (size of the batch's `lod` table).
    pub textures: usize,
    /// For each mipmapped texture: (tex id, coordinate set, width, height).
    pub lod_textures: Vec<(usize, u32, u32, u32)>,
}

/// One object to draw: its vertex stage output and the index of its material.
pub struct Draw<'a> {
    pub mesh: &'a ClipMesh,
    pub material: usize,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Stats {
    pub triangles: usize,
    pub fragments: u64,
}

/// A triangle after clipping and setup, counter-clockwise in window space.
struct Tri {
    v: [[i64; 2]; 3],
    inv_w: [f32; 3],
    /// 3 x stride varyings, each multiplied by its vertex's 1/w.
    vary: Vec<f32>,
    /// Every vertex has the same 1/w (orthographic, or w = 1): attributes are affine in
    /// screen space and `planes` interpolate them directly, with no division.
    affine: bool,
    /// Per varying component, its screen-space plane: of the attribute when `affine`,
    /// of attribute / w otherwise.
    planes: Vec<Plane>,
    /// The plane of 1 / w (the perspective denominator).
    denom: Plane,
    /// The plane of window depth.
    zplane: Plane,
    /// Vertex 0 in pixels: the planes' origin.
    origin: [f64; 2],
    area: i64,
    /// 1 / area.
    inv_area: f64,
    /// Added to edge i before the `> 0` test: 1 for top-left edges (ties are inside).
    bias: [i64; 3],
    /// Pixel bounds, inclusive.
    bbox: [u32; 4],
    material: usize,
}

impl Tri {
    /// Edge i (opposite vertex i) at pixel centre (px, py).
    fn edges(&self, px: u32, py: u32) -> [i64; 3] {
        let p = [px as i64 * ONE + HALF, py as i64 * ONE + HALF];
        let e = |a: [i64; 2], b: [i64; 2]| {
            (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
        };
        [
            e(self.v[1], self.v[2]),
            e(self.v[2], self.v[0]),
            e(self.v[0], self.v[1]),
        ]
    }

    /// How each edge function changes from pixel (x, y) to (x + 1, y).
    fn edge_steps(&self) -> [i64; 3] {
        let step = |a: [i64; 2], b: [i64; 2]| -(b[1] - a[1]) * ONE;
        [
            step(self.v[1], self.v[2]),
            step(self.v[2], self.v[0]),
            step(self.v[0], self.v[1]),
        ]
    }

    /// The pixels `x0 + j`, `a <= j <= b <= last`, of a row that the triangle covers,
    /// given the edge functions `e` at `x0` and their steps per pixel: each edge passes
    /// (`e_i + bias_i + step_i j > 0`, the fill rule) on a half-line of `j`, found by
    /// exact integer division, so the span is exactly the pixels a per-pixel test would
    /// accept (measured: the per-pixel test and edge stepping were ~20 % of fig2's frame).
    #[inline]
    fn row_span(&self, e: [i64; 3], step: [i64; 3], last: u32) -> Option<(u32, u32)> {
        let (mut a, mut b) = (0i64, last as i64);
        for i in 0..3 {
            let (e, s) = (e[i] + self.bias[i], step[i]);
            match s.signum() {
                0 if e <= 0 => return None,
                0 => {}
                1 if e <= 0 => a = a.max(-e / s + 1),
                1 => {}
                _ if e <= 0 => return None,
                _ => b = b.min((e - 1) / -s),
            }
        }
        (a <= b).then_some((a as u32, b as u32))
    }

    fn barycentrics(&self, e: &[i64; 3]) -> [f32; 3] {
        // One reciprocal per triangle: the f64 product differs from the quotient by at
        // most an f64 ulp, far below the f32 rounding that follows.
        let r = self.inv_area;
        [
            (e[0] as f64 * r) as f32,
            (e[1] as f64 * r) as f32,
            (e[2] as f64 * r) as f32,
        ]
    }

    /// d(l_i)/dx and d(l_i)/dy, per pixel.
    fn barycentric_gradients(&self) -> ([f32; 3], [f32; 3]) {
        let a = self.area as f64;
        let edge = |i: usize, j: usize| (self.v[j][0] - self.v[i][0], self.v[j][1] - self.v[i][1]);
        let pairs = [(1, 2), (2, 0), (0, 1)];
        let mut dx = [0.0; 3];
        let mut dy = [0.0; 3];
        for (k, &(i, j)) in pairs.iter().enumerate() {
            let (ex, ey) = edge(i, j);
            dx[k] = (-(ey as f64) * ONE as f64 / a) as f32;
            dy[k] = (ex as f64 * ONE as f64 / a) as f32;
        }
        (dx, dy)
    }
}

/// `a(x, y) = a0 + dx (x - x0) + dy (y - y0)` in pixels, through vertex 0 at `(x0, y0)`:
/// equal values at the three vertices give exactly that value everywhere.
#[derive(Clone, Copy, Debug, Default)]
struct Plane {
    a0: f64,
    dx: f64,
    dy: f64,
}

/// Screen-space gradients of the barycentrics of vertices 1 and 2 (pixel units).
#[derive(Clone, Copy, Debug)]
struct Gradients {
    origin: [f64; 2],
    l1: [f64; 2],
    l2: [f64; 2],
}

impl Gradients {
    fn new(v: &[[i64; 2]; 3], area: i64) -> Gradients {
        let px = |p: [i64; 2]| [p[0] as f64 / ONE as f64, p[1] as f64 / ONE as f64];
        let (p0, p1, p2) = (px(v[0]), px(v[1]), px(v[2]));
        let a = area as f64 / (ONE as f64 * ONE as f64);
        // l1 is the edge function of (v2, v0), l2 that of (v0, v1), over the area.
        let grad = |a_: [f64; 2], b: [f64; 2]| [-(b[1] - a_[1]) / a, (b[0] - a_[0]) / a];
        Gradients {
            origin: p0,
            l1: grad(p2, p0),
            l2: grad(p0, p1),
        }
    }

    fn plane(&self, a: [f32; 3]) -> Plane {
        let (d1, d2) = ((a[1] - a[0]) as f64, (a[2] - a[0]) as f64);
        Plane {
            a0: a[0] as f64,
            dx: d1 * self.l1[0] + d2 * self.l2[0],
            dy: d1 * self.l1[1] + d2 * self.l2[1],
        }
    }
}

impl Plane {
    /// The value at pixel centre `(x + 0.5, y + 0.5)` and the step to the next pixel.
    #[inline]
    fn at(&self, origin: [f64; 2], x: u32, y: u32) -> (f32, f32) {
        let v = self.a0
            + self.dx * (x as f64 + 0.5 - origin[0])
            + self.dy * (y as f64 + 0.5 - origin[1]);
        (v as f32, self.dx as f32)
    }

    fn is_constant(&self) -> bool {
        self.dx == 0.0 && self.dy == 0.0
    }
}

/// A vertex being clipped: clip position and its varyings.
#[derive(Clone)]
struct ClipVertex {
    pos: Vec4,
    vary: Vec<f32>,
}

const PLANES: [Vec4; 7] = [
    Vec4::new(0.0, 0.0, 1.0, 1.0),  // near: z + w >= 0
    Vec4::new(0.0, 0.0, -1.0, 1.0), // far: w - z >= 0
    Vec4::new(-1.0, 0.0, 0.0, GUARD_BAND),
    Vec4::new(1.0, 0.0, 0.0, GUARD_BAND),
    Vec4::new(0.0, -1.0, 0.0, GUARD_BAND),
    Vec4::new(0.0, 1.0, 0.0, GUARD_BAND),
    Vec4::new(0.0, 0.0, 0.0, 1.0), // w > 0 (checked against a small epsilon)
];
const W_EPSILON: f32 = 1e-6;

fn distance(plane: usize, p: Vec4) -> f32 {
    let d = PLANES[plane].dot(p);
    if plane == 6 {
        d - W_EPSILON
    } else {
        d
    }
}

/// Sutherland-Hodgman against every plane; the polygon is returned as a fan.
fn clip_polygon(mut poly: Vec<ClipVertex>) -> Vec<ClipVertex> {
    for plane in 0..PLANES.len() {
        if poly.iter().all(|v| distance(plane, v.pos) >= 0.0) {
            continue;
        }
        let mut out = Vec::with_capacity(poly.len() + 2);
        for i in 0..poly.len() {
            let a = &poly[i];
            let b = &poly[(i + 1) % poly.len()];
            let (da, db) = (distance(plane, a.pos), distance(plane, b.pos));
            if da >= 0.0 {
                out.push(a.clone());
            }
            if (da >= 0.0) != (db >= 0.0) {
                let t = da / (da - db);
                out.push(ClipVertex {
                    pos: a.pos + (b.pos - a.pos) * t,
                    vary: a
                        .vary
                        .iter()
                        .zip(&b.vary)
                        .map(|(x, y)| x + (y - x) * t)
                        .collect(),
                });
            }
        }
        poly = out;
        if poly.len() < 3 {
            return Vec::new();
        }
    }
    poly
}

/// Snap, orient and bound one triangle; `None` when it covers no area or is not finite.
fn setup(vs: [&ClipVertex; 3], width: u32, height: u32, material: usize) -> Option<Tri> {
    let mut v = [[0i64; 2]; 3];
    let mut z = [0.0; 3];
    let mut inv_w = [0.0; 3];
    for (i, cv) in vs.iter().enumerate() {
        let p = cv.pos;
        if !p.is_finite() || p.w <= 0.0 {
            return None;
        }
        let iw = 1.0 / p.w;
        let x = (p.x * iw + 1.0) * 0.5 * width as f32;
        let y = (p.y * iw + 1.0) * 0.5 * height as f32;
        v[i] = [
            (x * ONE as f32).round() as i64,
            (y * ONE as f32).round() as i64,
        ];
        z[i] = ((p.z * iw + 1.0) * 0.5).clamp(0.0, 1.0);
        inv_w[i] = iw;
    }
    let mut order = [0usize, 1, 2];
    let area =
        (v[1][0] - v[0][0]) * (v[2][1] - v[0][1]) - (v[1][1] - v[0][1]) * (v[2][0] - v[0][0]);
    if area == 0 {
        return None;
    }
    if area < 0 {
        order = [0, 2, 1];
    }
    let v = order.map(|i| v[i]);
    let mut vary = Vec::new();
    for &i in &order {
        vary.extend(vs[i].vary.iter().map(|a| a * inv_w[i]));
    }
    let z = order.map(|i| z[i]);
    let inv_w = order.map(|i| inv_w[i]);
    let g = Gradients::new(&v, area.abs());
    let affine = inv_w[0] == inv_w[1] && inv_w[1] == inv_w[2];
    let stride = vs[0].vary.len();
    let planes = (0..stride)
        .map(|k| {
            let a = if affine {
                order.map(|i| vs[i].vary.get(k).copied().unwrap_or(0.0))
            } else {
                [0, 1, 2].map(|i| vary.get(i * stride + k).copied().unwrap_or(0.0))
            };
            g.plane(a)
        })
        .collect();
    let denom = g.plane(inv_w);
    let zplane = g.plane(z);
    let top_left = |a: [i64; 2], b: [i64; 2]| {
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        dy < 0 || (dy == 0 && dx < 0)
    };
    let bias = [
        top_left(v[1], v[2]) as i64,
        top_left(v[2], v[0]) as i64,
        top_left(v[0], v[1]) as i64,
    ];
    let min = |k: usize| v.iter().map(|p| p[k]).min().unwrap_or(0);
    let max = |k: usize| v.iter().map(|p| p[k]).max().unwrap_or(0);
    // Pixel centres c*ONE + HALF within [min, max].
    let lo = |m: i64| (m - HALF).div_euclid(ONE) + i64::from((m - HALF).rem_euclid(ONE) != 0);
    let hi = |m: i64| (m - HALF).div_euclid(ONE);
    let (x0, y0) = (lo(min(0)).max(0), lo(min(1)).max(0));
    let (x1, y1) = (
        hi(max(0)).min(width as i64 - 1),
        hi(max(1)).min(height as i64 - 1),
    );
    if x0 > x1 || y0 > y1 {
        return None;
    }
    Some(Tri {
        v,
        inv_w,
        vary,
        affine,
        planes,
        denom,
        zplane,
        origin: g.origin,
        area: area.abs(),
        inv_area: 1.0 / area.abs() as f64,
        bias,
        bbox: [x0 as u32, y0 as u32, x1 as u32, y1 as u32],
        material,
    })
}

fn setup_all(draws: &[Draw], materials: &[RasterMaterial], width: u32, height: u32) -> Vec<Tri> {
    let mut tris = Vec::new();
    for d in draws {
        let stride = materials.get(d.material).map_or(0, |m| m.layout.stride);
        let m = d.mesh;
        if m.varyings.len() != m.clip.len() * stride {
            continue;
        }
        let vertex = |i: u32| ClipVertex {
            pos: m.clip[i as usize],
            vary: m.varyings[i as usize * stride..(i as usize + 1) * stride].to_vec(),
        };
        for t in &m.triangles {
            if t.iter().any(|&i| i as usize >= m.clip.len()) {
                continue;
            }
            let poly = clip_polygon(t.map(vertex).to_vec());
            for k in 1..poly.len().saturating_sub(1) {
                if let Some(tri) = setup(
                    [&poly[0], &poly[k], &poly[k + 1]],
                    width,
                    height,
                    d.material,
                ) {
                    tris.push(tri);
                }
            }
        }
    }
    tris
}

struct TileRect {
    x0: u32,
    y0: u32,
    w: u32,
    h: u32,
}

/// Rasterise and shade `draws` into a `width` x `height` framebuffer cleared to `clear`.
pub fn draw(
    width: u32,
    height: u32,
    clear: [f32; 4],
    keep_f32: bool,
    draws: &[Draw],
    materials: &[RasterMaterial],
) -> Result<(Framebuffer, Stats), ShadeError> {
    draw_observed(width, height, clear, keep_f32, draws, materials, &|_| {})
}

/// The number of tiles of a `width` x `height` target (what [`draw_observed`] counts).
pub fn tile_count(width: u32, height: u32) -> u64 {
    width.div_ceil(TILE) as u64 * height.div_ceil(TILE) as u64
}

/// [`draw`], calling `tiles_done(k)` from the rendering threads as each band of `k`
/// tiles is finished (a progress report; the calls add up to [`tile_count`]). It does not
/// change what is drawn.
pub fn draw_observed(
    width: u32,
    height: u32,
    clear: [f32; 4],
    keep_f32: bool,
    draws: &[Draw],
    materials: &[RasterMaterial],
    tiles_done: &(dyn Fn(u64) + Sync),
) -> Result<(Framebuffer, Stats), ShadeError> {
    let tris = setup_all(draws, materials, width, height);
    let tiles_x = width.div_ceil(TILE);
    let tiles_y = height.div_ceil(TILE);
    let mut bins: Vec<Vec<u32>> = vec![Vec::new(); (tiles_x * tiles_y) as usize];
    for (i, t) in tris.iter().enumerate() {
        for ty in t.bbox[1] / TILE..=t.bbox[3] / TILE {
            for tx in t.bbox[0] / TILE..=t.bbox[2] / TILE {
                bins[(ty * tiles_x + tx) as usize].push(i as u32);
            }
        }
    }
    let mut fb = Framebuffer::new(width, height, clear, keep_f32);
    // Bands of one tile row each, in parallel: every band shades its tiles left to right
    // and writes their pixels straight into its rows of the framebuffer.
    let band_len = (TILE * width) as usize;
    let band = |ty: usize, rgba8: &mut [[u8; 4]], mut rgba32f: Option<&mut [[f32; 4]]>| {
        let mut scratch = TileScratch::new(materials, keep_f32);
        let mut fragments = 0;
        for tx in 0..tiles_x {
            let rect = TileRect {
                x0: tx * TILE,
                y0: ty as u32 * TILE,
                w: TILE.min(width - tx * TILE),
                h: TILE.min(height - ty as u32 * TILE),
            };
            let bin = &bins[ty * tiles_x as usize + tx as usize];
            if bin.is_empty() {
                continue;
            }
            fragments += shade_tile(&rect, bin, &tris, materials, &mut scratch)?;
            let tw = rect.w as usize;
            let rows = scratch
                .covered
                .chunks_exact(tw)
                .zip(scratch.colors8.chunks_exact(tw));
            for (r, (cov, row8)) in rows.enumerate() {
                let at = r * width as usize + rect.x0 as usize;
                let Some(dst) = rgba8.get_mut(at..at + tw) else {
                    continue;
                };
                if cov.iter().all(|&c| c) {
                    dst.copy_from_slice(row8);
                } else {
                    for ((p, c), &on) in dst.iter_mut().zip(row8).zip(cov) {
                        if on {
                            *p = *c;
                        }
                    }
                }
                let row = scratch.colors.get(r * tw..(r + 1) * tw);
                let dst = rgba32f.as_mut().and_then(|f| f.get_mut(at..at + tw));
                if let (Some(dst), Some(row)) = (dst, row) {
                    for ((p, c), &on) in dst.iter_mut().zip(row).zip(cov) {
                        if on {
                            *p = *c;
                        }
                    }
                }
            }
        }
        tiles_done(tiles_x as u64);
        Ok::<u64, ShadeError>(fragments)
    };
    let Framebuffer { rgba8, rgba32f, .. } = &mut fb;
    let bands8 = rgba8.par_chunks_mut(band_len).enumerate();
    let done: Vec<Result<u64, ShadeError>> = match rgba32f {
        Some(f) => bands8
            .zip(f.par_chunks_mut(band_len))
            .map(|((ty, b8), b32)| band(ty, b8, Some(b32)))
            .collect(),
        None => bands8.map(|(ty, b8)| band(ty, b8, None)).collect(),
    };
    let mut stats = Stats {
        triangles: tris.len(),
        fragments: 0,
    };
    for d in done {
        stats.fragments += d?;
    }
    Ok((fb, stats))
}

/// A band's working memory, reused from tile to tile.
struct TileScratch {
    depth: Vec<f32>,
    owner: Vec<u32>,
    /// Whether each pixel of the last tile was shaded, its colour and its RGBA8 value.
    covered: Vec<bool>,
    colors: Vec<[f32; 4]>,
    colors8: Vec<[u8; 4]>,
    /// One batch per material.
    batches: Vec<FragmentBatch>,
    out: Vec<[f32; 4]>,
    out8: Vec<[u8; 4]>,
    where_: Vec<usize>,
    /// Per-span scratch: 1 / (perspective denominator) per pixel.
    inv_d: Vec<f32>,
    /// Whether `colors` is kept (an f32 target): otherwise only `colors8` is written.
    keep_f32: bool,
}

impl TileScratch {
    fn new(materials: &[RasterMaterial], keep_f32: bool) -> TileScratch {
        let n = (TILE * TILE) as usize;
        TileScratch {
            depth: Vec::with_capacity(n),
            owner: Vec::with_capacity(n),
            covered: Vec::with_capacity(n),
            colors: Vec::with_capacity(n),
            colors8: Vec::with_capacity(n),
            batches: materials
                .iter()
                .map(|m| FragmentBatch::with_needs(m.needs, m.textures, n))
                .collect(),
            out: Vec::with_capacity(n),
            out8: Vec::with_capacity(n),
            where_: Vec::with_capacity(n),
            inv_d: Vec::with_capacity(TILE as usize),
            keep_f32,
        }
    }
}

/// Depth-test and shade one tile into `scratch.colors`; returns the fragments shaded.
fn shade_tile(
    rect: &TileRect,
    bin: &[u32],
    tris: &[Tri],
    materials: &[RasterMaterial],
    scratch: &mut TileScratch,
) -> Result<u64, ShadeError> {
    let n = (rect.w * rect.h) as usize;
    let TileScratch {
        depth,
        owner,
        covered,
        colors,
        colors8,
        batches,
        out,
        out8,
        where_,
        inv_d,
        keep_f32,
    } = scratch;
    depth.clear();
    depth.resize(n, 1.0);
    owner.clear();
    owner.resize(n, u32::MAX);
    covered.clear();
    covered.resize(n, false);
    if *keep_f32 {
        colors.clear();
        colors.resize(n, [0.0; 4]);
    }
    colors8.clear();
    colors8.resize(n, [0; 4]);
    for &ti in bin {
        let t = &tris[ti as usize];
        let (x0, x1) = (t.bbox[0].max(rect.x0), t.bbox[2].min(rect.x0 + rect.w - 1));
        if x0 > x1 {
            continue;
        }
        let step = t.edge_steps();
        for y in t.bbox[1].max(rect.y0)..=t.bbox[3].min(rect.y0 + rect.h - 1) {
            let Some((a, b)) = t.row_span(t.edges(x0, y), step, x1 - x0) else {
                continue;
            };
            let (z0, dz) = t.zplane.at(t.origin, x0, y);
            let row = ((y - rect.y0) * rect.w + (x0 - rect.x0)) as usize;
            let (depth, owner) = (&mut depth[row..], &mut owner[row..]);
            for j in a..=b {
                let z = (z0 + dz * j as f32).clamp(0.0, 1.0);
                let k = j as usize;
                if z < depth[k] {
                    depth[k] = z;
                    owner[k] = ti;
                }
            }
        }
    }
    let mut fragments = 0u64;
    for (mi, (mat, batch)) in materials.iter().zip(batches.iter_mut()).enumerate() {
        batch.clear();
        where_.clear();
        let mut k = 0;
        while k < n {
            let o = owner[k];
            if o == u32::MAX || tris[o as usize].material != mi {
                k += 1;
                continue;
            }
            // A span: consecutive pixels of one row with the same triangle.
            let row_end = (k / rect.w as usize + 1) * rect.w as usize;
            let start = k;
            while k < row_end && owner[k] == o {
                k += 1;
            }
            let (x, y) = (
                rect.x0 + (start % rect.w as usize) as u32,
                rect.y0 + (start / rect.w as usize) as u32,
            );
            push_span(batch, &tris[o as usize], mat, x, y, k - start, inv_d);
            where_.extend(start..k);
        }
        if batch.len == 0 {
            continue;
        }
        out.clear();
        out.resize(batch.len, [0.0f32; 4]);
        mat.engine.shade(batch, out)?;
        fragments += batch.len as u64;
        out8.clear();
        out8.extend(out.iter().map(|&c| quantise4(c)));
        for (&k, c8) in where_.iter().zip(out8.iter()) {
            covered[k] = true;
            colors8[k] = *c8;
        }
        if *keep_f32 {
            for (&k, c) in where_.iter().zip(out.iter()) {
                colors[k] = *c;
            }
        }
    }
    Ok(fragments)
}

/// `len` values `b + s * j` appended to `col`.
#[inline]
fn extend_linear(col: &mut Vec<f32>, (b, s): (f32, f32), len: usize) {
    // An i32 counter: its conversion to f32 is one instruction (a usize's is not), and
    // the values are the same (a span is at most a tile wide).
    col.extend((0..len as i32).map(|j| b + s * j as f32));
}

/// Append the pixels `(x + j, y)`, `j < len`, of `t` as batch rows, one attribute column
/// at a time, each from its screen-space plane (affine triangles) or as the quotient of
/// two planes (perspective-correct).
fn push_span(
    batch: &mut FragmentBatch,
    t: &Tri,
    mat: &RasterMaterial,
    x: u32,
    y: u32,
    len: usize,
    inv_d: &mut Vec<f32>,
) {
    if !t.affine {
        let (b, s) = t.denom.at(t.origin, x, y);
        inv_d.clear();
        inv_d.extend((0..len).map(|j| {
            let d = b + s * j as f32;
            if d.is_finite() && d != 0.0 {
                1.0 / d
            } else {
                0.0
            }
        }));
    }
    batch.x.extend(x..x + len as u32);
    batch.y.extend(std::iter::repeat_n(y, len));
    extend_linear(&mut batch.depth, t.zplane.at(t.origin, x, y), len);
    let put = |cols: &mut Option<[Vec<f32>; 4]>, off: usize, skip_r: bool| {
        let Some(c) = cols.as_mut() else {
            return;
        };
        for (k, col) in c.iter_mut().enumerate() {
            if skip_r && k == 2 {
                continue;
            }
            let Some(p) = t.planes.get(off + k) else {
                col.extend(std::iter::repeat_n(0.0, len));
                continue;
            };
            let (b, s) = p.at(t.origin, x, y);
            if t.affine {
                if p.is_constant() {
                    col.extend(std::iter::repeat_n(b, len));
                } else {
                    extend_linear(col, (b, s), len);
                }
            } else {
                col.extend(
                    inv_d
                        .iter()
                        .enumerate()
                        .map(|(j, &id)| (b + s * j as f32) * id),
                );
            }
        }
    };
    for &(set, off) in &mat.layout.coords {
        let skip_r = mat.needs.r_unread.contains(&set);
        if let Some(cols) = batch.coords.get_mut(set as usize) {
            put(cols, off, skip_r);
        }
    }
    for &(light, off) in &mat.layout.lights {
        if let Some(cols) = batch.lights.get_mut(light as usize) {
            put(cols, off, false);
        }
    }
    if let Some(off) = mat.layout.color {
        put(&mut batch.color, off, false);
    }
    if !mat.lod_textures.is_empty() {
        let mut e = t.edges(x, y);
        let step = t.edge_steps();
        for _ in 0..len {
            let l = t.barycentrics(&e);
            let d = l[0] * t.inv_w[0] + l[1] * t.inv_w[1] + l[2] * t.inv_w[2];
            let id = if d.is_finite() && d != 0.0 {
                1.0 / d
            } else {
                0.0
            };
            push_lods(batch, t, mat, &l, id);
            for i in 0..3 {
                e[i] += step[i];
            }
        }
    }
    batch.len += len;
}

/// The level of detail of every mipmapped texture at one pixel (barycentrics `l`).
fn push_lods(batch: &mut FragmentBatch, t: &Tri, mat: &RasterMaterial, l: &[f32; 3], inv_d: f32) {
    let stride = mat.layout.stride;
    let at = |off: usize| {
        let n = l[0] * t.vary[off] + l[1] * t.vary[stride + off] + l[2] * t.vary[2 * stride + off];
        n * inv_d
    };
    let (dlx, dly) = t.barycentric_gradients();
    let dd = |g: &[f32; 3]| g[0] * t.inv_w[0] + g[1] * t.inv_w[1] + g[2] * t.inv_w[2];
    let (ddx, ddy) = (dd(&dlx), dd(&dly));
    for &(tex, set, w, h) in &mat.lod_textures {
        let Some(off) = mat.layout.coord_offset(set) else {
            continue;
        };
        // da/dx = (dN/dx - a dD/dx) / D for the perspective-correct a = N / D.
        let grad = |c: usize, g: &[f32; 3], dg: f32| {
            let o = off + c;
            let dn = g[0] * t.vary[o] + g[1] * t.vary[stride + o] + g[2] * t.vary[2 * stride + o];
            (dn - at(o) * dg) * inv_d
        };
        let rho_x = (grad(0, &dlx, ddx) * w as f32).hypot(grad(1, &dlx, ddx) * h as f32);
        let rho_y = (grad(0, &dly, ddy) * w as f32).hypot(grad(1, &dly, ddy) * h as f32);
        let lod = rho_x.max(rho_y).log2();
        if let Some(Some(col)) = batch.lod.get_mut(tex) {
            col.push(if lod.is_nan() { 0.0 } else { lod });
        }
    }
}

/// Polygon offset of a depth-only pass: each triangle's depth is pushed away from the
/// viewer by `constant + slope * max(|dz/dx|, |dz/dy|)` (window depth units, derivatives
/// per pixel), OpenGL's `glPolygonOffset` with the constant in depth units.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct DepthOffset {
    pub constant: f32,
    pub slope: f32,
}

/// A depth-only pass (shadow maps, [`crate::shadow`]): rasterise `meshes` (clip positions
/// and triangles; no attributes, no shading) into a `width` x `height` map of window
/// depth, row 0 = window y 0, cleared to `+inf` (nothing there). Same clipping, snapping,
/// fill rule and depth plane as [`draw`]; the depth test keeps the smallest offset depth.
/// Bands of [`TILE`] rows run in parallel; the result does not depend on the thread count
/// (each texel is the minimum over the triangles covering it).
pub fn depth_map(
    width: u32,
    height: u32,
    meshes: &[(&[Vec4], &[[u32; 3]])],
    offset: DepthOffset,
) -> Vec<f32> {
    let mut tris: Vec<(Tri, f32)> = Vec::new();
    for &(clip, triangles) in meshes {
        let vertex = |i: u32| ClipVertex {
            pos: clip[i as usize],
            vary: Vec::new(),
        };
        for t in triangles {
            if t.iter().any(|&i| i as usize >= clip.len()) {
                continue;
            }
            let poly = clip_polygon(t.map(vertex).to_vec());
            for k in 1..poly.len().saturating_sub(1) {
                if let Some(tri) = setup([&poly[0], &poly[k], &poly[k + 1]], width, height, 0) {
                    let slope = tri.zplane.dx.abs().max(tri.zplane.dy.abs()) as f32;
                    let o = offset.constant + offset.slope * slope;
                    tris.push((tri, if o.is_finite() { o } else { 0.0 }));
                }
            }
        }
    }
    let mut map = vec![f32::INFINITY; width as usize * height as usize];
    let band_len = (TILE * width) as usize;
    map.par_chunks_mut(band_len)
        .enumerate()
        .for_each(|(band, rows)| {
            let (y_lo, y_hi) = (band as u32 * TILE, (band as u32 + 1) * TILE - 1);
            for (t, o) in &tris {
                let (y0, y1) = (t.bbox[1].max(y_lo), t.bbox[3].min(y_hi));
                let (x0, x1) = (t.bbox[0], t.bbox[2]);
                let step = t.edge_steps();
                for y in y0..=y1 {
                    let Some((a, b)) = t.row_span(t.edges(x0, y), step, x1 - x0) else {
                        continue;
                    };
                    let (z0, dz) = t.zplane.at(t.origin, x0, y);
                    let row = ((y - y_lo) * width + x0) as usize;
                    for j in a..=b {
                        let z = (z0 + dz * j as f32).clamp(0.0, 1.0) + o;
                        if let Some(d) = rows.get_mut(row + j as usize) {
                            if z < *d {
                                *d = z;
                            }
                        }
                    }
                }
            }
        });
    map
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Ones;
    impl ShadeEngine for Ones {
        fn shade(&self, b: &FragmentBatch, out: &mut [[f32; 4]]) -> Result<(), ShadeError> {
            for (i, o) in out.iter_mut().enumerate() {
                *o = b.coord(0, i);
            }
            Ok(())
        }
    }

    fn material<'a>(
        engine: &'a dyn ShadeEngine,
        needs: &'a Needs,
        layout: &'a Layout,
    ) -> RasterMaterial<'a> {
        RasterMaterial {
            engine,
            needs,
            layout,
            textures: 0,
            lod_textures: vec![],
        }
    }

    /// Screen-space triangles given in pixels (w = 1), varyings (1, 0, 0, 1).
    fn mesh_px(width: u32, height: u32, pts: &[[f32; 2]], tris: Vec<[u32; 3]>) -> ClipMesh {
        ClipMesh {
            clip: pts
                .iter()
                .map(|p| {
                    Vec4::new(
                        p[0] / width as f32 * 2.0 - 1.0,
                        p[1] / height as f32 * 2.0 - 1.0,
                        0.0,
                        1.0,
                    )
                })
                .collect(),
            varyings: pts.iter().flat_map(|_| [1.0, 0.0, 0.0, 1.0]).collect(),
            triangles: tris,
        }
    }

    fn needs0() -> (Needs, Layout) {
        let needs = Needs {
            coord_sets: vec![0],
            ..Needs::default()
        };
        let layout = needs.layout();
        (needs, layout)
    }

    /// Count how many of the given meshes cover each pixel (one draw each, no depth win:
    /// each mesh drawn alone into its own framebuffer).
    fn coverage(width: u32, height: u32, meshes: &[ClipMesh]) -> Vec<u32> {
        let (needs, layout) = needs0();
        let mut count = vec![0u32; (width * height) as usize];
        for m in meshes {
            let draws = [Draw {
                mesh: m,
                material: 0,
            }];
            let (fb, _) = draw(
                width,
                height,
                [0.0; 4],
                false,
                &draws,
                &[material(&Ones, &needs, &layout)],
            )
            .unwrap();
            for (c, p) in count.iter_mut().zip(&fb.rgba8) {
                *c += (p[0] == 255) as u32;
            }
        }
        count
    }

    #[test]
    fn shared_edges_are_watertight() {
        // A fan of triangles around a centre placed exactly on pixel centres and edges.
        let (w, h) = (16, 16);
        let centre = [8.5, 8.0];
        let ring: Vec<[f32; 2]> = (0..12)
            .map(|k| {
                let a = k as f32 / 12.0 * std::f32::consts::TAU;
                [8.0 + 9.0 * a.cos(), 8.0 + 9.0 * a.sin()]
            })
            .collect();
        let mut meshes = Vec::new();
        for k in 0..12 {
            let tri = [centre, ring[k], ring[(k + 1) % 12]];
            // Alternate the winding: the fill rule must not depend on it.
            let t = if k % 2 == 0 { [0, 1, 2] } else { [0, 2, 1] };
            meshes.push(mesh_px(w, h, &tri, vec![t]));
        }
        let count = coverage(w, h, &meshes);
        assert!(count.iter().all(|&c| c <= 1), "{count:?}");
        // Every pixel inside the inscribed circle of the 12-gon (radius 8.69) exactly once.
        for y in 0..h {
            for x in 0..w {
                let (dx, dy) = (x as f32 + 0.5 - 8.0, y as f32 + 0.5 - 8.0);
                if dx.hypot(dy) < 8.6 {
                    assert_eq!(count[(y * w + x) as usize], 1, "pixel ({x}, {y})");
                }
            }
        }
        // Two triangles splitting a square along its diagonal through pixel centres.
        let sq = [[2.5, 2.5], [10.5, 2.5], [10.5, 10.5], [2.5, 10.5]];
        let a = mesh_px(w, h, &sq, vec![[0, 1, 2]]);
        let b = mesh_px(w, h, &sq, vec![[0, 2, 3]]);
        let count = coverage(w, h, &[a, b]);
        assert!(count.iter().all(|&c| c <= 1));
        // Top-left rule on the square's boundary through pixel centres: the left edge
        // (x = 2.5) and the top edge (y = 10.5) are in, the right and bottom are out.
        let covered: u32 = count.iter().sum();
        assert_eq!(covered, 8 * 8);
        assert_eq!(count[(10 * w + 2) as usize], 1);
        assert_eq!(count[(2 * w + 2) as usize], 0);
        assert_eq!(count[(10 * w + 10) as usize], 0);
    }

    #[test]
    fn perspective_correct_interpolation_matches_hand_computation() {
        // Vertices with w = 1, 2, 4 and attribute 0, 1, 2 at pixel centres of a 4x4 target.
        // Pixel (1, 1): screen barycentrics l = (0.5, 0.25, 0.25) by construction below.
        let (width, height) = (4u32, 4u32);
        let screen = [[0.5f32, 0.5], [4.5, 0.5], [0.5, 4.5]];
        let ws = [1.0f32, 2.0, 4.0];
        let clip: Vec<Vec4> = screen
            .iter()
            .zip(ws)
            .map(|(p, w)| {
                Vec4::new(
                    (p[0] / width as f32 * 2.0 - 1.0) * w,
                    (p[1] / height as f32 * 2.0 - 1.0) * w,
                    0.0,
                    w,
                )
            })
            .collect();
        let mesh = ClipMesh {
            clip,
            varyings: vec![0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0],
            triangles: vec![[0, 1, 2]],
        };
        let (needs, layout) = needs0();
        struct Capture;
        impl ShadeEngine for Capture {
            fn shade(&self, b: &FragmentBatch, out: &mut [[f32; 4]]) -> Result<(), ShadeError> {
                for (i, o) in out.iter_mut().enumerate() {
                    *o = [b.coord(0, i)[0] / 2.0, 0.0, 0.0, 1.0];
                }
                Ok(())
            }
        }
        let (fb, _) = draw(
            width,
            height,
            [0.0; 4],
            true,
            &[Draw {
                mesh: &mesh,
                material: 0,
            }],
            &[material(&Capture, &needs, &layout)],
        )
        .unwrap();
        // Pixel (1, 1), centre (1.5, 1.5): l = (1/2, 1/4, 1/4), so
        // a = (1/4 * 1/2 + 1/4 * 2/4) / (1/2 + 1/4 / 2 + 1/4 / 4) = 0.25 / 0.6875 = 4/11.
        let f = fb.rgba32f.as_ref().unwrap();
        let got = f[4 + 1][0] * 2.0;
        assert!((got - 4.0 / 11.0).abs() < 1e-6, "{got}");
        // Pixel (0, 1), centre (0.5, 1.5) on the (left, so included) edge: l = (3/4, 0, 1/4),
        // a = (1/4 * 2/4) / (3/4 + 1/4 / 4) = 2/13. Screen-linear would give 1/2.
        let got = f[4][0] * 2.0;
        assert!((got - 2.0 / 13.0).abs() < 1e-6, "{got}");
    }

    #[test]
    fn row_spans_are_the_pixels_the_edge_test_accepts() {
        // Pseudo-random triangles (snapped coordinates, both windings, edges through
        // pixel centres): the span of every row is exactly the per-pixel fill-rule test.
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = |m: i64| {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 33) as i64).rem_euclid(m)
        };
        let mut tested = 0;
        for _ in 0..400 {
            let grid = if next(2) == 0 { HALF } else { 1 };
            let p = |next: &mut dyn FnMut(i64) -> i64| ClipVertex {
                pos: Vec4::new(
                    (next(24 * ONE / grid) * grid) as f32 / (ONE as f32 * 8.0) - 1.5,
                    (next(24 * ONE / grid) * grid) as f32 / (ONE as f32 * 8.0) - 1.5,
                    0.0,
                    1.0,
                ),
                vary: vec![],
            };
            let vs = [p(&mut next), p(&mut next), p(&mut next)];
            let Some(t) = setup([&vs[0], &vs[1], &vs[2]], 16, 16, 0) else {
                continue;
            };
            let step = t.edge_steps();
            let (x0, x1) = (t.bbox[0], t.bbox[2]);
            for y in t.bbox[1]..=t.bbox[3] {
                let span = t.row_span(t.edges(x0, y), step, x1 - x0);
                for x in x0..=x1 {
                    let e = t.edges(x, y);
                    let inside = (0..3).all(|i| e[i] + t.bias[i] > 0);
                    let j = x - x0;
                    let in_span = span.is_some_and(|(a, b)| a <= j && j <= b);
                    assert_eq!(inside, in_span, "pixel ({x}, {y}) of {:?}", t.v);
                    tested += 1;
                }
            }
        }
        assert!(tested > 1000);
    }

    #[test]
    fn degenerate_and_non_finite_triangles_draw_nothing() {
        let (w, h) = (8, 8);
        let line = mesh_px(w, h, &[[1.0, 1.0], [5.0, 5.0], [3.0, 3.0]], vec![[0, 1, 2]]);
        let mut nan = mesh_px(w, h, &[[1.0, 1.0], [5.0, 1.0], [3.0, 6.0]], vec![[0, 1, 2]]);
        nan.clip[1].x = f32::NAN;
        let mut behind = mesh_px(w, h, &[[1.0, 1.0], [5.0, 1.0], [3.0, 6.0]], vec![[0, 1, 2]]);
        for c in &mut behind.clip {
            *c = -*c; // w < 0: entirely behind the eye
        }
        let count = coverage(w, h, &[line, nan, behind]);
        assert!(count.iter().all(|&c| c == 0));
    }

    #[test]
    fn progress_reports_add_up_to_the_tiles() {
        use std::sync::atomic::{AtomicU64, Ordering};
        let (w, h) = (100, 70);
        let m = mesh_px(
            w,
            h,
            &[[1.0, 1.0], [90.0, 5.0], [30.0, 60.0]],
            vec![[0, 1, 2]],
        );
        let (needs, layout) = needs0();
        let done = AtomicU64::new(0);
        let draws = [Draw {
            mesh: &m,
            material: 0,
        }];
        let mats = [material(&Ones, &needs, &layout)];
        let (fb, _) = draw_observed(w, h, [0.0; 4], false, &draws, &mats, &|k| {
            done.fetch_add(k, Ordering::Relaxed);
        })
        .unwrap();
        assert_eq!(done.into_inner(), tile_count(w, h));
        assert_eq!(tile_count(w, h), 4 * 3);
        let (plain, _) = draw(w, h, [0.0; 4], false, &draws, &mats).unwrap();
        assert_eq!(fb.rgba8, plain.rgba8);
    }

    #[test]
    fn depth_test_keeps_the_nearest() {
        let (w, h) = (4, 4);
        let full = [[-1.0f32, -1.0], [3.0, -1.0], [-1.0, 3.0]];
        let mk = |z: f32, v: f32| ClipMesh {
            clip: full.iter().map(|p| Vec4::new(p[0], p[1], z, 1.0)).collect(),
            varyings: vec![v, 0.0, 0.0, 1.0, v, 0.0, 0.0, 1.0, v, 0.0, 0.0, 1.0],
            triangles: vec![[0, 1, 2]],
        };
        let near = mk(-0.5, 0.25);
        let far = mk(0.5, 1.0);
        let (needs, layout) = needs0();
        let draws = [
            Draw {
                mesh: &near,
                material: 0,
            },
            Draw {
                mesh: &far,
                material: 0,
            },
        ];
        let (fb, stats) = draw(
            w,
            h,
            [0.0; 4],
            false,
            &draws,
            &[material(&Ones, &needs, &layout)],
        )
        .unwrap();
        assert!(fb.rgba8.iter().all(|p| p[0] == 64), "{:?}", fb.rgba8);
        assert_eq!(stats.fragments, 16);
    }
}
