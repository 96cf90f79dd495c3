//! Clipping and triangle setup: snapped fixed-point vertices, edge functions with the
//! fill-rule bias, and the screen-space planes every attribute is interpolated from.

use glam::Vec4;
use rayon::prelude::*;

use super::span::{Column, LodGradients};
use super::{Draw, RasterMaterial, GUARD_BAND, HALF, ONE};

/// A triangle after clipping and setup, counter-clockwise in window space.
pub(super) struct Tri {
    pub(super) v: [[i64; 2]; 3],
    pub(super) inv_w: [f32; 3],
    /// 3 x stride varyings, each multiplied by its vertex's 1/w, when the material has
    /// mipmapped textures (the level of detail reads them); else empty.
    pub(super) vary: Vec<f32>,
    /// Every vertex has the same 1/w (orthographic, or w = 1): attributes are affine in
    /// screen space and `planes` interpolate them directly, with no division.
    pub(super) affine: bool,
    /// Per column of the material ([`super::span::columns`]: the components its shader
    /// reads, in that order), its screen-space plane: of the attribute when `affine`, of
    /// attribute / w otherwise. Unread components have none (the planes of every
    /// component were a setup cost of scenes of many small triangles).
    pub(super) planes: Vec<Plane>,
    /// Per column, its value at every pixel when that is known at setup: an
    /// affine constant plane's `a0 + 0 x + 0 y` is exactly `a0` unless `a0` is zero (the
    /// zero products then decide its sign) or not finite, which stay per span.
    pub(super) uniform: Vec<Option<f32>>,
    /// The plane of 1 / w (the perspective denominator).
    pub(super) denom: Plane,
    /// The plane of window depth.
    pub(super) zplane: Plane,
    /// Vertex 0 in pixels: the planes' origin.
    pub(super) origin: [f64; 2],
    pub(super) area: i64,
    /// 1 / area.
    pub(super) inv_area: f64,
    /// Added to edge i before the `> 0` test: 1 for top-left edges (ties are inside).
    pub(super) bias: [i64; 3],
    /// Pixel bounds, inclusive.
    pub(super) bbox: [u32; 4],
    pub(super) material: usize,
    /// What the level of detail of every pixel shares, when the material has mipmapped
    /// textures: computed once per triangle (six f64 divisions, which were once per
    /// span).
    pub(super) lod: Option<LodGradients>,
}

impl Tri {
    /// Edge i (opposite vertex i) at pixel centre (px, py).
    pub(super) fn edges(&self, px: u32, py: u32) -> [i64; 3] {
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
    pub(super) fn edge_steps(&self) -> [i64; 3] {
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
    pub(super) fn row_span(&self, e: [i64; 3], step: [i64; 3], last: u32) -> Option<(u32, u32)> {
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

    pub(super) fn barycentrics(&self, e: &[i64; 3]) -> [f32; 3] {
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
    pub(super) fn barycentric_gradients(&self) -> ([f32; 3], [f32; 3]) {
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
pub(super) struct Plane {
    pub(super) a0: f64,
    pub(super) dx: f64,
    pub(super) dy: f64,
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
    pub(super) fn at(&self, origin: [f64; 2], x: u32, y: u32) -> (f32, f32) {
        let v = self.a0
            + self.dx * (x as f64 + 0.5 - origin[0])
            + self.dy * (y as f64 + 0.5 - origin[1]);
        (v as f32, self.dx as f32)
    }

    pub(super) fn is_constant(&self) -> bool {
        self.dx == 0.0 && self.dy == 0.0
    }
}

/// A vertex being clipped: clip position and its varyings.
#[derive(Clone)]
pub(super) struct ClipVertex {
    pub(super) pos: Vec4,
    pub(super) vary: Vec<f32>,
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
pub(super) fn clip_polygon(mut poly: Vec<ClipVertex>) -> Vec<ClipVertex> {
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
pub(super) fn setup(vs: [&ClipVertex; 3], width: u32, height: u32, material: usize) -> Option<Tri> {
    let target = Target {
        width,
        height,
        material,
        lod: true,
        offs: None,
    };
    setup_parts(vs.map(|v| v.pos), vs.map(|v| &v.vary[..]), target)
}

/// [`setup`] with the planes of the varyings at `offs` only, in that order (a material's
/// columns, [`super::span::columns`]).
#[cfg(test)]
pub(super) fn setup_columns(
    vs: [&ClipVertex; 3],
    width: u32,
    height: u32,
    offs: &[usize],
) -> Option<Tri> {
    let target = Target {
        width,
        height,
        material: 0,
        lod: true,
        offs: Some(offs),
    };
    setup_parts(vs.map(|v| v.pos), vs.map(|v| &v.vary[..]), target)
}

/// What a triangle is set up for: the target's size, its material, whether that has
/// mipmapped textures (then [`Tri::lod`] and [`Tri::vary`] are made), and the varyings
/// its shader reads (the offsets of its columns, in their order; `None`: every one).
#[derive(Clone, Copy, Debug)]
struct Target<'a> {
    width: u32,
    height: u32,
    material: usize,
    lod: bool,
    offs: Option<&'a [usize]>,
}

/// [`setup`] of the vertices' clip positions and varyings given apart.
fn setup_parts(pos: [Vec4; 3], vs: [&[f32]; 3], target: Target) -> Option<Tri> {
    let Target {
        width,
        height,
        material,
        ..
    } = target;
    let mut v = [[0i64; 2]; 3];
    let mut z = [0.0; 3];
    let mut inv_w = [0.0; 3];
    for (i, &p) in pos.iter().enumerate() {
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
    // A varying divided by w: what perspective-correct planes interpolate.
    let over_w = |i: usize, k: usize| vs[i].get(k).copied().unwrap_or(0.0) * inv_w[i];
    let stride = vs[0].len();
    // The level of detail reads the vertices' values of its coordinates (all of them:
    // the offsets are the layout's); nothing else does.
    let vary = if target.lod {
        order
            .iter()
            .flat_map(|&i| vs[i].iter().map(move |a| a * inv_w[i]))
            .collect()
    } else {
        Vec::new()
    };
    let z = order.map(|i| z[i]);
    let inv_w = order.map(|i| inv_w[i]);
    let g = Gradients::new(&v, area.abs());
    let affine = inv_w[0] == inv_w[1] && inv_w[1] == inv_w[2];
    let all: Vec<usize>;
    let offs = match target.offs {
        Some(o) => o,
        None => {
            all = (0..stride).collect();
            &all
        }
    };
    let planes: Vec<Plane> = offs
        .iter()
        .map(|&k| {
            let a = if affine {
                order.map(|i| vs[i].get(k).copied().unwrap_or(0.0))
            } else {
                order.map(|i| over_w(i, k))
            };
            g.plane(a)
        })
        .collect();
    let uniform = planes
        .iter()
        .map(|p: &Plane| {
            let known = affine && p.is_constant() && p.a0.is_finite() && p.a0 != 0.0;
            known.then_some(p.a0 as f32)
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
    let mut tri = Tri {
        v,
        inv_w,
        vary,
        affine,
        planes,
        uniform,
        denom,
        zplane,
        origin: g.origin,
        area: area.abs(),
        inv_area: 1.0 / area.abs() as f64,
        bias,
        bbox: [x0 as u32, y0 as u32, x1 as u32, y1 as u32],
        material,
        lod: None,
    };
    if target.lod {
        tri.lod = Some(LodGradients::of(&tri));
    }
    Some(tri)
}

/// Whether triangle `pos` lies inside every clipping plane: [`clip_polygon`] would return
/// it unchanged (it skips a plane every vertex is inside), so it needs no clipping.
fn unclipped(pos: &[Vec4; 3]) -> bool {
    (0..PLANES.len()).all(|plane| pos.iter().all(|&p| distance(plane, p) >= 0.0))
}

/// Triangles per task of [`setup_all`].
const SETUP_CHUNK: usize = 512;

/// Clip and set up every triangle of `draws`, in submission order. In parallel, a chunk
/// of a mesh's triangles per task (scenes of thousands of small triangles spent a tenth
/// of a frame here on one thread); a triangle inside every clipping plane (nearly all)
/// is set up from the mesh's arrays directly, with no polygon built.
pub(super) fn setup_all(
    draws: &[Draw],
    materials: &[RasterMaterial],
    columns: &[Vec<Column>],
    width: u32,
    height: u32,
) -> Vec<Tri> {
    let offs: Vec<Vec<usize>> = columns
        .iter()
        .map(|c| c.iter().map(Column::offset).collect())
        .collect();
    let chunks: Vec<(usize, usize)> = draws
        .iter()
        .enumerate()
        .flat_map(|(d, draw)| {
            let n = draw.mesh.triangles.len();
            (0..n.div_ceil(SETUP_CHUNK)).map(move |k| (d, k * SETUP_CHUNK))
        })
        .collect();
    chunks
        .par_iter()
        .flat_map_iter(|&(d, start)| {
            let draw = &draws[d];
            let mat = materials.get(draw.material);
            let stride = mat.map_or(0, |m| m.layout.stride);
            let target = Target {
                width,
                height,
                material: draw.material,
                lod: mat.is_some_and(|m| !m.lod_textures.is_empty()),
                offs: Some(offs.get(draw.material).map_or(&[][..], Vec::as_slice)),
            };
            let m = draw.mesh;
            let tris = m.triangles.get(start..).unwrap_or(&[]);
            let tris = &tris[..tris.len().min(SETUP_CHUNK)];
            let ok = m.varyings.len() == m.clip.len() * stride;
            let mut out = Vec::new();
            for t in tris.iter().filter(|_| ok) {
                if t.iter().any(|&i| i as usize >= m.clip.len()) {
                    continue;
                }
                let pos = t.map(|i| m.clip[i as usize]);
                if unclipped(&pos) {
                    let vary =
                        t.map(|i| &m.varyings[i as usize * stride..(i as usize + 1) * stride]);
                    out.extend(setup_parts(pos, vary, target));
                    continue;
                }
                let vertex = |i: u32| ClipVertex {
                    pos: m.clip[i as usize],
                    vary: m.varyings[i as usize * stride..(i as usize + 1) * stride].to_vec(),
                };
                let poly = clip_polygon(t.map(vertex).to_vec());
                for k in 1..poly.len().saturating_sub(1) {
                    let vs = [&poly[0], &poly[k], &poly[k + 1]];
                    out.extend(setup_parts(
                        vs.map(|v| v.pos),
                        vs.map(|v| &v.vary[..]),
                        target,
                    ));
                }
            }
            out
        })
        .collect()
}
