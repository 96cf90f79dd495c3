//! Interpolation: the pixels of a span appended to a batch's columns.
//!
//! Every value is the per-pixel formula of the span's start, never a running sum: a
//! component at pixel `x + j` of a span starting at `x` is `b + s * j` with `(b, s)` the
//! plane's value at `x` and its x step, both rounded to f32 ([`Plane::at`]), and on a
//! perspective triangle that times `1 / (b_d + s_d * j)` of the denominator plane. A span
//! cut between two engine calls ([`Span::j0`]) continues the same `j`, so where a batch
//! ends never changes a bit. Stepping `v += s` instead would round differently at every
//! pixel and move the golden images.
//!
//! The loops are written over `extend` of counted ranges so that they vectorise; the
//! band that calls them is compiled once per instruction set ([`super::tile`]).

use super::setup::{Plane, Tri};
use super::RasterMaterial;
use crate::batch::{Columns4, FragmentBatch};

/// Pixels `(x + j, y)`, `j0 <= j < j0 + n`, of a span of one triangle starting at `x`.
#[derive(Clone, Copy, Debug)]
pub(super) struct Span {
    pub(super) x: u32,
    pub(super) y: u32,
    pub(super) j0: u32,
    pub(super) n: u32,
}

impl Span {
    /// The counter `j` of the span's pixels (i32: its conversion to f32 is one
    /// instruction, and a span is at most a tile wide).
    #[inline(always)]
    fn js(&self) -> std::ops::Range<i32> {
        self.j0 as i32..(self.j0 + self.n) as i32
    }
}

/// `b + s * j` for the span's `j`, appended to `col`.
#[inline(always)]
fn extend_linear(col: &mut Vec<f32>, (b, s): (f32, f32), span: &Span) {
    col.extend(span.js().map(|j| b + s * j as f32));
}

/// Append the span's pixels of `t` as batch rows, one attribute column at a time, each
/// from its screen-space plane (affine triangles) or as the quotient of two planes
/// (perspective-correct). `window`: whether to fill `x`, `y` and `depth` (only engines
/// that read them ask). `inv_d` is scratch.
#[inline(always)]
pub(super) fn push_span(
    batch: &mut FragmentBatch,
    t: &Tri,
    mat: &RasterMaterial,
    window: bool,
    span: Span,
    inv_d: &mut Vec<f32>,
) {
    let Span { x, y, n, .. } = span;
    if !t.affine {
        let (b, s) = t.denom.at(t.origin, x, y);
        inv_d.clear();
        inv_d.extend(span.js().map(|j| {
            let d = b + s * j as f32;
            if d.is_finite() && d != 0.0 {
                1.0 / d
            } else {
                0.0
            }
        }));
    }
    if window {
        batch.x.extend(x + span.j0..x + span.j0 + n);
        batch.y.extend(std::iter::repeat_n(y, n as usize));
        extend_linear(&mut batch.depth, t.zplane.at(t.origin, x, y), &span);
    }
    for &(set, off) in &mat.layout.coords {
        let skip_r = mat.needs.r_unread.contains(&set);
        if let Some(Some(cols)) = batch.coords.get_mut(set as usize) {
            put(cols, t, off, skip_r, &span, inv_d);
        }
    }
    for &(light, off) in &mat.layout.lights {
        if let Some(Some(cols)) = batch.lights.get_mut(light as usize) {
            put(cols, t, off, false, &span, inv_d);
        }
    }
    if let (Some(off), Some(cols)) = (mat.layout.color, batch.color.as_mut()) {
        put(cols, t, off, false, &span, inv_d);
    }
    if !mat.lod_textures.is_empty() {
        // Edge functions are exact integers: at `x + j0` they are the span start's plus
        // `j0` steps, as if the span had not been cut.
        let mut e = t.edges(x + span.j0, y);
        let step = t.edge_steps();
        for _ in 0..n {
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
    batch.len += n as usize;
}

/// The four components at varying offset `off` (r left out when `skip_r`).
#[inline(always)]
fn put(cols: &mut Columns4, t: &Tri, off: usize, skip_r: bool, span: &Span, inv_d: &[f32]) {
    for (k, col) in cols.iter_mut().enumerate() {
        if skip_r && k == 2 {
            continue;
        }
        let Some(p) = t.planes.get(off + k) else {
            col.extend(std::iter::repeat_n(0.0, span.n as usize));
            continue;
        };
        put_plane(col, t, p, span, inv_d);
    }
}

#[inline(always)]
fn put_plane(col: &mut Vec<f32>, t: &Tri, p: &Plane, span: &Span, inv_d: &[f32]) {
    let (b, s) = p.at(t.origin, span.x, span.y);
    if t.affine {
        if p.is_constant() {
            col.extend(std::iter::repeat_n(b, span.n as usize));
        } else {
            extend_linear(col, (b, s), span);
        }
    } else {
        let j0 = span.j0 as i32;
        col.extend(
            inv_d
                .iter()
                .enumerate()
                .map(|(i, &id)| (b + s * (j0 + i as i32) as f32) * id),
        );
    }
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
