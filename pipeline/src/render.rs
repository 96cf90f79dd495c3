//! Rendering a resolved [`Scene`]: the vertex stage per object, then the rasteriser.

use std::fmt;
use std::time::{Duration, Instant};

use crate::batched::{LowpEngine, VmEngine};
use crate::engine::{NaiveEngine, ShadeEngine};
use crate::framebuffer::Framebuffer;
use crate::raster::{self, Draw, RasterMaterial, Stats};
use crate::scene::{check_size, Scene, SceneError};
use crate::vertex::{self, VertexInputs};

/// Which engine shades the fragments.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum EngineKind {
    /// One [`texshade_vm::run`] per fragment: the oracle.
    #[default]
    Naive,
    /// The compiled program on the batched highp VM: bit-exact with `Naive`.
    Vm,
    /// The compiled program on the Q2.13 fixed-point VM, within the compiler's bound.
    Lowp,
}

#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct RenderOptions {
    /// Overrides the scene's size.
    pub size: Option<(u32, u32)>,
    /// Keep the unquantised f32 colours beside the RGBA8 ones.
    pub keep_f32: bool,
    pub engine: EngineKind,
}

#[derive(Clone, Debug, PartialEq)]
pub struct RenderError(pub String);

impl fmt::Display for RenderError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for RenderError {}

impl From<SceneError> for RenderError {
    fn from(e: SceneError) -> RenderError {
        RenderError(e.0)
    }
}

/// What a render produced, and how long it took.
#[derive(Clone, Debug)]
pub struct Rendered {
    pub framebuffer: Framebuffer,
    pub stats: Stats,
    pub elapsed: Duration,
}

/// One engine per material of `scene`, as `kind` asks (the VM engines compile here).
pub fn engines(scene: &Scene, kind: EngineKind) -> Result<Vec<Box<dyn ShadeEngine>>, RenderError> {
    scene
        .materials
        .iter()
        .map(|m| {
            let b = m.binding.clone();
            let e: Box<dyn ShadeEngine> = match kind {
                EngineKind::Naive => Box::new(NaiveEngine { binding: b }),
                EngineKind::Vm => Box::new(
                    VmEngine::new(b)
                        .map_err(|e| RenderError(format!("material `{}`: {e}", m.name)))?,
                ),
                EngineKind::Lowp => Box::new(
                    LowpEngine::new(b)
                        .map_err(|e| RenderError(format!("material `{}`: {e}", m.name)))?,
                ),
            };
            Ok(e)
        })
        .collect()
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
/// `opts.engine` is ignored). `elapsed` covers the vertex stage, rasterisation and
/// shading only.
pub fn render_with(
    scene: &Scene,
    engines: &[Box<dyn ShadeEngine>],
    opts: &RenderOptions,
) -> Result<Rendered, RenderError> {
    let start = Instant::now();
    let (width, height) = opts.size.unwrap_or((scene.width, scene.height));
    check_size("size", width, height)?;
    if engines.len() != scene.materials.len() {
        return Err(RenderError(format!(
            "{} engines for {} materials",
            engines.len(),
            scene.materials.len()
        )));
    }
    let camera = scene.camera.camera(width as f32 / height as f32);
    let materials: Vec<RasterMaterial> = scene
        .materials
        .iter()
        .zip(engines)
        .map(|(m, e)| RasterMaterial {
            engine: e.as_ref(),
            needs: &m.needs,
            layout: &m.layout,
            textures: m.binding.program.textures.len(),
            lod_textures: m.lod_textures.clone(),
        })
        .collect();
    let meshes: Vec<vertex::ClipMesh> = scene
        .objects
        .iter()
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
    let (framebuffer, stats) = raster::draw(
        width,
        height,
        scene.background,
        opts.keep_f32,
        &draws,
        &materials,
    )
    .map_err(|e| RenderError(format!("shading failed: {e}")))?;
    Ok(Rendered {
        framebuffer,
        stats,
        elapsed: start.elapsed(),
    })
}

/// The number of threads rendering uses (the rayon pool the caller runs in).
pub fn threads() -> usize {
    rayon::current_num_threads()
}
