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

use super::setup::Tri;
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

impl Column {
    /// The component's offset among a vertex's varyings.
    pub(super) fn offset(&self) -> usize {
        self.off
    }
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

/// A material's batch being filled. Its interpolated columns are held apart while spans
/// are appended, in the order of the material's columns ([`columns`]), and put in the
/// batch only for the engine ([`Fill::batch`]): a span then stores column `k` from the
/// triangle's plane `k` with no lookup of where the column lives (the batch's nested
/// options and the column's destination, per column and span, were a tenth of the band
/// on scenes of short spans).
pub(super) struct Fill {
    batch: FragmentBatch,
    /// Where each column of `cols` belongs in `batch`.
    dests: Vec<Dest>,
    cols: Vec<Vec<f32>>,
    /// Whether `cols` are in `batch` (then `cols` holds their empty stand-ins).
    lent: bool,
    /// Per mipmapped texture of the material, its last footprint's level of detail.
    memo: Vec<LogMemo>,
}

impl Fill {
    /// An empty batch of `mat`'s `columns`, each with room for `capacity` rows.
    pub(super) fn new(mat: &RasterMaterial, columns: &[Column], capacity: usize) -> Fill {
        let mut batch = FragmentBatch::with_needs(mat.needs, mat.textures, capacity);
        let cols = columns
            .iter()
            .map(|c| {
                column_mut(&mut batch, c.dest)
                    .map(std::mem::take)
                    .unwrap_or_else(|| Vec::with_capacity(capacity))
            })
            .collect();
        Fill {
            batch,
            dests: columns.iter().map(|c| c.dest).collect(),
            cols,
            lent: false,
            memo: vec![LogMemo::default(); mat.lod_textures.len()],
        }
    }

    /// The rows appended so far.
    pub(super) fn len(&self) -> usize {
        self.batch.len
    }

    /// The batch, with every column in place.
    pub(super) fn batch(&mut self) -> &FragmentBatch {
        if !self.lent {
            self.swap();
        }
        &self.batch
    }

    /// Drop every row, keeping the columns' memory.
    pub(super) fn clear(&mut self) {
        if self.lent {
            self.swap();
        }
        self.batch.clear();
        self.cols.iter_mut().for_each(Vec::clear);
    }

    /// Move the columns into the batch, or back out of it.
    #[inline]
    fn swap(&mut self) {
        for (&dest, col) in self.dests.iter().zip(&mut self.cols) {
            if let Some(b) = column_mut(&mut self.batch, dest) {
                std::mem::swap(b, col);
            }
        }
        self.lent = !self.lent;
    }

    /// Append the span's pixels of `t` (a triangle of this fill's material, set up with
    /// its columns) as batch rows, one column at a time, each from its screen-space plane
    /// (affine triangles) or as the quotient of two planes (perspective-correct), and the
    /// level of detail of each mipmapped texture. `window`: whether to fill `x`, `y` and
    /// `depth` (only engines that read them ask).
    ///
    /// Rows are as wide as the span needs (8, 16 or [`TILE`] lanes: every lane is the
    /// same formula whatever the width, so the values do not depend on it). Scenes of
    /// thousands of small triangles (fig6) have spans of a few pixels, for which whole
    /// tile-wide rows of every column were most of the work.
    #[inline(always)]
    pub(super) fn push_span(&mut self, t: &Tri, mat: &RasterMaterial, window: bool, span: Span) {
        if self.lent {
            self.swap();
        }
        match span.n {
            0..=8 => self.push_span_w::<8>(t, mat, window, span),
            9..=16 => self.push_span_w::<16>(t, mat, window, span),
            _ => self.push_span_w::<{ TILE as usize }>(t, mat, window, span),
        }
    }

    /// [`Fill::push_span`] with rows of `W` lanes (`span.n <= W <= TILE`).
    #[inline(always)]
    fn push_span_w<const W: usize>(
        &mut self,
        t: &Tri,
        mat: &RasterMaterial,
        window: bool,
        span: Span,
    ) {
        let Span { x, y, n, .. } = span;
        let (j0, n) = (span.j0 as i32, (n as usize).min(W));
        let batch = &mut self.batch;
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
            let (b, s) = t.zplane.at(t.origin, x, y);
            push_lanes::<W>(&mut batch.depth, n, |i| b + s * (j0 + i as i32) as f32);
        }
        for (k, col) in self.cols.iter_mut().enumerate() {
            // Each arm stores its own row: one row merged from the arms went through the
            // stack.
            match (t.uniform.get(k), t.planes.get(k)) {
                (Some(&Some(v)), _) => push_lanes::<W>(col, n, |_| v),
                (_, Some(p)) => {
                    let (b, s) = p.at(t.origin, x, y);
                    let at = |i: usize| b + s * (j0 + i as i32) as f32;
                    match &inv_d {
                        None if p.is_constant() => push_lanes::<W>(col, n, |_| b),
                        None => push_lanes::<W>(col, n, at),
                        Some(inv_d) => push_lanes::<W>(col, n, |i| at(i) * inv_d[i]),
                    }
                }
                (_, None) => push_lanes::<W>(col, n, |_| 0.0),
            }
        }
        if !mat.lod_textures.is_empty() {
            push_lods::<W>(batch, t, mat, &mut self.memo, x + span.j0, y, n);
        }
        batch.len += n;
    }
}

/// Append the first `n` lanes of `row` to `col`. The whole row is stored in place and
/// the column cut back: copying `row[..n]` from the stack (a `memmove` per column and
/// span) stalled on forwarding the row's vector stores, ~10 % of fig2's frame in
/// `perf` though few instructions. The column's capacity allows a row past the batch
/// ([`super::tile`] makes the batches so), so the copy of a fixed `W` lanes does not
/// reallocate (and, unlike a resize, writes no zeros first).
#[inline(always)]
fn push_row<const W: usize>(col: &mut Vec<f32>, row: [f32; W], n: usize) {
    let start = col.len();
    col.extend_from_slice(&row);
    col.truncate(start + n.min(W));
}

/// Append lanes `lane(0), .., lane(n - 1)` to `col` (each lane the formula [`linear_w`]
/// evaluates, or a constant): all `W` lanes computed in registers and stored straight
/// into its spare capacity, the first `n` kept (`n <= W`). Through [`push_row`], the row
/// went to the stack and was copied from there, its reloads waiting on its stores: this
/// way fig2 and cube frames ran 2-3 % faster (alternated runs, `docs/perf.md`, session
/// 10). The capacity is there: a column holds a row past its batch ([`super::tile`]), so
/// the reserve never reallocates.
#[inline(always)]
fn push_lanes<const W: usize>(col: &mut Vec<f32>, n: usize, lane: impl Fn(usize) -> f32) {
    col.reserve(W);
    let start = col.len();
    let Some(spare) = col.spare_capacity_mut().first_chunk_mut::<W>() else {
        return;
    };
    let mut row = [0.0f32; W];
    for (i, v) in row.iter_mut().enumerate() {
        *v = lane(i);
    }
    for (d, &v) in spare.iter_mut().zip(&row) {
        d.write(v);
    }
    // SAFETY: the `W` lanes from `start` were written just above, and `n.min(W)` of them
    // are kept.
    unsafe { col.set_len(start + n.min(W)) }
}

/// What the level of detail of a triangle's pixels shares: the screen-space gradients of
/// its barycentrics and of the perspective denominator. Computed once per triangle, at
/// setup ([`Tri::lod`]; it was once per pixel, six f64 divisions each, a tenth of fig1's
/// frame, then once per span).
#[derive(Clone, Copy, Debug)]
pub(super) struct LodGradients {
    dlx: [f32; 3],
    dly: [f32; 3],
    ddx: f32,
    ddy: f32,
}

impl LodGradients {
    #[inline]
    pub(super) fn of(t: &Tri) -> LodGradients {
        let (dlx, dly) = t.barycentric_gradients();
        let dd = |g: &[f32; 3]| g[0] * t.inv_w[0] + g[1] * t.inv_w[1] + g[2] * t.inv_w[2];
        let (ddx, ddy) = (dd(&dlx), dd(&dly));
        LodGradients { dlx, dly, ddx, ddy }
    }
}

/// The level of detail of the last footprint a texture's spans had, kept across spans
/// (of any triangle: it is a function of the footprint's bits alone), and of the last
/// gradients an affine span had (a function of their bits). Where a frame's footprints
/// repeat (every span of the peer mip case, of an orthographic view), the square root
/// and the logarithm are taken once per band instead of once per span: a scalar chain of
/// some fifty cycles' latency each span, a tenth of the mip case's band.
#[derive(Clone, Copy, Debug)]
pub(super) struct LogMemo {
    rho: u32,
    lod: f32,
    grads: [u32; 4],
    grads_lod: f32,
}

impl Default for LogMemo {
    /// The footprint 1, whose level is 0, and the gradients 0, whose level is `-inf`.
    fn default() -> LogMemo {
        LogMemo {
            rho: 1.0f32.to_bits(),
            lod: 0.0,
            grads: [0; 4],
            grads_lod: f32::NEG_INFINITY,
        }
    }
}

impl LogMemo {
    /// The level of detail of footprint `rho`: [`log2`], 0 where it is NaN.
    #[inline(always)]
    fn lod(&mut self, rho: f32) -> f32 {
        if rho.to_bits() != self.rho {
            self.rho = rho.to_bits();
            self.lod = lod_of(rho);
        }
        self.lod
    }

    /// The level of detail of the gradients `((a, b), (c, d))`: that of their
    /// [`footprint`].
    #[inline(always)]
    fn lod_of_gradients(&mut self, (a, b): (f32, f32), (c, d): (f32, f32)) -> f32 {
        let key = [a, b, c, d].map(f32::to_bits);
        if key != self.grads {
            self.grads = key;
            self.grads_lod = self.lod(footprint((a, b), (c, d)));
        }
        self.grads_lod
    }
}

/// `log2(rho)`, 0 where it is NaN.
#[inline(always)]
fn lod_of(rho: f32) -> f32 {
    let v = log2(rho);
    if v.is_nan() {
        0.0
    } else {
        v
    }
}

/// The level of detail of every mipmapped texture at the first `n` of `W` pixels
/// `(x0 + j, y)`: `log2` of the larger screen-space footprint `rho` of the texel grid, as
/// OpenGL's scale factor, 0 where it is NaN. `memo` holds a [`LogMemo`] per entry of the
/// material's `lod_textures` (a missing one is a fresh one).
///
/// Lane by lane over fixed-width rows so that it vectorises, and with no libm call: the
/// lengths as by [`hypot`] and the logarithm by [`log2`], both in f64 and rounded once,
/// so the level is the correctly rounded value of the f32 footprint (in all but the
/// rarest ties) on every platform. The numerators' gradients are the triangle's, computed
/// once. Four things keep it cheap, none changing a bit (the history is in
/// `docs/perf.md`, "The level of detail" and "The raster band, session 8"):
///
/// - The edge functions are stepped in f64 ([`lane_barycentrics`]), one edge's row at a
///   time: exact integers there too, and a band compiled without AVX-512 DQ converts i64
///   lanes one at a time.
/// - One square root per pixel: `max(hypot(a, b), hypot(c, d))` is the root of the larger
///   sum of squares, rounded (rounding and the root are monotone; [`footprint`]).
/// - Where every pixel of the span has the same footprint, its logarithm is taken once,
///   and not again while the next spans' footprint has the same bits ([`LogMemo`]); on
///   an affine triangle (`dD/dx = dD/dy = 0`: the peer mip case, every orthographic
///   view) whose denominator rounds alike across the row, the footprint is taken once.
#[inline(always)]
fn push_lods<const W: usize>(
    batch: &mut FragmentBatch,
    t: &Tri,
    mat: &RasterMaterial,
    memo: &mut [LogMemo],
    x0: u32,
    y: u32,
    n: usize,
) {
    let l = lane_barycentrics::<W>(t, x0, y);
    let LodGradients { dlx, dly, ddx, ddy } = t.lod.unwrap_or_else(|| LodGradients::of(t));
    let mut inv_d = [0.0f32; W];
    for j in 0..W {
        let d = l[0][j] * t.inv_w[0] + l[1][j] * t.inv_w[1] + l[2][j] * t.inv_w[2];
        inv_d[j] = if d.is_finite() && d != 0.0 {
            1.0 / d
        } else {
            0.0
        };
    }
    let n = n.min(W);
    let stride = mat.layout.stride;
    for (k, &(tex, set, w, h)) in mat.lod_textures.iter().enumerate() {
        let Some(off) = mat.layout.coord_offset(set) else {
            continue;
        };
        let Some(Some(col)) = batch.lod.get_mut(tex) else {
            continue;
        };
        let mut fresh = LogMemo::default();
        let memo = memo.get_mut(k).unwrap_or(&mut fresh);
        let vary = |o: usize| [t.vary[o], t.vary[stride + o], t.vary[2 * stride + o]];
        let dot = |g: &[f32; 3], v: &[f32; 3]| g[0] * v[0] + g[1] * v[1] + g[2] * v[2];
        let (vs, vt) = (vary(off), vary(off + 1));
        // da/dx = (dN/dx - a dD/dx) / D for the perspective-correct a = N / D.
        let (dsx, dtx, dsy, dty) = (
            dot(&dlx, &vs),
            dot(&dlx, &vt),
            dot(&dly, &vs),
            dot(&dly, &vt),
        );
        let (w, h) = (w as f32, h as f32);
        let mut one = None;
        if ddx == 0.0 && ddy == 0.0 {
            // An affine triangle: `a * 0` is a signed zero where `a` is finite, so where
            // every live lane's `s` and `t` are and all share `1 / D`, every gradient is
            // `dN/dx / D` (up to the sign of a zero, which the squares drop): one
            // footprint for the span.
            let id0 = inv_d[0].to_bits();
            let mut same = true;
            for j in 0..W {
                let id = inv_d[j];
                let at = |v: &[f32; 3]| (l[0][j] * v[0] + l[1][j] * v[1] + l[2][j] * v[2]) * id;
                let ok = at(&vs).is_finite() & at(&vt).is_finite() & (id.to_bits() == id0);
                same &= (j >= n) | ok;
            }
            if same {
                let id = inv_d[0];
                one =
                    Some(memo.lod_of_gradients(
                        (dsx * id * w, dtx * id * h),
                        (dsy * id * w, dty * id * h),
                    ));
            }
        }
        let lod = match one {
            Some(lod) => [lod; W],
            None => {
                let mut rho = [0.0f32; W];
                for j in 0..W {
                    let id = inv_d[j];
                    let at = |v: &[f32; 3]| (l[0][j] * v[0] + l[1][j] * v[1] + l[2][j] * v[2]) * id;
                    let (s, tt) = (at(&vs), at(&vt));
                    let grad = |dn: f32, a: f32, dg: f32| (dn - a * dg) * id;
                    rho[j] = footprint(
                        (grad(dsx, s, ddx) * w, grad(dtx, tt, ddx) * h),
                        (grad(dsy, s, ddy) * w, grad(dty, tt, ddy) * h),
                    );
                }
                let first = rho[0].to_bits();
                let mut differ = false;
                for (j, r) in rho.iter().enumerate() {
                    differ |= (j < n) & (r.to_bits() != first);
                }
                if differ {
                    let mut lod = [0.0f32; W];
                    for j in 0..W {
                        lod[j] = lod_of(rho[j]);
                    }
                    lod
                } else {
                    [memo.lod(rho[0]); W]
                }
            }
        };
        push_row(col, lod, n);
    }
}

/// `0, 1, 2, ...` in f64: the steps of a row's lanes.
const STEPS: [f64; TILE as usize] = {
    let mut s = [0.0; TILE as usize];
    let mut j = 0;
    while j < s.len() {
        s[j] = j as f64;
        j += 1;
    }
    s
};

/// The barycentrics of pixels `(x0 + j, y)`, `j < W`: [`Tri::barycentrics`] of the edge
/// functions at `x0` plus `j` steps. Those are exact integers, so while they stay below
/// `2^53` they are exact in f64 as well, and stepping them there gives the same values
/// (a band compiled without AVX-512 DQ converted each i64 lane alone: that conversion
/// was a third of the peer mip case's band). Each edge's row is its own loop over the
/// lanes ([`barycentric_row`]): written as one loop over the three edges, LLVM
/// vectorised it across the edges and stored the lanes with 32 scatters a span.
#[inline(always)]
fn lane_barycentrics<const W: usize>(t: &Tri, x0: u32, y: u32) -> [[f32; W]; 3] {
    let e0 = t.edges(x0, y);
    let step = t.edge_steps();
    let bound = |i: usize| {
        e0[i]
            .unsigned_abs()
            .checked_add(step[i].unsigned_abs().checked_mul(W as u64)?)
    };
    if (0..3).all(|i| bound(i).is_some_and(|b| b < 1u64 << 53)) {
        let r = t.inv_area;
        [
            barycentric_row::<W>(e0[0] as f64, step[0] as f64, r),
            barycentric_row::<W>(e0[1] as f64, step[1] as f64, r),
            barycentric_row::<W>(e0[2] as f64, step[2] as f64, r),
        ]
    } else {
        let mut l = [[0.0f32; W]; 3];
        for j in 0..W {
            let e = std::array::from_fn(|i| e0[i] + step[i] * j as i64);
            for (li, b) in l.iter_mut().zip(t.barycentrics(&e)) {
                li[j] = b;
            }
        }
        l
    }
}

/// `(e + s j) r` rounded to f32 for every lane `j` of a row.
#[inline(always)]
fn barycentric_row<const W: usize>(e: f64, s: f64, r: f64) -> [f32; W] {
    let mut row = [0.0f32; W];
    for (b, &j) in row.iter_mut().zip(&STEPS) {
        *b = ((e + s * j) * r) as f32;
    }
    row
}

/// `max(hypot(a, b), hypot(c, d))` of `((a, b), (c, d))`, [`hypot`]'s values with one
/// square root: the root of the larger sum of squares (f64, where the squares of f32s
/// are exact), rounded once. `f32::max` ignores a NaN, so a NaN sum loses to the other
/// (both NaN: NaN); an infinite component makes its sum infinite, as in [`hypot`].
#[inline(always)]
fn footprint((a, b): (f32, f32), (c, d): (f32, f32)) -> f32 {
    let sum = |x: f32, y: f32| {
        let (p, q) = (x as f64, y as f64);
        if x.is_infinite() || y.is_infinite() {
            f64::INFINITY
        } else {
            p * p + q * q
        }
    };
    sum(a, b).max(sum(c, d)).sqrt() as f32
}

/// `sqrt(x^2 + y^2)`, rounded once from f64 (the squares of f32s are exact there, the sum
/// and the root round far below an f32 ulp): infinite when either is, NaN when either is
/// NaN and neither infinite (as C's `hypot`). [`footprint`] takes the larger of two.
#[cfg(test)]
fn hypot(x: f32, y: f32) -> f32 {
    let (a, b) = (x as f64, y as f64);
    let r = (a * a + b * b).sqrt() as f32;
    if x.is_infinite() || y.is_infinite() {
        f32::INFINITY
    } else {
        r
    }
}

/// `log2(x)` of an f32, computed in f64 and rounded once: `-inf` at 0, NaN below 0 or at
/// NaN, `+inf` at `+inf`. Branch-free so that lanes vectorise: `x = m 2^e` with
/// `m` in `[sqrt(1/2), sqrt(2))`, and `ln m = 2 atanh(z)`, `z = (m - 1) / (m + 1)`, `|z| <=
/// 0.1716`, by its series to `z^17` (the first term left out is below `1e-15` of the sum).
#[inline(always)]
fn log2(x: f32) -> f32 {
    const SQRT2: f64 = std::f64::consts::SQRT_2;
    // Subnormal f32s are normal f64s, so the exponent field is the whole exponent.
    let bits = (x as f64).to_bits();
    let e = ((bits >> 52) & 0x7ff) as i64 - 1023;
    let m = f64::from_bits((bits & 0x000f_ffff_ffff_ffff) | 0x3ff0_0000_0000_0000);
    let big = m > SQRT2;
    let (m, e) = if big { (m * 0.5, e + 1) } else { (m, e) };
    let z = (m - 1.0) / (m + 1.0);
    let z2 = z * z;
    let p = 1.0 / 3.0
        + z2 * (1.0 / 5.0
            + z2 * (1.0 / 7.0
                + z2 * (1.0 / 9.0
                    + z2 * (1.0 / 11.0 + z2 * (1.0 / 13.0 + z2 * (1.0 / 15.0 + z2 / 17.0))))));
    let ln_m = 2.0 * z + 2.0 * z * z2 * p;
    let r = (e as f64 + ln_m * std::f64::consts::LOG2_E) as f32;
    if x > 0.0 && x < f32::INFINITY {
        r
    } else if x == 0.0 {
        f32::NEG_INFINITY
    } else if x == f32::INFINITY {
        f32::INFINITY
    } else {
        f32::NAN
    }
}

#[cfg(test)]
mod tests {
    use super::{footprint, hypot, lod_of, log2, push_lods, LodGradients, LogMemo};
    use crate::batch::FragmentBatch;
    use crate::engine::{ShadeEngine, ShadeError};
    use crate::needs::Needs;
    use crate::raster::setup::{setup, ClipVertex, Tri};
    use crate::raster::RasterMaterial;
    use glam::Vec4;

    /// The level of detail as it was first made vectorisable (session 6): barycentrics
    /// from the i64 edge functions, two [`hypot`]s, a [`log2`] per lane. [`push_lods`]
    /// must give these bits.
    fn reference_lods(t: &Tri, mat: &RasterMaterial, x0: u32, y: u32, n: usize) -> Vec<f32> {
        let e0 = t.edges(x0, y);
        let step = t.edge_steps();
        let LodGradients { dlx, dly, ddx, ddy } = LodGradients::of(t);
        let stride = mat.layout.stride;
        let mut out = Vec::new();
        for &(_, set, w, h) in &mat.lod_textures {
            let off = mat.layout.coord_offset(set).unwrap();
            let vary = |o: usize| [t.vary[o], t.vary[stride + o], t.vary[2 * stride + o]];
            let dot = |g: &[f32; 3], v: &[f32; 3]| g[0] * v[0] + g[1] * v[1] + g[2] * v[2];
            let (vs, vt) = (vary(off), vary(off + 1));
            let (dsx, dtx) = (dot(&dlx, &vs), dot(&dlx, &vt));
            let (dsy, dty) = (dot(&dly, &vs), dot(&dly, &vt));
            let (w, h) = (w as f32, h as f32);
            for j in 0..n {
                let e = std::array::from_fn(|i| e0[i] + step[i] * j as i64);
                let b = t.barycentrics(&e);
                let d = b[0] * t.inv_w[0] + b[1] * t.inv_w[1] + b[2] * t.inv_w[2];
                let id = if d.is_finite() && d != 0.0 {
                    1.0 / d
                } else {
                    0.0
                };
                let at = |v: &[f32; 3]| (b[0] * v[0] + b[1] * v[1] + b[2] * v[2]) * id;
                let (s, tt) = (at(&vs), at(&vt));
                let grad = |dn: f32, a: f32, dg: f32| (dn - a * dg) * id;
                let rho_x = hypot(grad(dsx, s, ddx) * w, grad(dtx, tt, ddx) * h);
                let rho_y = hypot(grad(dsy, s, ddy) * w, grad(dty, tt, ddy) * h);
                let v = log2(rho_x.max(rho_y));
                out.push(if v.is_nan() { 0.0 } else { v });
            }
        }
        out
    }

    /// How many compiled copies of [`push_lods`] this CPU runs: portable, then AVX2, then
    /// AVX-512F (the band's copies, [`crate::raster::tile`]).
    fn available_copies() -> usize {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                return 3;
            }
            if std::arch::is_x86_feature_detected!("avx2") {
                return 2;
            }
        }
        1
    }

    /// [`push_lods`] with rows of `w` lanes, compiled as copy `copy` of
    /// [`available_copies`].
    #[allow(clippy::too_many_arguments)]
    fn lods_in(
        copy: usize,
        w: usize,
        b: &mut FragmentBatch,
        t: &Tri,
        mat: &RasterMaterial,
        memo: &mut [LogMemo],
        x: u32,
        y: u32,
        n: usize,
    ) {
        fn portable(
            w: usize,
            b: &mut FragmentBatch,
            t: &Tri,
            mat: &RasterMaterial,
            memo: &mut [LogMemo],
            (x, y, n): (u32, u32, usize),
        ) {
            match w {
                8 => push_lods::<8>(b, t, mat, memo, x, y, n),
                16 => push_lods::<16>(b, t, mat, memo, x, y, n),
                _ => push_lods::<32>(b, t, mat, memo, x, y, n),
            }
        }
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        fn avx2(
            w: usize,
            b: &mut FragmentBatch,
            t: &Tri,
            mat: &RasterMaterial,
            memo: &mut [LogMemo],
            at: (u32, u32, usize),
        ) {
            portable(w, b, t, mat, memo, at)
        }
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx512f")]
        fn avx512(
            w: usize,
            b: &mut FragmentBatch,
            t: &Tri,
            mat: &RasterMaterial,
            memo: &mut [LogMemo],
            at: (u32, u32, usize),
        ) {
            portable(w, b, t, mat, memo, at)
        }
        let at = (x, y, n);
        match copy {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `available_copies` found AVX2.
            1 => unsafe { avx2(w, b, t, mat, memo, at) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `available_copies` found AVX-512F.
            2 => unsafe { avx512(w, b, t, mat, memo, at) },
            _ => portable(w, b, t, mat, memo, at),
        }
    }

    struct Nothing;
    impl ShadeEngine for Nothing {
        fn shade(&self, _: &FragmentBatch, _: &mut [[f32; 4]]) -> Result<(), ShadeError> {
            Ok(())
        }
    }

    /// Triangles of every kind the LOD meets: perspective (w from 1 to 4), affine and
    /// screen-aligned ones (one LOD per span), slivers, degenerate texture maps (rho 0:
    /// LOD -inf), huge and non-finite varyings (rho inf or NaN), two textures of
    /// different sizes; every span of every row, at every width the band uses.
    #[test]
    fn lods_are_the_reference_bits() {
        let needs = Needs {
            coord_sets: vec![0, 1],
            lod: vec![(texshade_vm::TexId(0), 0), (texshade_vm::TexId(1), 1)],
            ..Needs::default()
        };
        let layout = needs.layout();
        let mat = RasterMaterial {
            engine: &Nothing,
            needs: &needs,
            layout: &layout,
            textures: 2,
            lod_textures: vec![(0, 0, 1024, 1024), (1, 1, 300, 7)],
        };
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 40) as f32 / (1u64 << 24) as f32
        };
        let (width, height) = (96u32, 64u32);
        let (mut spans, mut uniform_spans, mut affine) = (0, 0, 0);
        let copies = 0..available_copies();
        let mut memos = vec![[LogMemo::default(); 2]; 9];
        for k in 0..60 {
            let mut vs = Vec::new();
            for v in 0..3 {
                let cw = if k % 3 == 0 { 1.0 + 3.0 * next() } else { 1.0 };
                let p = Vec4::new(next() * 2.6 - 1.3, next() * 2.6 - 1.3, next() - 0.5, 1.0);
                let mut vary: Vec<f32> = (0..8).map(|_| next() * 8.0 - 2.0).collect();
                match k % 10 {
                    // Screen-aligned: coordinates affine in x and y.
                    1 | 2 => {
                        vary[0] = 9.0 * (p.x + 1.0) / 2.0;
                        vary[1] = 9.0 * (p.y + 1.0) / 2.0;
                    }
                    // A constant coordinate set: rho 0.
                    4 => vary[4..8].fill(0.5),
                    // Huge and non-finite values.
                    5 => vary[0] = 3e38 * (v as f32 - 1.0),
                    7 if v == 1 => vary[5] = f32::INFINITY,
                    8 if v == 2 => vary[4] = f32::NAN,
                    _ => {}
                }
                vs.push(ClipVertex {
                    pos: Vec4::new(p.x * cw, p.y * cw, p.z * cw, cw),
                    vary,
                });
            }
            let Some(t) = setup([&vs[0], &vs[1], &vs[2]], width, height, 0) else {
                continue;
            };
            let g = LodGradients::of(&t);
            affine += usize::from(g.ddx == 0.0 && g.ddy == 0.0);
            for y in t.bbox[1]..=t.bbox[3] {
                let (x0, x1) = (t.bbox[0], t.bbox[2]);
                let mut x = x0;
                while x <= x1 {
                    let n = ((x1 - x + 1) as usize).min(32);
                    let want = reference_lods(&t, &mat, x, y, n);
                    // Each copy and width keeps its memos from span to span and from
                    // triangle to triangle, as a band does.
                    let mut got = |copy: usize, w: usize| {
                        let mut b = FragmentBatch::with_needs(&needs, 2, 64);
                        let memo = &mut memos[copy * 3 + w / 16];
                        lods_in(copy, w, &mut b, &t, &mat, memo, x, y, n.min(w));
                        let col = |i: usize| b.lod[i].clone().unwrap();
                        [col(0), col(1)].concat()
                    };
                    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                    for copy in copies.clone() {
                        assert_eq!(
                            bits(&got(copy, 32)),
                            bits(&want),
                            "copy {copy}, triangle {k}, ({x}, {y})"
                        );
                        for w in [8, 16] {
                            let m = n.min(w);
                            let want_w: Vec<f32> = [&want[..m], &want[n..n + m]].concat();
                            assert_eq!(
                                bits(&got(copy, w)),
                                bits(&want_w),
                                "copy {copy}, W {w}, triangle {k}"
                            );
                        }
                    }
                    spans += 1;
                    uniform_spans += usize::from(want[..n].iter().all(|v| *v == want[0]));
                    x += 32;
                }
            }
        }
        // Both branches ran: spans of one LOD and spans of many.
        assert!(spans > 500 && uniform_spans > 50 && spans - uniform_spans > 200);
        assert!(affine >= 5, "{affine} affine triangles");
        eprintln!("{spans} spans, {uniform_spans} with one LOD, {affine} affine triangles");
    }

    #[test]
    fn footprint_is_the_larger_hypot() {
        let special = [
            0.0,
            -0.0,
            1e-45,
            3.0,
            -4.0,
            1.8e19,
            3.4e38,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::NAN,
        ];
        let xs: Vec<f32> = sweep()
            .step_by(997)
            .chain(special)
            .flat_map(|x| [x, -x * 0.75])
            .collect();
        for (i, &a) in xs.iter().enumerate() {
            let (b, c, d) = (
                xs[(i * 7 + 3) % xs.len()],
                xs[(i * 13 + 5) % xs.len()],
                xs[(i * 31 + 1) % xs.len()],
            );
            let want = hypot(a, b).max(hypot(c, d));
            let got = footprint((a, b), (c, d));
            assert_eq!(
                got.to_bits(),
                want.to_bits(),
                "({a:e}, {b:e}), ({c:e}, {d:e})"
            );
        }
        for &a in &special {
            for &b in &special {
                for &c in &special {
                    let want = hypot(a, b).max(hypot(c, 2.0));
                    let got = footprint((a, b), (c, 2.0));
                    assert_eq!(got.to_bits(), want.to_bits(), "({a:e}, {b:e}), ({c:e}, 2)");
                }
            }
        }
    }

    /// Bit patterns spread over every exponent (a multiplicative hash of the index).
    fn sweep() -> impl Iterator<Item = f32> {
        (0u32..400_000).map(|i| f32::from_bits(i.wrapping_mul(0x9E37_79B9) >> 1))
    }

    #[test]
    fn log2_is_the_f64_logarithm_rounded_once() {
        let mut libm_differs = 0;
        for x in sweep().filter(|x| x.is_finite() && *x > 0.0) {
            let want = (x as f64).log2() as f32;
            assert_eq!(log2(x).to_bits(), want.to_bits(), "log2({x:e})");
            libm_differs += usize::from(x.log2() != want);
        }
        // The platform's log2f is within an ulp of it; this one does not depend on it.
        eprintln!("log2f differs from the rounded f64 logarithm at {libm_differs} inputs");
        assert_eq!(log2(0.0), f32::NEG_INFINITY);
        assert_eq!(log2(-0.0), f32::NEG_INFINITY);
        assert_eq!(log2(f32::INFINITY), f32::INFINITY);
        assert!(log2(-1.0).is_nan() && log2(f32::NAN).is_nan());
        assert!(log2(f32::NEG_INFINITY).is_nan());
        for k in -149..128 {
            assert_eq!(log2((k as f64).exp2() as f32), k as f32, "2^{k}");
        }
    }

    #[test]
    fn a_memo_gives_the_level_of_each_footprint() {
        let mut memo = LogMemo::default();
        let rhos = [
            1.0,
            1.0,
            2.0,
            2.0,
            0.5,
            1.0,
            f32::NAN,
            f32::NAN,
            -1.0,
            0.0,
            -0.0,
            f32::INFINITY,
            3.0,
            1.0,
        ];
        for rho in rhos.into_iter().chain(sweep().step_by(4001)) {
            assert_eq!(memo.lod(rho).to_bits(), lod_of(rho).to_bits(), "{rho:e}");
        }
        let xs: Vec<f32> = rhos.into_iter().chain(sweep().step_by(7919)).collect();
        let mut memo = LogMemo::default();
        for (i, &a) in xs.iter().enumerate() {
            // Repeats and changes of one component at a time, and the zeros first.
            let b = xs[(i / 3) % xs.len()];
            let (c, d) = if i % 5 == 0 {
                (0.0, -0.0)
            } else {
                (a * 0.5, b)
            };
            for (x, y) in [((0.0, 0.0), (0.0, 0.0)), ((a, b), (c, d)), ((a, b), (c, d))] {
                let want = lod_of(footprint(x, y));
                let got = memo.lod_of_gradients(x, y);
                assert_eq!(got.to_bits(), want.to_bits(), "{x:?}, {y:?}");
            }
        }
    }

    #[test]
    fn hypot_is_c_hypot() {
        let xs: Vec<f32> = sweep().step_by(97).collect();
        for (i, &x) in xs.iter().enumerate() {
            let y = xs[(i * 7 + 3) % xs.len()];
            let want = ((x as f64).powi(2) + (y as f64).powi(2)).sqrt() as f32;
            let got = hypot(x, y);
            if x.is_infinite() || y.is_infinite() {
                assert_eq!(got, f32::INFINITY);
            } else if x.is_nan() || y.is_nan() {
                assert!(got.is_nan());
            } else {
                assert_eq!(got.to_bits(), want.to_bits(), "hypot({x:e}, {y:e})");
                assert_eq!(
                    got.to_bits(),
                    x.hypot(y).to_bits(),
                    "libm hypotf({x:e}, {y:e})"
                );
            }
        }
        assert_eq!(hypot(f32::INFINITY, f32::NAN), f32::INFINITY);
        assert_eq!(hypot(f32::NAN, f32::NEG_INFINITY), f32::INFINITY);
        assert_eq!(hypot(3.0, 4.0), 5.0);
    }
}
