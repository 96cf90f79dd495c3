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
//! The loops run over whole fixed-width rows ([`Row`]) so that they vectorise; the band
//! that calls them is compiled once per instruction set ([`super::tile`]).

use super::setup::{Plane, Tri};
use super::{RasterMaterial, TILE};
use crate::batch::FragmentBatch;

/// Pixels `(x + j, y)`, `j0 <= j < j0 + n`, of a span of one triangle starting at `x`.
#[derive(Clone, Copy, Debug)]
pub(super) struct Span {
    pub(super) x: u32,
    pub(super) y: u32,
    pub(super) j0: u32,
    pub(super) n: u32,
}

/// A span's worth of values, lane `i` for `j = j0 + i`: a span is at most a tile wide.
/// Values are computed for the whole row (a fixed length vectorises with no scalar
/// remainder, which LLVM otherwise runs alone for spans shorter than its unrolled
/// vector loop: most of them); only the first `n` lanes are stored.
pub(super) type Row = [f32; TILE as usize];

/// `b + s * j` for every lane of a row starting at `j0` (i32: its conversion to f32 is
/// one instruction).
#[inline(always)]
pub(super) fn linear((b, s): (f32, f32), j0: i32) -> Row {
    linear_w((b, s), j0)
}

/// [`linear`] over `W` lanes (the same value in each lane).
#[inline(always)]
fn linear_w<const W: usize>((b, s): (f32, f32), j0: i32) -> [f32; W] {
    let mut row = [0.0; W];
    for (i, v) in row.iter_mut().enumerate() {
        *v = b + s * (j0 + i as i32) as f32;
    }
    row
}

/// Where one interpolated component goes: a batch column (coordinate set, light or
/// colour, and the component) and the component's offset among the varyings.
#[derive(Clone, Copy, Debug)]
pub(super) struct Column {
    dest: Dest,
    off: usize,
}

#[derive(Clone, Copy, Debug)]
enum Dest {
    Coord(u32, usize),
    Light(u32, usize),
    Color(usize),
}

/// The columns a material's batches hold, decided once per frame: the components of its
/// coordinate sets, lights and colour that its shader reads ([`crate::needs::Needs`]).
pub(super) fn columns(mat: &RasterMaterial) -> Vec<Column> {
    let needs = mat.needs;
    let mut cols = Vec::new();
    for &(set, off) in &mat.layout.coords {
        cols.extend(
            (0..4)
                .filter(|&k| needs.coord_read(set, k))
                .map(|k| Column {
                    dest: Dest::Coord(set, k),
                    off: off + k,
                }),
        );
    }
    for &(light, off) in &mat.layout.lights {
        cols.extend(
            (0..4)
                .filter(|&k| needs.light_read(light, k))
                .map(|k| Column {
                    dest: Dest::Light(light, k),
                    off: off + k,
                }),
        );
    }
    if let Some(off) = mat.layout.color {
        cols.extend((0..4).filter(|&k| needs.color_read(k)).map(|k| Column {
            dest: Dest::Color(k),
            off: off + k,
        }));
    }
    cols
}

#[inline(always)]
fn column_mut(batch: &mut FragmentBatch, dest: Dest) -> Option<&mut Vec<f32>> {
    let (cols, k) = match dest {
        Dest::Coord(set, k) => (batch.coords.get_mut(set as usize)?.as_mut()?, k),
        Dest::Light(l, k) => (batch.lights.get_mut(l as usize)?.as_mut()?, k),
        Dest::Color(k) => (batch.color.as_mut()?, k),
    };
    cols.get_mut(k)
}

/// Append the span's pixels of `t` as batch rows, one column of `columns` at a time,
/// each from its screen-space plane (affine triangles) or as the quotient of two planes
/// (perspective-correct). `window`: whether to fill `x`, `y` and `depth` (only engines
/// that read them ask).
///
/// Rows are as wide as the span needs (8, 16 or [`TILE`] lanes: every lane is the same
/// formula whatever the width, so the values do not depend on it). Scenes of thousands of
/// small triangles (fig6) have spans of a few pixels, for which whole tile-wide rows of
/// every column were most of the work.
#[inline(always)]
pub(super) fn push_span(
    batch: &mut FragmentBatch,
    t: &Tri,
    mat: &RasterMaterial,
    columns: &[Column],
    window: bool,
    span: Span,
) {
    match span.n {
        0..=8 => push_span_w::<8>(batch, t, mat, columns, window, span),
        9..=16 => push_span_w::<16>(batch, t, mat, columns, window, span),
        _ => push_span_w::<{ TILE as usize }>(batch, t, mat, columns, window, span),
    }
}

/// [`push_span`] with rows of `W` lanes (`span.n <= W <= TILE`).
#[inline(always)]
fn push_span_w<const W: usize>(
    batch: &mut FragmentBatch,
    t: &Tri,
    mat: &RasterMaterial,
    columns: &[Column],
    window: bool,
    span: Span,
) {
    let Span { x, y, n, .. } = span;
    let (j0, n) = (span.j0 as i32, (n as usize).min(W));
    let inv_d = (!t.affine).then(|| {
        let mut d = linear_w::<W>(t.denom.at(t.origin, x, y), j0);
        for v in d.iter_mut() {
            *v = if v.is_finite() && *v != 0.0 {
                1.0 / *v
            } else {
                0.0
            };
        }
        d
    });
    if window {
        batch.x.extend(x + span.j0..x + span.j0 + n as u32);
        batch.y.extend(std::iter::repeat_n(y, n));
        push_row(
            &mut batch.depth,
            linear_w::<W>(t.zplane.at(t.origin, x, y), j0),
            n,
        );
    }
    for c in columns {
        let Some(col) = column_mut(batch, c.dest) else {
            continue;
        };
        let row = match (t.uniform.get(c.off), t.planes.get(c.off)) {
            (Some(&Some(v)), _) => [v; W],
            (_, Some(p)) => plane_row::<W>(t, p, &span, inv_d.as_ref()),
            (_, None) => [0.0; W],
        };
        push_row(col, row, n);
    }
    if !mat.lod_textures.is_empty() {
        // Edge functions are exact integers: at `x + j0` they are the span start's plus
        // `j0` steps, as if the span had not been cut.
        let mut e = t.edges(x + span.j0, y);
        let step = t.edge_steps();
        let grads = LodGradients::of(t);
        for _ in 0..n {
            let l = t.barycentrics(&e);
            let d = l[0] * t.inv_w[0] + l[1] * t.inv_w[1] + l[2] * t.inv_w[2];
            let id = if d.is_finite() && d != 0.0 {
                1.0 / d
            } else {
                0.0
            };
            push_lods(batch, t, mat, &grads, &l, id);
            for i in 0..3 {
                e[i] += step[i];
            }
        }
    }
    batch.len += n;
}

/// Append the first `n` lanes of `row` to `col`. The whole row is stored in place and
/// the column cut back: copying `row[..n]` from the stack (a `memmove` per column and
/// span) stalled on forwarding the row's vector stores, ~10 % of fig2's frame in
/// `perf` though few instructions. The column's capacity allows a row past the batch
/// ([`super::tile`] makes the batches so), so the resize does not reallocate.
#[inline(always)]
fn push_row<const W: usize>(col: &mut Vec<f32>, row: [f32; W], n: usize) {
    let start = col.len();
    col.resize(start + W, 0.0);
    if let Some(dst) = col
        .get_mut(start..)
        .and_then(|d| <&mut [f32; W]>::try_from(d).ok())
    {
        *dst = row;
    }
    col.truncate(start + n.min(W));
}

/// The values of plane `p` over the span's row: affine, or divided by the denominator
/// (`inv_d` holds its reciprocals) on a perspective triangle.
#[inline(always)]
fn plane_row<const W: usize>(
    t: &Tri,
    p: &Plane,
    span: &Span,
    inv_d: Option<&[f32; W]>,
) -> [f32; W] {
    let (b, s) = p.at(t.origin, span.x, span.y);
    match inv_d {
        None if p.is_constant() => [b; W],
        None => linear_w((b, s), span.j0 as i32),
        Some(inv_d) => {
            let mut row = linear_w((b, s), span.j0 as i32);
            for (v, id) in row.iter_mut().zip(inv_d) {
                *v *= id;
            }
            row
        }
    }
}

/// What the level of detail of a triangle's pixels shares: the screen-space gradients of
/// its barycentrics and of the perspective denominator. Computed once per span (it was
/// once per pixel, six f64 divisions each: a tenth of fig1's frame was [`push_lods`]).
#[derive(Clone, Copy, Debug)]
struct LodGradients {
    dlx: [f32; 3],
    dly: [f32; 3],
    ddx: f32,
    ddy: f32,
}

impl LodGradients {
    #[inline(always)]
    fn of(t: &Tri) -> LodGradients {
        let (dlx, dly) = t.barycentric_gradients();
        let dd = |g: &[f32; 3]| g[0] * t.inv_w[0] + g[1] * t.inv_w[1] + g[2] * t.inv_w[2];
        let (ddx, ddy) = (dd(&dlx), dd(&dly));
        LodGradients { dlx, dly, ddx, ddy }
    }
}

/// The level of detail of every mipmapped texture at one pixel (barycentrics `l`).
fn push_lods(
    batch: &mut FragmentBatch,
    t: &Tri,
    mat: &RasterMaterial,
    g: &LodGradients,
    l: &[f32; 3],
    inv_d: f32,
) {
    let stride = mat.layout.stride;
    let at = |off: usize| {
        let n = l[0] * t.vary[off] + l[1] * t.vary[stride + off] + l[2] * t.vary[2 * stride + off];
        n * inv_d
    };
    let LodGradients { dlx, dly, ddx, ddy } = *g;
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
