//! The multipass executor: a material shaded by a fixed-function multitexture
//! [`Plan`] (paper section 6.4), one rasterisation of the geometry per pass.
//!
//! # What it does
//!
//! For pass `k = 0, 1, ...` (every material's pass `k` in lockstep):
//!
//! * the geometry is rasterised again when `k = 0` (it lays down the visibility: which
//!   material owns each pixel) or when some material's pass `k` reads interpolated values
//!   (textures, lights, the vertex colour). Each visible fragment evaluates its
//!   material's pass `k` combiners ([`exec::eval`]: textures through the pipeline's
//!   samplers with the fragment's level of detail, colours from the vertex stage) and
//!   composites the result into its pixel of the destination buffer with the pass's
//!   blend and the target's storage ([`exec::composite`]: `unorm8` quantises every
//!   write to 8 bits, signed values scaled and biased; `float32` stores the f32);
//! * otherwise pass `k` is a screen-aligned quad: it runs over the covered pixels only,
//!   reading buffers and constants, and is not counted as a geometry pass.
//!
//! The fragment colour is the output buffer's stored value clamped to [0, 1], written
//! to the same [`Framebuffer`] contract (RGBA8, optional f32) as single-pass rendering;
//! pixels no object covers keep the background.
//!
//! # Invariants
//!
//! * Later passes see exactly the first pass's visible fragments: the rasteriser's
//!   visibility is deterministic (same triangles, same order, same fixed-point edges and
//!   depths), so re-rasterising gives the same winner per pixel. That is what a depth test
//!   `equal` against the first pass's depth does on hardware, without its one artefact
//!   (a coplanar fragment at an equal depth shaded twice).
//! * Every pixel belongs to one material, so buffers are shared: buffer `b` of pixel `p`
//!   holds buffer `b` of the plan of `p`'s material.
//! * A pixel is written by at most one fragment per pass (one winner per pixel), so the
//!   per-pixel read-modify-write of a blend needs no ordering; buffers are atomics only
//!   so that tiles shaded in parallel can share them safely.
//! * On a `float32` target the image equals single-pass (naive or VM) rendering bit for
//!   bit, as [`texshade_compiler::multipass`] proves for the plan; tested in
//!   `pipeline/tests/multipass.rs`.

use std::sync::atomic::{AtomicU32, Ordering};

use rayon::prelude::*;
use texshade_compiler::multipass::{plan_program, Assumptions};
use texshade_vm::multipass::{exec, Plan, Target};
use texshade_vm::{FragmentInputs, ParamId, TexId, Value};

use crate::batch::FragmentBatch;
use crate::engine::{Binding, Row, ShadeEngine, ShadeError};
use crate::framebuffer::{quantise4, Framebuffer};
use crate::raster::{self, Draw, RasterMaterial, Stats};
use crate::texture::Format;

/// A material bound to its multipass plan, drawn pass by pass through [`draw`]
/// (re-rasterising per geometry pass). It is no [`ShadeEngine`]: the renderer chooses
/// multipass or per-fragment shading for the whole scene before it draws
/// ([`crate::render::Shading`]).
#[derive(Clone, Debug)]
pub struct MultipassEngine {
    pub plan: Plan,
    pub binding: Binding,
}

impl MultipassEngine {
    /// Plan `binding`'s program on `target`. Textures of the signed (or float) format are
    /// taken as signed, so an 8-bit target stores values derived from them biased.
    pub fn new(binding: Binding, target: &Target) -> Result<MultipassEngine, ShadeError> {
        let signed_textures = binding
            .program
            .textures
            .iter()
            .zip(&binding.textures)
            .filter(|(_, t)| matches!(t.format, Format::Signed | Format::Float))
            .map(|(name, _)| name.clone())
            .collect();
        let plan = plan_program(&binding.program, target, &Assumptions { signed_textures })
            .map_err(|refusal| ShadeError::Multipass {
                target: target.name.clone(),
                refusal,
            })?;
        Ok(MultipassEngine { plan, binding })
    }
}

/// How often the geometry was drawn.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PassCounts {
    /// Rasterisations of the scene's geometry (the paper's geometry cost).
    pub geometry: u32,
    /// Screen-aligned passes over the covered pixels (no rasterisation).
    pub screen: u32,
}

/// Per-pixel off-screen buffers, four f32 bit patterns per pixel per buffer.
struct PixelBuffers {
    width: u32,
    buffers: Vec<Vec<AtomicU32>>,
    /// Material index + 1 of each pixel's visible fragment, 0 where nothing is drawn.
    owner: Vec<AtomicU32>,
}

impl PixelBuffers {
    fn new(width: u32, height: u32, buffers: u32) -> PixelBuffers {
        let n = width as usize * height as usize;
        let zeros = |len: usize| (0..len).map(|_| AtomicU32::new(0)).collect::<Vec<_>>();
        PixelBuffers {
            width,
            buffers: (0..buffers).map(|_| zeros(4 * n)).collect(),
            owner: zeros(n),
        }
    }

    fn load(&self, buf: usize, px: usize) -> Value {
        match self
            .buffers
            .get(buf)
            .and_then(|b| b.get(4 * px..4 * px + 4))
        {
            Some(c) => Value(std::array::from_fn(|k| {
                f32::from_bits(c[k].load(Ordering::Relaxed))
            })),
            None => Value::ZERO,
        }
    }

    fn store(&self, buf: usize, px: usize, v: Value) {
        if let Some(c) = self
            .buffers
            .get(buf)
            .and_then(|b| b.get(4 * px..4 * px + 4))
        {
            for (a, x) in c.iter().zip(v.0) {
                a.store(x.to_bits(), Ordering::Relaxed);
            }
        }
    }

    /// Every buffer's value at `px`, into `vals`.
    fn gather(&self, px: usize, vals: &mut Vec<Value>) {
        vals.clear();
        vals.extend((0..self.buffers.len()).map(|b| self.load(b, px)));
    }
}

/// Run pass `pass` of `plan` for the fragment at `px` (inputs from `inputs`).
fn run_pass(
    bufs: &PixelBuffers,
    plan: &Plan,
    pass: usize,
    px: usize,
    inputs: &dyn FragmentInputs,
    vals: &mut Vec<Value>,
) {
    let Some(p) = plan.passes.get(pass) else {
        return;
    };
    bufs.gather(px, vals);
    let src = exec::eval(&p.expr, vals, inputs);
    let dst = vals.get(p.dest as usize).copied().unwrap_or(Value::ZERO);
    let v = exec::composite(plan.target.buffer_format, p, dst, src);
    bufs.store(p.dest as usize, px, v);
}

/// One material's pass `pass` as the rasteriser's engine.
struct PassEngine<'a> {
    material: u32,
    engine: &'a MultipassEngine,
    pass: usize,
    bufs: &'a PixelBuffers,
    /// The first pass records each pixel's owner.
    first: bool,
}

impl ShadeEngine for PassEngine<'_> {
    fn shade(&self, batch: &FragmentBatch, out: &mut [[f32; 4]]) -> Result<(), ShadeError> {
        let mut vals = Vec::new();
        for i in 0..batch.len.min(batch.x.len()).min(batch.y.len()) {
            let px = batch.y[i] as usize * self.bufs.width as usize + batch.x[i] as usize;
            if self.first {
                if let Some(o) = self.bufs.owner.get(px) {
                    o.store(self.material + 1, Ordering::Relaxed);
                }
            }
            let row = Row {
                batch,
                binding: &self.engine.binding,
                i,
            };
            run_pass(self.bufs, &self.engine.plan, self.pass, px, &row, &mut vals);
        }
        // The colour is composited into the buffers; the rasteriser's copy is unused.
        out.iter_mut().for_each(|o| *o = [0.0; 4]);
        Ok(())
    }
}

/// What a screen-aligned pass reads of the geometry: nothing (the planner only makes a
/// pass a screen quad when it reads buffers and constants alone).
struct NoGeometry<'a>(&'a Binding);

impl FragmentInputs for NoGeometry<'_> {
    fn sample(&self, _: TexId, _: [f32; 4]) -> [f32; 4] {
        [0.0; 4]
    }
    fn coord_set(&self, _: u32) -> [f32; 4] {
        [0.0; 4]
    }
    fn light(&self, _: u32) -> [f32; 4] {
        [0.0; 4]
    }
    fn color(&self) -> [f32; 4] {
        [0.0; 4]
    }
    fn param(&self, p: ParamId) -> [f32; 4] {
        self.0.params.get(p.0 as usize).copied().unwrap_or([0.0; 4])
    }
}

/// Draw `draws` with every material shaded by its multipass plan (`plans[m]` for
/// material `m`, whose rasteriser view is `materials[m]`). `Stats::fragments` counts
/// the fragments of every geometry pass.
pub fn draw(
    width: u32,
    height: u32,
    clear: [f32; 4],
    keep_f32: bool,
    draws: &[Draw],
    materials: &[RasterMaterial],
    plans: &[&MultipassEngine],
) -> Result<(Framebuffer, Stats, PassCounts), ShadeError> {
    if plans.len() != materials.len() {
        return Err(ShadeError::Plans {
            plans: plans.len(),
            materials: materials.len(),
        });
    }
    let buffers = plans.iter().map(|e| e.plan.buffers).max().unwrap_or(0);
    let bufs = PixelBuffers::new(width, height, buffers);
    let passes = plans.iter().map(|e| e.plan.passes.len()).max().unwrap_or(0);
    let mut stats = Stats::default();
    let mut counts = PassCounts::default();
    for k in 0..passes.max(1) {
        let geometry = k == 0
            || plans.iter().any(|e| {
                e.plan
                    .passes
                    .get(k)
                    .is_some_and(|p| p.expr.reads_geometry())
            });
        if geometry {
            let engines: Vec<PassEngine> = plans
                .iter()
                .enumerate()
                .map(|(m, e)| PassEngine {
                    material: m as u32,
                    engine: e,
                    pass: k,
                    bufs: &bufs,
                    first: k == 0,
                })
                .collect();
            let pass_materials: Vec<RasterMaterial> = materials
                .iter()
                .zip(&engines)
                .map(|(m, e)| RasterMaterial {
                    engine: e,
                    needs: m.needs,
                    layout: m.layout,
                    textures: m.textures,
                    lod_textures: m.lod_textures.clone(),
                })
                .collect();
            let (_, s) = raster::draw(width, height, clear, false, draws, &pass_materials)?;
            stats.triangles = s.triangles;
            stats.fragments += s.fragments;
            counts.geometry += 1;
        } else {
            bufs.owner
                .par_iter()
                .enumerate()
                .for_each_init(Vec::new, |vals, (px, o)| {
                    let owner = o.load(Ordering::Relaxed) as usize;
                    if let Some(e) = owner.checked_sub(1).and_then(|m| plans.get(m)) {
                        run_pass(&bufs, &e.plan, k, px, &NoGeometry(&e.binding), vals);
                    }
                });
            counts.screen += 1;
        }
    }
    let mut fb = Framebuffer::new(width, height, clear, keep_f32);
    for (px, o) in bufs.owner.iter().enumerate() {
        let owner = o.load(Ordering::Relaxed) as usize;
        let Some(e) = owner.checked_sub(1).and_then(|m| plans.get(m)) else {
            continue;
        };
        let c = exec::fragment_colour(bufs.load(e.plan.output as usize, px)).0;
        if let Some(p) = fb.rgba8.get_mut(px) {
            *p = quantise4(c);
        }
        if let Some(p) = fb.rgba32f.as_mut().and_then(|f| f.get_mut(px)) {
            *p = c;
        }
    }
    Ok((fb, stats, counts))
}
