//! `texshade bench SCENE.toml [--size WxH] [--frames K] [--engine E] [--json]`: the
//! rendering throughput of a scene.
//!
//! The scene is loaded and its shaders compiled once, outside the timing; then two
//! untimed warm-up frames and `K` timed ones, each a whole frame (vertex stage,
//! rasterisation, shading, framebuffer) on all the threads of the rayon pool, each into
//! the previous frame's framebuffer. The
//! reported frame time is the median; the spread (fastest and slowest frame) is printed
//! beside it, since a shared machine makes single frames noisy.

use std::path::Path;
use std::time::Instant;

use serde::Serialize;
use texshade_pipeline::framebuffer::Framebuffer;
use texshade_pipeline::{engines, render_into, EngineKind, RenderError, RenderOptions, Scene};

use super::render::{parse_size, RenderEngine};
use super::{CmdResult, Failure};

/// Frames rendered before the timed ones (page faults, caches, thread pool start-up).
const WARM_UP: usize = 2;

/// The result of a scene benchmark, as `--json` prints it.
#[derive(Clone, Debug, Serialize)]
pub struct SceneBench {
    pub scene: String,
    pub engine: String,
    /// The sampler precision (`exact` or `unorm8`).
    pub sampler: String,
    /// Rasterisations of the geometry per frame (1 single-pass; multipass: its geometry
    /// passes, and `fragments` counts every pass's).
    pub geometry_passes: u32,
    pub size: [u32; 2],
    pub frames: usize,
    pub threads: usize,
    /// Shaded fragments per frame.
    pub fragments: u64,
    /// Median frame time.
    pub ms_per_frame: f64,
    pub ms_min: f64,
    pub ms_max: f64,
    /// Fragments per second at the median frame time, in millions.
    pub mfrag_per_s: f64,
    /// The copy of the renderer that ran (`portable`, `avx2`, `avx512`: the widest the
    /// CPU has unless `TEXSHADE_ISA` forces one).
    pub isa: String,
}

/// Time `frames` frames of `scene` at `size` (the scene's own when `None`).
pub fn bench_scene(
    scene: &Scene,
    name: &str,
    size: Option<(u32, u32)>,
    frames: usize,
    engine: EngineKind,
) -> Result<SceneBench, RenderError> {
    let frames = frames.max(1);
    let engines = engines(scene, engine)?;
    let opts = RenderOptions {
        size,
        keep_f32: false,
        engine,
    };
    let mut fragments = 0;
    let mut geometry_passes = 1;
    let mut times = Vec::with_capacity(frames);
    // Each frame draws into the previous one's memory, as a renderer of many frames does
    // (a fresh framebuffer per frame paid the kernel's page zeroing every frame).
    let mut framebuffer = Framebuffer::default();
    for i in 0..WARM_UP + frames {
        let t0 = Instant::now();
        let out = render_into(scene, &engines, &opts, &|_| {}, &mut framebuffer)?;
        let dt = t0.elapsed().as_secs_f64() * 1e3;
        fragments = out.stats.fragments;
        geometry_passes = out.geometry_passes;
        if i >= WARM_UP {
            times.push(dt);
        }
    }
    times.sort_by(f64::total_cmp);
    let median = times[times.len() / 2];
    let (w, h) = size.unwrap_or((scene.width, scene.height));
    Ok(SceneBench {
        scene: name.to_string(),
        engine: engine.name(),
        sampler: scene.sampler.name().to_string(),
        geometry_passes,
        size: [w, h],
        frames,
        threads: texshade_pipeline::render::threads(),
        fragments,
        ms_per_frame: median,
        ms_min: times[0],
        ms_max: times[times.len() - 1],
        mfrag_per_s: if median > 0.0 {
            fragments as f64 / (median * 1e3)
        } else {
            0.0
        },
        isa: texshade_vm::exec::Isa::detect().name().to_string(),
    })
}

/// The options of `texshade bench` that only a scene file takes (flattened into the
/// subcommand's arguments).
#[derive(clap::Args, Debug, Clone)]
pub struct SceneArgs {
    /// Scene files: image size as WIDTHxHEIGHT (overrides the scene's).
    #[arg(long, value_name = "WxH")]
    pub size: Option<String>,
    /// Scene files: timed frames, 1 to 10000 (default 20; the median is reported).
    #[arg(long, value_name = "K", value_parser = super::args::count(super::args::MAX_FRAMES))]
    pub frames: Option<usize>,
    /// Scene files: which engine shades the fragments, as `render --engine` (default vm).
    #[arg(long, value_parser = super::render::parse_engine)]
    pub engine: Option<RenderEngine>,
    /// Scene files: sampler precision, exact or unorm8 (default the scene's `sampler`).
    #[arg(long, value_parser = super::args::sampler)]
    pub sampler: Option<texshade_pipeline::texture::Precision>,
}

/// `texshade bench SCENE.toml` with the scene options `args`.
pub fn run(path: &str, args: &SceneArgs, json: bool) -> CmdResult {
    let engine = args.engine.clone().unwrap_or(RenderEngine::Vm);
    run_scene_at(
        path,
        args.size.as_deref(),
        args.frames.unwrap_or(20),
        &engine,
        args.sampler,
        json,
    )
}

/// The `bench` subcommand for a scene file, at the scene's sampler precision.
pub fn run_scene(
    path: &str,
    size: Option<&str>,
    frames: usize,
    engine: &RenderEngine,
    json: bool,
) -> CmdResult {
    run_scene_at(path, size, frames, engine, None, json)
}

/// The `bench` subcommand for a scene file, at precision `sampler` (the scene's if `None`).
fn run_scene_at(
    path: &str,
    size: Option<&str>,
    frames: usize,
    engine: &RenderEngine,
    sampler: Option<texshade_pipeline::texture::Precision>,
    json: bool,
) -> CmdResult {
    let size = match size {
        Some(s) => Some(parse_size(s).map_err(|e| Failure::Usage(format!("error: --size: {e}")))?),
        None => None,
    };
    if frames == 0 {
        return Err(Failure::Usage(
            "error: --frames: at least one frame is needed".into(),
        ));
    }
    let mut scene = Scene::load(Path::new(path)).map_err(|e| Failure::from(&e))?;
    if let Some(p) = sampler {
        scene.set_sampler(p);
    }
    super::source::print_material_warnings(&scene);
    let b = bench_scene(&scene, path, size, frames, engine.kind()?)
        .map_err(|e| Failure::Error(format!("error: {e}")))?;
    if json {
        let text = serde_json::to_string(&b)
            .map_err(|e| Failure::Error(format!("error: cannot encode the result: {e}")))?;
        println!("{text}");
    } else {
        println!(
            "{}: {}x{}, engine {}, sampler {}, {} geometry pass(es), {} threads: {:.2} ms/frame (median of {}, {:.2} to {:.2}), {:.1} Mfragments/s",
            b.scene,
            b.size[0],
            b.size[1],
            b.engine,
            b.sampler,
            b.geometry_passes,
            b.threads,
            b.ms_per_frame,
            b.frames,
            b.ms_min,
            b.ms_max,
            b.mfrag_per_s
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn benches_the_default_scene() {
        let scene = Scene::default_scene().unwrap();
        let b = bench_scene(&scene, "default", Some((32, 32)), 3, EngineKind::Vm).unwrap();
        assert_eq!(b.frames, 3);
        assert!(b.fragments > 0 && b.fragments <= 32 * 32);
        assert!(b.ms_min <= b.ms_per_frame && b.ms_per_frame <= b.ms_max);
        assert!(b.mfrag_per_s > 0.0);
        let j = serde_json::to_value(&b).unwrap();
        assert!(j["mfrag_per_s"].is_f64() && j["ms_per_frame"].is_f64());
        assert_eq!(j["isa"], texshade_vm::exec::Isa::detect().name());
    }

    #[test]
    fn bad_arguments_are_usage_errors() {
        let e = run_scene("x.toml", Some("0x0"), 1, &RenderEngine::Vm, true).unwrap_err();
        assert_eq!(e.exit_code(), 2);
        let e = run_scene("x.toml", None, 0, &RenderEngine::Vm, true).unwrap_err();
        assert_eq!(e.exit_code(), 2);
        let e = run_scene("/nonexistent.toml", None, 1, &RenderEngine::Vm, true).unwrap_err();
        assert_eq!(e.exit_code(), 1);
    }
}
