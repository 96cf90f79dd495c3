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
//! The screen is cut into [`TILE`] x [`TILE`] tiles; a band (one row of tiles) is the unit
//! of parallel work (rayon). Per tile, visibility: a depth test in submission order keeps
//! the winning triangle per pixel. Its runs of equal owners in each row are then
//! interpolated into one [`crate::batch::FragmentBatch`] per material, which the band
//! hands to that material's engine whenever it holds `tile::FLUSH` fragments (whole VM
//! batches; runs are cut to fit) and once at the end of the band, and the colours are
//! quantised straight into the band's framebuffer rows. Every pixel is shaded at most
//! once, and the result does not depend on the thread count. The band loop is compiled
//! for AVX2 and AVX-512 besides the portable copy (`tile::shade_band`); all give the same
//! bits (tested), as do cut and whole runs (`span`).
//!
//! The visibility pass finds, per row of a tile, the span of pixels a triangle covers by
//! exact integer division of its edge functions (`Tri::row_span`) and depth-tests only
//! those: no per-pixel coverage test, so fully covered and fully missed rows cost one
//! division per edge. Measured on fig2 at 2048x2048 (`perf record -e cpu-clock` of
//! `texshade bench`, share of the samples in the rasteriser's band closure): 31 % with the
//! per-pixel test and edge stepping, 19 % with spans (together with skipping the f32
//! colour copy when no f32 target is kept and i32 counters in the span interpolation).
//! A tile that one triangle owns whole (it covers the tile's four corner pixels, so every
//! pixel, every depth passes the cleared buffer, and the bin's other triangles miss the
//! tile) skips both passes: its runs are its rows (`tile::covering`), as the passes would
//! have found them. Every interior tile of a large triangle is such a tile; on the peer
//! cases' full-screen quads this removed a quarter (fig2) to a third (cube) of the band's
//! instructions (docs/perf.md, session 10).
//!
//! Whole frame, fig2 at 2048x2048, `texshade bench examples/scenes/peer-fig2.toml --size
//! 2048x2048 --frames 10 --json` against `LP_NUM_THREADS=2 python3
//! shared/peers/llvmpipe_fig2.py --json --frames 10`, interleaved, on the shared 2-core
//! machine at load ~3 (so both got about one core): before these changes (3d52dee)
//! 9.0-9.4 Mfragments/s, after 11.8-12.7, llvmpipe 30.6-34.5: 0.27x -> 0.37x (one thread
//! each: 9.6 -> 12.9 against 35.9, 0.27x -> 0.36x). Where the frame goes now (cpu-clock
//! samples): bilinear gathers 36 %, this closure 21 %, the VM 21 %, sampling pass 1 8 %.
//!
//! Then (this layout), measured with callgrind on fig2 at 512x512, one thread
//! (`RAYON_NUM_THREADS=1 valgrind --tool=callgrind texshade bench
//! examples/scenes/peer-fig2.toml --size 512x512 --frames 1`, 3 frames of 262144
//! fragments plus scene load): the rasteriser's own instructions (everything in the band
//! but the engine) went from ~139 per fragment to ~71 with the batching below, then to
//! ~57 with fixed-width rows; the whole run from 334 M to 266 M instructions (with the
//! sampler's changes of the same days), every image bit-identical. What went: a coverage
//! mask, an RGBA8 and an f32 colour buffer per tile, the list of pixel indices and its
//! scatter, a scalar quantise pass (the `Map::fold` of profiles: 14 instructions per
//! fragment, now 8 vectorised), clearing the engine's output, the window position
//! columns shader engines never read ([`crate::engine::ShadeEngine::reads_window`]), the
//! VM's scratch made afresh per call (the engines now keep theirs), and scalar loops:
//! spans are mostly shorter than LLVM's unrolled vector loop (32 lanes), which left them
//! to its scalar remainder, so interpolation, the depth test and the run scan now work
//! on whole [`TILE`]-wide rows (depth and owner rows are padded to it) and store the
//! span's part. Per run, the columns a material fills and the components constant over a
//! triangle are decided before the loop (`span::columns`, `Tri::uniform`). Last, a
//! `memmove` of each row's part from the stack into its column stalled on store
//! forwarding (9.5 % of the frame's `perf` samples for few instructions); rows are now
//! stored in place (`span::push_row`): 1.9 %.
//!
//! Whole frame after these changes (7bcbfe0, with the sampler's and the VM's changes of
//! the same hours), the commands above, 5 interleaved pairs at load ~11-12 on the 2
//! cores: texshade 198-264 ms per frame (median of each run), llvmpipe 164-220, ratio
//! 0.71-0.95 (median 0.88); the 13:15 baseline binary in the same rounds 452-485 ms.
//! Not comparable with the quiet machine's 0.39x of 13:15 (texshade 151 ms, llvmpipe
//! 59): at this load neither gets its two cores, so a quiet re-run is the number that
//! counts. Single-thread profile
//! (`RAYON_NUM_THREADS=1 perf record`, cpu-clock): bilinear gathers 54 %, the band (all of
//! this module but the engine) 22 %, the VM 13 %, memset 1.4 %, memmove 1.0 %.
//!
//! Every part of a frame runs on the rendering threads: the vertex stage (one object per
//! task, `crate::render`), triangle setup (chunks of a mesh's triangles; a triangle inside
//! every clipping plane is set up from the mesh's arrays with no polygon built), binning
//! (each band bins its own triangles into its tiles), the framebuffer's clear (each band
//! writes the clear colour where no triangle is visible) and freeing the triangles. On
//! one thread these were 5-10 % of the frames of the scenes of thousands of small
//! triangles (fig1, fig6, shadows), which capped two threads at ~1.8x. A framebuffer can
//! be kept from frame to frame ([`draw_into`]): every pixel is written once, none read. Spans are interpolated in rows as wide as they need (8, 16
//! or [`TILE`] lanes), and only the components the compiled program reads are
//! interpolated ([`crate::needs::Needs::read_components`]). The measurements are in
//! docs/perf.md ("Renderer").
//!
//! Levels of detail for mipmapped textures come from the analytic screen-space
//! derivatives of the perspective-correct interpolant at the pixel centre (exact for the
//! triangle's plane, no 2x2 quads or helper fragments needed).

mod depth;
mod setup;
mod span;
#[cfg(test)]
mod tests;
mod tile;

use rayon::prelude::*;
use texshade_vm::exec::Isa;

use crate::engine::{ShadeEngine, ShadeError};
use crate::framebuffer::Framebuffer;
use crate::needs::{Layout, Needs};
use crate::vertex::ClipMesh;

pub use depth::{depth_map, DepthOffset};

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
    let surface = Surface {
        width,
        height,
        clear,
        keep_f32,
    };
    let mut fb = Framebuffer::default();
    let stats = draw_into(&mut fb, &surface, draws, materials, &[], tiles_done)?;
    Ok((fb, stats))
}

/// The framebuffer a frame draws: its size, the colour of the pixels no triangle covers,
/// and whether the unquantised f32 colours are kept beside the RGBA8 ones.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Surface {
    pub width: u32,
    pub height: u32,
    pub clear: [f32; 4],
    pub keep_f32: bool,
}

/// [`draw_observed`] into `fb`, reusing its memory ([`Framebuffer::reshape`]): the
/// image is the same whatever `fb` held, since every pixel is written exactly once
/// (shaded, or the clear colour where no triangle is visible). On an error `fb` holds
/// a partly drawn frame.
///
/// `per_thread[k][m]`, when given, is the engine rendering thread `k` (its rayon index,
/// modulo the table's length) shades material `m` with instead of `materials[m].engine`:
/// copies of one engine that give the same colours, so that no engine is shared by two
/// threads ([`crate::render::Shading::PerThread`]).
pub fn draw_into(
    fb: &mut Framebuffer,
    surface: &Surface,
    draws: &[Draw],
    materials: &[RasterMaterial],
    per_thread: &[Vec<&dyn ShadeEngine>],
    tiles_done: &(dyn Fn(u64) + Sync),
) -> Result<Stats, ShadeError> {
    let frame = Drawing {
        draws,
        materials,
        per_thread,
    };
    draw_isa(tile::band_isa(), fb, surface, &frame, tiles_done)
}

/// What a frame draws: the objects, their materials and the rendering threads' engines.
struct Drawing<'a> {
    draws: &'a [Draw<'a>],
    materials: &'a [RasterMaterial<'a>],
    per_thread: &'a [Vec<&'a dyn ShadeEngine>],
}

/// [`draw_into`] with the band loop compiled for `isa` (every copy gives the same
/// bits; the tests compare them).
fn draw_isa(
    isa: Isa,
    fb: &mut Framebuffer,
    surface: &Surface,
    drawing: &Drawing,
    tiles_done: &(dyn Fn(u64) + Sync),
) -> Result<Stats, ShadeError> {
    let Drawing {
        draws,
        materials,
        per_thread,
    } = *drawing;
    let Surface {
        width,
        height,
        clear,
        keep_f32,
    } = *surface;
    let columns: Vec<_> = materials.iter().map(span::columns).collect();
    let tris = setup::setup_all(draws, materials, &columns, width, height);
    let tiles_x = width.div_ceil(TILE);
    let tiles_y = height.div_ceil(TILE);
    // Per band, the triangles whose bounds touch it, in submission order; each band bins
    // them into its tiles itself (in parallel).
    let mut bands: Vec<Vec<u32>> = vec![Vec::new(); tiles_y as usize];
    for (i, t) in tris.iter().enumerate() {
        for ty in t.bbox[1] / TILE..=t.bbox[3] / TILE {
            if let Some(band) = bands.get_mut(ty as usize) {
                band.push(i as u32);
            }
        }
    }
    let window: Vec<bool> = materials.iter().map(|m| m.engine.reads_window()).collect();
    let frame = tile::Frame {
        width,
        height,
        tiles_x,
        bands: &bands,
        tris: &tris,
        materials,
        window: &window,
        columns: &columns,
        per_thread,
    };
    fb.reshape(width, height, keep_f32);
    // Bands of one tile row each, in parallel: every band shades its tiles left to right
    // and writes each pixel of its rows once, shaded or cleared.
    let band_len = (TILE * width) as usize;
    let band = |ty: usize, rgba8: &mut [[u8; 4]], rgba32f: Option<&mut [[f32; 4]]>| {
        let y0 = ty as u32 * TILE;
        let target = tile::BandTarget {
            y0,
            clear,
            rgba8,
            rgba32f,
        };
        let done = tile::shade_band(isa, &frame, ty as u32, target);
        tiles_done(tiles_x as u64);
        done
    };
    let Framebuffer { rgba8, rgba32f, .. } = fb;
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
    // The triangles' arrays were allocated on the setup threads; freed here one by one
    // they were half of what was left of a frame's serial part (fig7, `perf`).
    tris.into_par_iter().with_min_len(1024).for_each(drop);
    for d in done {
        stats.fragments += d?;
    }
    Ok(stats)
}
