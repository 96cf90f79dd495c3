//! Rendering a resolved [`Scene`]: the vertex stage per object, then the rasteriser.

use std::fmt;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use rayon::prelude::*;
use texshade_vm::multipass::Target;

use crate::batch::FragmentBatch;
use crate::batched::{LowpEngine, VmEngine};
use crate::engine::{NaiveEngine, ShadeEngine, ShadeError};
use crate::framebuffer::Framebuffer;
use crate::multipass::{self, MultipassEngine};
use crate::raster::{self, Draw, RasterMaterial, Stats};
use crate::scene::{check_size, Scene, SceneError};
use crate::vertex::{self, VertexInputs};

/// Which engine shades the fragments.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum EngineKind {
    /// One [`texshade_vm::run`] per fragment: the oracle.
    Naive,
    /// The compiled program on the batched highp VM: bit-exact with `Naive`. The default,
    /// as on the command line (`texshade render --engine vm`).
    #[default]
    Vm,
    /// The compiled program on the Q2.13 fixed-point VM, within the compiler's bound.
    Lowp,
    /// The shader as fixed-function multitexture passes on this target (paper section
    /// 6.4): the geometry rasterised once per geometry pass, results composited through
    /// off-screen buffers in the target's format ([`crate::multipass`]). `float32`
    /// targets give the naive image bit for bit; `unorm8` ones lose precision to 8-bit
    /// buffers, biasing and clamping. Shaders with no plan (dependent lookups, depth
    /// comparisons) are refused.
    Multipass(&'static Target),
}

impl EngineKind {
    /// Multipass on the embedded 1999 target (unsigned 8-bit buffers).
    pub fn multipass_1999() -> EngineKind {
        static T: OnceLock<Target> = OnceLock::new();
        EngineKind::Multipass(T.get_or_init(Target::multitexture_1999))
    }

    /// Multipass on the embedded float target (signed f32 buffers).
    pub fn multipass_float() -> EngineKind {
        static T: OnceLock<Target> = OnceLock::new();
        EngineKind::Multipass(T.get_or_init(Target::multitexture_float))
    }

    /// A short name: `naive`, `vm`, `lowp` or `multipass:TARGET`.
    pub fn name(&self) -> String {
        match self {
            EngineKind::Naive => "naive".into(),
            EngineKind::Vm => "vm".into(),
            EngineKind::Lowp => "lowp".into(),
            EngineKind::Multipass(t) => format!("multipass:{}", t.name),
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct RenderOptions {
    /// Overrides the scene's size.
    pub size: Option<(u32, u32)>,
    /// Keep the unquantised f32 colours beside the RGBA8 ones.
    pub keep_f32: bool,
    pub engine: EngineKind,
}

/// Why a scene cannot be rendered.
#[derive(Clone, Debug)]
pub enum RenderError {
    /// The size asked is not a valid framebuffer size.
    Size(SceneError),
    /// The engine of the material named `material` cannot be made.
    Engine { material: String, error: ShadeError },
    /// [`render_with`] was given `engines` engines for `materials` materials.
    Engines { engines: usize, materials: usize },
    /// Shading failed while drawing.
    Shade(ShadeError),
}

impl fmt::Display for RenderError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RenderError::Size(e) => write!(f, "{e}"),
            RenderError::Engine { material, error } => write!(f, "material `{material}`: {error}"),
            RenderError::Engines { engines, materials } => {
                write!(f, "{engines} engines for {materials} materials")
            }
            RenderError::Shade(e) => write!(f, "shading failed: {e}"),
        }
    }
}

impl std::error::Error for RenderError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            RenderError::Size(e) => Some(e),
            RenderError::Engine { error, .. } | RenderError::Shade(error) => Some(error),
            RenderError::Engines { .. } => None,
        }
    }
}

/// What a render produced, and how long it took.
#[derive(Clone, Debug)]
pub struct Rendered {
    pub framebuffer: Framebuffer,
    pub stats: Stats,
    pub elapsed: Duration,
    /// Rasterisations of the geometry: 1 single-pass, the plan's geometry passes with
    /// the multipass engine (`stats.fragments` then counts every pass's fragments).
    pub geometry_passes: u32,
}

/// What a render into a kept framebuffer ([`render_into`]) reports: [`Rendered`] but the
/// framebuffer.
#[derive(Clone, Copy, Debug)]
pub struct Drawn {
    pub stats: Stats,
    pub elapsed: Duration,
    /// As [`Rendered::geometry_passes`].
    pub geometry_passes: u32,
}

/// How the materials of a scene are shaded, one entry per material, chosen before
/// drawing: the render loop draws either way and never asks an engine which it is.
pub enum Shading {
    /// Each fragment shaded by its material's engine as the rasteriser produces it, in
    /// one rasterisation.
    PerFragment(Vec<Box<dyn ShadeEngine>>),
    /// As `PerFragment`, with a copy of every material's engine per rendering thread
    /// (`[thread][material]`, as [`engines`] makes them for the VM engines): each thread
    /// shades with its own copies, so no engine's working memory (the VM's kept scratch
    /// and the lock of its pool) is written by two threads. Shared engines handed their
    /// scratch from core to core on most calls with two threads (docs/perf.md, "Two
    /// threads"). Every copy gives the same colours.
    PerThread(Vec<Vec<Box<dyn ShadeEngine>>>),
    /// Each material's multipass plan, run pass by pass ([`multipass::draw`]).
    Multipass(Vec<MultipassEngine>),
}

impl Shading {
    /// The number of materials shaded.
    pub fn len(&self) -> usize {
        match self {
            Shading::PerFragment(e) => e.len(),
            Shading::PerThread(t) => t.first().map_or(0, Vec::len),
            Shading::Multipass(p) => p.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The multipass plans, one per material, when the scene is shaded by them.
    pub fn plans(&self) -> Option<&[MultipassEngine]> {
        match self {
            Shading::PerFragment(_) | Shading::PerThread(_) => None,
            Shading::Multipass(p) => Some(p),
        }
    }
}

/// One engine (or multipass plan) per material of `scene`, as `kind` asks (the VM engines
/// compile here, the multipass plans are planned here).
pub fn engines(scene: &Scene, kind: EngineKind) -> Result<Shading, RenderError> {
    let named = |m: &crate::scene::Material| {
        let name = m.name.clone();
        move |error: ShadeError| RenderError::Engine {
            material: name,
            error,
        }
    };
    if let EngineKind::Multipass(t) = kind {
        let plans = scene
            .materials
            .iter()
            .map(|m| MultipassEngine::new(m.binding.clone(), t).map_err(named(m)))
            .collect::<Result<Vec<_>, _>>()?;
        return Ok(Shading::Multipass(plans));
    }
    // The VM engines keep working memory between calls: one copy per rendering thread
    // (cloned: compiled once; a clone starts with no scratch of its own).
    let copies = match kind {
        EngineKind::Vm | EngineKind::Lowp => threads().max(1),
        _ => 1,
    };
    let mut per_thread: Vec<Vec<Box<dyn ShadeEngine>>> = (0..copies).map(|_| Vec::new()).collect();
    for m in &scene.materials {
        let b = m.binding.clone();
        let e: Vec<Box<dyn ShadeEngine>> = match kind {
            EngineKind::Naive => vec![Box::new(NaiveEngine { binding: b })],
            EngineKind::Vm => {
                let e = VmEngine::new(b).map_err(named(m))?;
                (0..copies).map(|_| Box::new(e.clone()) as _).collect()
            }
            EngineKind::Lowp => {
                let e = LowpEngine::new(b).map_err(named(m))?;
                (0..copies).map(|_| Box::new(e.clone()) as _).collect()
            }
            EngineKind::Multipass(_) => unreachable!("planned above"),
        };
        for (t, e) in per_thread.iter_mut().zip(e) {
            t.push(e);
        }
    }
    Ok(match per_thread.len() {
        1 => Shading::PerFragment(per_thread.pop().unwrap_or_default()),
        _ => Shading::PerThread(per_thread),
    })
}

/// Render `scene` with the engine `opts.engine` (compiled on the way).
pub fn render(scene: &Scene, opts: &RenderOptions) -> Result<Rendered, RenderError> {
    let start = Instant::now();
    let engines = engines(scene, opts.engine)?;
    let mut out = render_with(scene, &engines, opts)?;
    out.elapsed = start.elapsed();
    Ok(out)
}

/// Render `scene` with ready engines (one per material, as [`engines`] makes them;
/// `opts.engine` is ignored: [`Shading::Multipass`] draws the scene pass by pass with
/// [`multipass::draw`]). `elapsed` covers the vertex stage, rasterisation and shading
/// only.
pub fn render_with(
    scene: &Scene,
    engines: &Shading,
    opts: &RenderOptions,
) -> Result<Rendered, RenderError> {
    render_observed(scene, engines, opts, &|_| {})
}

/// [`render_with`], reporting progress: `tiles_done(k)` is called from the rendering
/// threads as `k` more tiles are finished, adding up to
/// [`crate::raster::tile_count`] of the size (the multipass executor reports nothing).
pub fn render_observed(
    scene: &Scene,
    engines: &Shading,
    opts: &RenderOptions,
    tiles_done: &(dyn Fn(u64) + Sync),
) -> Result<Rendered, RenderError> {
    let mut framebuffer = Framebuffer::default();
    let d = render_into(scene, engines, opts, tiles_done, &mut framebuffer)?;
    Ok(Rendered {
        framebuffer,
        stats: d.stats,
        elapsed: d.elapsed,
        geometry_passes: d.geometry_passes,
    })
}

/// [`render_observed`] into `framebuffer`, keeping its memory: a renderer of many frames
/// (`texshade bench`) passes the previous frame's, of any size, and gets the image a
/// fresh render would give, bit for bit, whatever it held (the single-pass rasteriser
/// writes every pixel; the multipass executor replaces the buffer). On an error it holds
/// a partly drawn frame.
pub fn render_into(
    scene: &Scene,
    engines: &Shading,
    opts: &RenderOptions,
    tiles_done: &(dyn Fn(u64) + Sync),
    framebuffer: &mut Framebuffer,
) -> Result<Drawn, RenderError> {
    let start = Instant::now();
    let (width, height) = opts.size.unwrap_or((scene.width, scene.height));
    check_size("size", width, height).map_err(RenderError::Size)?;
    if engines.len() != scene.materials.len() {
        return Err(RenderError::Engines {
            engines: engines.len(),
            materials: scene.materials.len(),
        });
    }
    let camera = scene.camera.camera(width as f32 / height as f32);
    // One object per task: the vertex stage of a scene of many objects was a serial part
    // of every frame (see docs/perf.md, "Renderer").
    let meshes: Vec<vertex::ClipMesh> = scene
        .objects
        .par_iter()
        .map(|o| {
            let m = &scene.materials[o.material];
            vertex::run(
                &VertexInputs {
                    mesh: &o.mesh,
                    model: o.model,
                    camera: &camera,
                    lights: &scene.lights,
                    coord_sets: &m.coords,
                    color: o.color,
                },
                &m.layout,
            )
        })
        .collect();
    let draws: Vec<Draw> = meshes
        .iter()
        .zip(&scene.objects)
        .map(|(mesh, o)| Draw {
            mesh,
            material: o.material,
        })
        .collect();
    // The multipass executor gives each pass its own engine; until then the rasteriser's
    // view of a material shades nothing.
    let idle = NoShading;
    let materials: Vec<RasterMaterial> = scene
        .materials
        .iter()
        .enumerate()
        .map(|(i, m)| RasterMaterial {
            engine: match engines {
                Shading::PerFragment(e) => e[i].as_ref(),
                Shading::PerThread(t) => t
                    .first()
                    .and_then(|e| e.get(i))
                    .map_or(&idle, AsRef::as_ref),
                Shading::Multipass(_) => &idle,
            },
            needs: &m.needs,
            layout: &m.layout,
            textures: m.binding.program.textures.len(),
            lod_textures: m.lod_textures.clone(),
        })
        .collect();
    let (stats, geometry_passes) = match engines {
        Shading::Multipass(plans) if !plans.is_empty() => {
            let plans: Vec<&MultipassEngine> = plans.iter().collect();
            let (fb, stats, counts) = multipass::draw(
                width,
                height,
                scene.background,
                opts.keep_f32,
                &draws,
                &materials,
                &plans,
            )
            .map_err(RenderError::Shade)?;
            *framebuffer = fb;
            (stats, counts.geometry)
        }
        _ => {
            let surface = raster::Surface {
                width,
                height,
                clear: scene.background,
                keep_f32: opts.keep_f32,
            };
            let per_thread: Vec<Vec<&dyn ShadeEngine>> = match engines {
                Shading::PerThread(t) => t
                    .iter()
                    .map(|e| e.iter().map(AsRef::as_ref).collect())
                    .collect(),
                _ => Vec::new(),
            };
            let stats = raster::draw_into(
                framebuffer,
                &surface,
                &draws,
                &materials,
                &per_thread,
                tiles_done,
            )
            .map_err(RenderError::Shade)?;
            (stats, 1)
        }
    };
    Ok(Drawn {
        stats,
        elapsed: start.elapsed(),
        geometry_passes,
    })
}

/// The engine of a material's rasteriser view before the multipass executor gives it one.
struct NoShading;

impl ShadeEngine for NoShading {
    fn shade(&self, _: &FragmentBatch, _: &mut [[f32; 4]]) -> Result<(), ShadeError> {
        Err(ShadeError::ByPasses)
    }
}

/// The number of threads rendering uses (the rayon pool the caller runs in).
pub fn threads() -> usize {
    rayon::current_num_threads()
}

#[cfg(test)]
mod default_tests {
    use super::*;

    #[test]
    fn the_default_engine_is_the_command_lines() {
        assert_eq!(RenderOptions::default().engine, EngineKind::Vm);
    }
}
