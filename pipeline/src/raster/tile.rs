//! Shading one band (a row of tiles): visibility per tile, then the visible runs of
//! pixels gathered into per-material batches that are shaded [`FLUSH`] fragments at a
//! time and quantised straight into the band's rows of the framebuffer.
//!
//! # Invariants
//!
//! * A batch holds whole VM batches ([`FLUSH`] is a multiple of [`BATCH`]) until the band
//!   ends: runs are cut where a batch fills, and the cut pieces are interpolated as parts
//!   of the same span ([`Span::j0`]), so the fragments and their values are exactly those
//!   of one batch per tile, only in fewer, fuller engine calls.
//! * Every pixel a batch row came from is recorded as a place in the band; the engine's
//!   colours go there (RGBA8 by [`quantise_into`], and f32 when kept) and nowhere else, so
//!   no per-tile colour buffer, coverage mask or scatter list exists.
//! * Every pixel of the band's rows is written exactly once: shaded, or the clear colour
//!   where the tile has no visible triangle (its unowned runs, and whole tiles with no
//!   triangle). No pixel is read, so a framebuffer kept from the previous frame needs no
//!   clear ([`super::draw_into`]).
//! * Depth and owner are per tile; nothing else is cleared (engines write every entry of
//!   `out`, as [`ShadeEngine::shade`] requires).

use texshade_vm::exec::{Isa, BATCH};

use super::setup::Tri;
use super::span::{linear, Column, Fill, Row, Span};
use super::{RasterMaterial, TILE};
use crate::engine::{ShadeEngine, ShadeError};
use crate::framebuffer::{quantise, quantise_into};

/// Fragments per engine call. Measured on fig2 at 2048x2048 (see the module docs of
/// [`super`]): a whole tile (8 VM batches) per call left the columns of a tile (tens of
/// KB) out of L1 by the time the VM read them; 2 VM batches keep them there.
pub(super) const FLUSH: usize = 2 * BATCH;

/// What every band of a frame reads.
pub(super) struct Frame<'a> {
    pub(super) width: u32,
    pub(super) height: u32,
    pub(super) tiles_x: u32,
    /// Per band, the triangles whose bounds touch it, in submission order.
    pub(super) bands: &'a [Vec<u32>],
    pub(super) tris: &'a [Tri],
    pub(super) materials: &'a [RasterMaterial<'a>],
    /// Per material: whether its engine reads the window position columns.
    pub(super) window: &'a [bool],
    /// Per material: the columns its batches hold ([`super::span::columns`]).
    pub(super) columns: &'a [Vec<Column>],
    /// Per rendering thread, the engine of each material, when not `materials`' own
    /// ([`super::draw_into`]).
    pub(super) per_thread: &'a [Vec<&'a dyn ShadeEngine>],
}

/// The rows of the framebuffer one band writes (row 0 = window row `y0`), and the colour
/// of its pixels no triangle covers. Their old contents are never read: the band writes
/// every pixel once (a kept framebuffer holds the previous frame).
pub(super) struct BandTarget<'a> {
    pub(super) y0: u32,
    pub(super) clear: [f32; 4],
    pub(super) rgba8: &'a mut [[u8; 4]],
    pub(super) rgba32f: Option<&'a mut [[f32; 4]]>,
}

impl BandTarget<'_> {
    /// Set `len` pixels from `(x, y)` (window coordinates) of a band `band_w` wide to the
    /// clear colour.
    #[inline(always)]
    fn clear(&mut self, band_w: usize, x: u32, y: u32, len: usize) {
        let at = (y - self.y0) as usize * band_w + x as usize;
        if let Some(p) = self.rgba8.get_mut(at..at + len) {
            p.fill(self.clear.map(quantise));
        }
        if let Some(p) = self.rgba32f.as_mut().and_then(|f| f.get_mut(at..at + len)) {
            p.fill(self.clear);
        }
    }
}

struct TileRect {
    x0: u32,
    y0: u32,
    w: u32,
    h: u32,
}

/// Visible pixels `(x .. x + len, y)` of triangle `tri`: a run of one row of a tile.
#[derive(Clone, Copy, Debug)]
struct Run {
    tri: u32,
    x: u32,
    y: u32,
    len: u32,
}

/// One material's batch being filled, and for each of its spans in order the index of
/// its first pixel in the band and its length.
struct Pending {
    fill: Fill,
    places: Vec<(usize, usize)>,
}

/// A band's working memory.
struct BandScratch {
    depth: Vec<f32>,
    owner: Vec<u32>,
    runs: Vec<Run>,
    pending: Vec<Pending>,
    out: Vec<[f32; 4]>,
}

impl BandScratch {
    fn new(materials: &[RasterMaterial], columns: &[Vec<Column>]) -> BandScratch {
        let n = (TILE * TILE) as usize;
        BandScratch {
            depth: Vec::with_capacity(n),
            owner: Vec::with_capacity(n),
            runs: Vec::with_capacity(2 * TILE as usize),
            pending: materials
                .iter()
                .enumerate()
                .map(|(m, mat)| Pending {
                    // A row past the batch's end: `span` stores whole rows.
                    fill: Fill::new(
                        mat,
                        columns.get(m).map_or(&[][..], Vec::as_slice),
                        FLUSH + TILE as usize,
                    ),
                    places: Vec::with_capacity(FLUSH),
                })
                .collect(),
            out: vec![[0.0; 4]; FLUSH],
        }
    }
}

/// The copy of the band loop to run: the VM's choice ([`Isa::detect`]: AVX-512F, else
/// AVX2, else portable); [`shade_band`] runs any available one. Measured on fig2 at
/// 2048x2048, one thread, CPU time of `texshade bench --frames 6` (`perf stat -e
/// task-clock`), 4 interleaved rounds at load ~11 with the band's copy forced: AVX-512
/// 973-1122 ms, AVX2 998-1181, portable 1080-1324: the two wide copies are within the
/// noise of each other, the portable one ~12 % slower.
pub(super) fn band_isa() -> Isa {
    Isa::detect()
}

/// Shade band `ty` of `frame` into `target`; returns the fragments shaded. `isa` picks
/// the compiled copy of the loop (all give the same bits; one this CPU lacks runs the
/// portable copy).
pub(super) fn shade_band(
    isa: Isa,
    frame: &Frame,
    ty: u32,
    target: BandTarget,
) -> Result<u64, ShadeError> {
    match isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU has AVX2 (checked by `available`).
        Isa::Avx2 if isa.available() => unsafe { band_avx2(frame, ty, target) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: the CPU has AVX-512F (checked by `available`).
        Isa::Avx512 if isa.available() => unsafe { band_avx512(frame, ty, target) },
        _ => band(frame, ty, target),
    }
}

/// The band loop compiled for AVX2. No "fma" feature, and Rust never contracts `a * b +
/// c`, so every value is the same IEEE operations as the portable copy.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn band_avx2(frame: &Frame, ty: u32, target: BandTarget) -> Result<u64, ShadeError> {
    band(frame, ty, target)
}

/// The band loop compiled for AVX-512F (no contraction either).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn band_avx512(frame: &Frame, ty: u32, target: BandTarget) -> Result<u64, ShadeError> {
    band(frame, ty, target)
}

#[inline(always)]
fn band(frame: &Frame, ty: u32, mut target: BandTarget) -> Result<u64, ShadeError> {
    let mut s = BandScratch::new(frame.materials, frame.columns);
    // This thread's engines: its copies when there are, else the materials' own.
    let mine = match frame.per_thread.len() {
        0 => None,
        n => frame
            .per_thread
            .get(rayon::current_thread_index().unwrap_or(0) % n),
    };
    let engines: Vec<&dyn ShadeEngine> = frame
        .materials
        .iter()
        .enumerate()
        .map(|(m, mat)| mine.and_then(|e| e.get(m).copied()).unwrap_or(mat.engine))
        .collect();
    let mut fragments = 0;
    let band_w = frame.width as usize;
    // The band's triangles binned into its tiles, in submission order.
    let mut bins: Vec<Vec<u32>> = vec![Vec::new(); frame.tiles_x as usize];
    for &i in frame.bands.get(ty as usize).map_or(&[][..], Vec::as_slice) {
        let Some(t) = frame.tris.get(i as usize) else {
            continue;
        };
        for tx in t.bbox[0] / TILE..=t.bbox[2] / TILE {
            if let Some(bin) = bins.get_mut(tx as usize) {
                bin.push(i);
            }
        }
    }
    for tx in 0..frame.tiles_x {
        let rect = TileRect {
            x0: tx * TILE,
            y0: ty * TILE,
            w: TILE.min(frame.width - tx * TILE),
            h: TILE.min(frame.height - ty * TILE),
        };
        let bin = bins.get(tx as usize).map_or(&[][..], Vec::as_slice);
        if bin.is_empty() {
            for y in rect.y0..rect.y0 + rect.h {
                target.clear(band_w, rect.x0, y, rect.w as usize);
            }
            continue;
        }
        match covering(&rect, bin, frame.tris) {
            Some(tri) => whole_rows(&rect, tri, &mut s.runs),
            None => {
                visibility(&rect, bin, frame.tris, &mut s.depth, &mut s.owner);
                runs(&rect, &s.owner, &mut s.runs);
            }
        }
        for run in &s.runs {
            if run.tri == u32::MAX {
                target.clear(band_w, run.x, run.y, run.len as usize);
                continue;
            }
            let Some(t) = frame.tris.get(run.tri as usize) else {
                continue;
            };
            let (Some(mat), Some(pend), Some(&engine)) = (
                frame.materials.get(t.material),
                s.pending.get_mut(t.material),
                engines.get(t.material),
            ) else {
                continue;
            };
            let window = frame.window.get(t.material).copied().unwrap_or(true);
            let at = (run.y - target.y0) as usize * band_w + run.x as usize;
            let mut j0 = 0;
            while j0 < run.len {
                let n = (FLUSH - pend.fill.len()).min((run.len - j0) as usize) as u32;
                let span = Span {
                    x: run.x,
                    y: run.y,
                    j0,
                    n,
                };
                pend.fill.push_span(t, mat, window, span);
                pend.places.push((at + j0 as usize, n as usize));
                j0 += n;
                if pend.fill.len() >= FLUSH {
                    fragments += flush(pend, engine, &mut s.out, &mut target)?;
                }
            }
        }
    }
    for (pend, &engine) in s.pending.iter_mut().zip(&engines) {
        if pend.fill.len() > 0 {
            fragments += flush(pend, engine, &mut s.out, &mut target)?;
        }
    }
    Ok(fragments)
}

/// The one triangle of `bin` that owns every pixel of the tile, where the depth test and
/// the run scan would find exactly that: it covers every pixel (each edge passes at the
/// tile's four corner pixels, so at every pixel: an edge function is affine and the test
/// exact), every pixel's depth passes against the cleared buffer (`clamp(z) < 1`, with
/// `z` the row values [`visibility`] computes, NaN failing as there), and every other
/// triangle of the bin misses the tile (no pixel inside its bounds and all its edges).
/// Then [`visibility`] would leave that owner in every pixel and [`runs`] one run per row,
/// so [`whole_rows`] gives the same runs without either pass: on the full-screen quads of
/// the peer cases the two were a quarter (fig2) to a third (cube) of the band's
/// instructions. `None`: take the general path.
#[inline(always)]
fn covering(rect: &TileRect, bin: &[u32], tris: &[Tri]) -> Option<u32> {
    let (x1, y1) = (rect.x0 + rect.w - 1, rect.y0 + rect.h - 1);
    let corners = [(rect.x0, rect.y0), (x1, rect.y0), (rect.x0, y1), (x1, y1)];
    // Per edge, the least and the largest of `e + bias` over the tile's corners.
    let range = |t: &Tri| {
        let mut lo = [i64::MAX; 3];
        let mut hi = [i64::MIN; 3];
        for &(x, y) in &corners {
            let e = t.edges(x, y);
            for i in 0..3 {
                let v = e[i].saturating_add(t.bias[i]);
                lo[i] = lo[i].min(v);
                hi[i] = hi[i].max(v);
            }
        }
        (lo, hi)
    };
    let mut owner = None;
    for &ti in bin {
        let t = tris.get(ti as usize)?;
        let apart = t.bbox[0] > x1 || t.bbox[2] < rect.x0 || t.bbox[1] > y1 || t.bbox[3] < rect.y0;
        if apart {
            continue;
        }
        let (lo, hi) = range(t);
        if hi.iter().any(|&h| h <= 0) {
            continue;
        }
        let within =
            t.bbox[0] <= rect.x0 && t.bbox[2] >= x1 && t.bbox[1] <= rect.y0 && t.bbox[3] >= y1;
        if owner.is_some() || !within || lo.iter().any(|&l| l <= 0) {
            return None;
        }
        owner = Some(ti);
    }
    let ti = owner?;
    let t = tris.get(ti as usize)?;
    for y in rect.y0..=y1 {
        let z = linear(t.zplane.at(t.origin, rect.x0, y), 0);
        let mut pass = true;
        for (i, &z) in z.iter().enumerate() {
            pass &= (i >= rect.w as usize) | (z.clamp(0.0, 1.0) < 1.0);
        }
        if !pass {
            return None;
        }
    }
    Some(ti)
}

/// The runs of a tile that triangle `tri` owns whole ([`covering`]): one per row, in the
/// order [`runs`] gives them.
#[inline(always)]
fn whole_rows(rect: &TileRect, tri: u32, runs: &mut Vec<Run>) {
    runs.clear();
    runs.extend((rect.y0..rect.y0 + rect.h).map(|y| Run {
        tri,
        x: rect.x0,
        y,
        len: rect.w,
    }));
}

/// Depth-test the tile's triangles in submission order, keeping the winner per pixel in
/// `owner` (`u32::MAX`: none). Each row of a triangle is its exact span ([`Tri::row_span`]).
/// Both buffers have rows of [`TILE`] pixels whatever the tile's width (the lanes past it
/// are never inside a span), so every row is tested and scanned at one fixed width.
#[inline(always)]
fn visibility(
    rect: &TileRect,
    bin: &[u32],
    tris: &[Tri],
    depth: &mut Vec<f32>,
    owner: &mut Vec<u32>,
) {
    let n = (TILE * rect.h) as usize;
    depth.clear();
    depth.resize(n, 1.0);
    owner.clear();
    owner.resize(n, u32::MAX);
    let (depth_rows, owner_rows) = (depth.as_chunks_mut().0, owner.as_chunks_mut().0);
    for &ti in bin {
        let Some(t) = tris.get(ti as usize) else {
            continue;
        };
        let (x0, x1) = (t.bbox[0].max(rect.x0), t.bbox[2].min(rect.x0 + rect.w - 1));
        if x0 > x1 {
            continue;
        }
        let step = t.edge_steps();
        for y in t.bbox[1].max(rect.y0)..=t.bbox[3].min(rect.y0 + rect.h - 1) {
            let Some((a, b)) = t.row_span(t.edges(x0, y), step, x1 - x0) else {
                continue;
            };
            let r = (y - rect.y0) as usize;
            if let (Some(d), Some(o)) = (depth_rows.get_mut(r), owner_rows.get_mut(r)) {
                let z = linear(t.zplane.at(t.origin, x0, y), -((x0 - rect.x0) as i32));
                let lo = (x0 - rect.x0 + a) as usize;
                depth_test(d, o, &z, lo..lo + (b - a) as usize + 1, ti);
            }
        }
    }
}

/// The `less` test of `clamp(z)` against `depth` for the lanes in `inside`, recording
/// `tri` where it passes; over the whole row, without branches, so that it vectorises.
/// `z` lane `i` is the plane at tile column `i` (its `j` counted from where the old
/// per-span loop started, so the values are that loop's).
#[inline(always)]
fn depth_test(
    depth: &mut Row,
    owner: &mut [u32; TILE as usize],
    z: &Row,
    inside: std::ops::Range<usize>,
    tri: u32,
) {
    for (i, ((d, o), &z)) in depth.iter_mut().zip(owner.iter_mut()).zip(z).enumerate() {
        let z = z.clamp(0.0, 1.0);
        let pass = inside.contains(&i) & (z < *d);
        *d = if pass { z } else { *d };
        *o = if pass { tri } else { *o };
    }
}

/// The runs of equal owners of each row of the tile, in raster order, the unowned ones
/// (`tri` `u32::MAX`: the clear colour's) cut at the tile's width (the padding lanes past
/// it are unowned, so no owned run reaches into them). A row's run starts are the bits of
/// a mask built without branches (so that it vectorises), then walked.
#[inline(always)]
fn runs(rect: &TileRect, owner: &[u32], runs: &mut Vec<Run>) {
    const _: () = assert!(TILE <= 32, "a row's run starts are the bits of a u32");
    runs.clear();
    for (r, row) in owner.as_chunks::<{ TILE as usize }>().0.iter().enumerate() {
        let mut starts = 1u32;
        for i in 1..TILE as usize {
            starts |= u32::from(row[i] != row[i - 1]) << i;
        }
        while starts != 0 {
            let k = starts.trailing_zeros();
            starts &= starts - 1;
            let end = if starts == 0 {
                TILE
            } else {
                starts.trailing_zeros()
            };
            let Some(&o) = row.get(k as usize) else {
                break;
            };
            let end = if o == u32::MAX { end.min(rect.w) } else { end };
            if k < end {
                runs.push(Run {
                    tri: o,
                    x: rect.x0 + k,
                    y: rect.y0 + r as u32,
                    len: end - k,
                });
            }
        }
    }
}

/// Shade `pend`'s batch and put its colours at their places; empties `pend`.
#[inline(always)]
fn flush(
    pend: &mut Pending,
    engine: &dyn ShadeEngine,
    out: &mut [[f32; 4]],
    target: &mut BandTarget,
) -> Result<u64, ShadeError> {
    let n = pend.fill.len();
    let Some(out) = out.get_mut(..n) else {
        return Err(ShadeError::Batch {
            fragments: n,
            most: FLUSH,
        });
    };
    engine.shade(pend.fill.batch(), out)?;
    let mut k = 0;
    for &(at, len) in &pend.places {
        let rows = k..k + len;
        k += len;
        let (Some(src), Some(dst)) = (out.get(rows), target.rgba8.get_mut(at..at + len)) else {
            continue;
        };
        quantise_into(src, dst);
        if let Some(f) = target
            .rgba32f
            .as_mut()
            .and_then(|f| f.get_mut(at..at + len))
        {
            f.copy_from_slice(src);
        }
    }
    pend.fill.clear();
    pend.places.clear();
    Ok(n as u64)
}

#[cfg(test)]
mod tests {
    use super::super::setup::{setup, ClipVertex};
    use super::*;
    use glam::Vec4;

    /// Wherever [`covering`] names an owner, its runs are the ones the depth test and the
    /// run scan give: pseudo-random sets of big and small triangles (some covering whole
    /// tiles, depths inside, outside and at the far plane), on a screen whose last tiles
    /// are partial.
    #[test]
    fn a_covering_triangle_gives_the_general_runs() {
        let (w, h) = (80u32, 70u32);
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut next = |m: u32| {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 33) % m as u64) as u32
        };
        let (mut fast, mut general, mut fell_back) = (0, 0, 0);
        for _ in 0..300 {
            let count = 1 + next(3) as usize;
            let tris: Vec<Tri> = (0..count)
                .filter_map(|_| {
                    // Big triangles (up to 4 screens) cover tiles; small ones cut them.
                    let span = [0.3f32, 1.0, 4.0, 4.0][next(4) as usize];
                    let z = [-0.5f32, 0.0, 0.9, 1.0, 1.5][next(5) as usize];
                    let dz = [0.0f32, 0.2, 1.0][next(3) as usize];
                    let mut p = || ClipVertex {
                        pos: Vec4::new(
                            (next(2001) as f32 / 1000.0 - 1.0) * span,
                            (next(2001) as f32 / 1000.0 - 1.0) * span,
                            z + dz * (next(3) as f32 - 1.0),
                            1.0,
                        ),
                        vary: vec![],
                    };
                    let vs = [p(), p(), p()];
                    setup([&vs[0], &vs[1], &vs[2]], w, h, 0)
                })
                .collect();
            let bin: Vec<u32> = (0..tris.len() as u32).collect();
            for ty in 0..h.div_ceil(TILE) {
                for tx in 0..w.div_ceil(TILE) {
                    let rect = TileRect {
                        x0: tx * TILE,
                        y0: ty * TILE,
                        w: TILE.min(w - tx * TILE),
                        h: TILE.min(h - ty * TILE),
                    };
                    let (mut depth, mut owner, mut want) = (Vec::new(), Vec::new(), Vec::new());
                    visibility(&rect, &bin, &tris, &mut depth, &mut owner);
                    runs(&rect, &owner, &mut want);
                    let whole = want.len() == rect.h as usize
                        && want
                            .iter()
                            .all(|r| r.tri != u32::MAX && r.tri == want[0].tri);
                    match covering(&rect, &bin, &tris) {
                        Some(tri) => {
                            let mut got = Vec::new();
                            whole_rows(&rect, tri, &mut got);
                            let key = |r: &Run| (r.tri, r.x, r.y, r.len);
                            assert_eq!(
                                got.iter().map(key).collect::<Vec<_>>(),
                                want.iter().map(key).collect::<Vec<_>>(),
                                "tile ({tx}, {ty})"
                            );
                            fast += 1;
                        }
                        // Only a triangle alone at every pixel could have been fast.
                        None if whole => fell_back += 1,
                        None => general += 1,
                    }
                }
            }
        }
        // The sweep reaches both paths, and the fast one most of the time it could.
        assert!(
            fast > 100 && general > 100,
            "{fast} fast, {general} general, {fell_back} whole"
        );
        assert!(
            fell_back < fast,
            "{fell_back} whole tiles took the general path"
        );
    }
}
