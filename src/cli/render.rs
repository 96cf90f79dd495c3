//! `texshade render [SCENE] [-o FILE.png] [--size WxH] [--engine E]`, E one of `naive`,
//! `vm`, `lowp`, `multipass`, `multipass-float`, `multipass=FILE`.
//!
//! Renders the scene (the embedded default scene when none is given), writes the PNG
//! atomically (nothing is left at the output path on failure) and prints a one-line
//! summary to standard error. Long renders on a terminal show a bar of tiles done
//! ([`super::progress`]); `--quiet` hides it. The warnings of the material shaders go to
//! standard error first, `--quiet` or not.

use std::time::Instant;

use texshade_compiler::multipass::Target;
use texshade_pipeline::raster::tile_count;
use texshade_pipeline::{engines, render_observed, EngineKind, RenderOptions, Scene};

use super::output;
use super::{progress, source, CmdResult, Failure};

/// The engine that shades the fragments (`--engine`, parsed by [`parse_engine`]).
#[derive(Clone, Debug, PartialEq, Eq, Default)]
pub enum RenderEngine {
    /// `naive`: the naive stack interpreter, one fragment at a time.
    Naive,
    /// `vm`: the compiled program on the batched VM (the same image as `naive`, bit for
    /// bit).
    #[default]
    Vm,
    /// `lowp`: the compiled program in 16-bit fixed point (within the compiler's error
    /// bound; refused for programs with no bound).
    Lowp,
    /// `multipass`: fixed-function passes on the 1999 target, unsigned 8-bit buffers.
    Multipass1999,
    /// `multipass-float`: the same passes with signed float buffers (the naive image bit
    /// for bit).
    MultipassFloat,
    /// `multipass=FILE`: passes on the multitexture target described by FILE.
    MultipassFile(String),
}

/// `naive`, `vm`, `lowp`, `multipass`, `multipass-float` or `multipass=FILE`.
pub fn parse_engine(s: &str) -> Result<RenderEngine, String> {
    Ok(match s {
        "naive" => RenderEngine::Naive,
        "vm" => RenderEngine::Vm,
        "lowp" => RenderEngine::Lowp,
        "multipass" => RenderEngine::Multipass1999,
        "multipass-float" => RenderEngine::MultipassFloat,
        _ => match s.split_once('=') {
            Some(("multipass", file)) if !file.is_empty() => {
                RenderEngine::MultipassFile(file.to_string())
            }
            _ => {
                return Err(format!(
                    "unknown engine `{s}` (expected naive, vm, lowp, multipass, \
                     multipass-float or multipass=FILE)"
                ))
            }
        },
    })
}

impl RenderEngine {
    /// The pipeline's engine; a target file is read here (and kept for the life of the
    /// process, as [`EngineKind::Multipass`] holds a `&'static` target).
    pub fn kind(&self) -> Result<EngineKind, Failure> {
        Ok(match self {
            RenderEngine::Naive => EngineKind::Naive,
            RenderEngine::Vm => EngineKind::Vm,
            RenderEngine::Lowp => EngineKind::Lowp,
            RenderEngine::Multipass1999 => EngineKind::multipass_1999(),
            RenderEngine::MultipassFloat => EngineKind::multipass_float(),
            RenderEngine::MultipassFile(file) => {
                let text = super::source::read_description(file)?;
                let target = Target::from_toml(&text)
                    .map_err(|e| Failure::Error(format!("error: {file}: {e}")))?;
                EngineKind::Multipass(Box::leak(Box::new(target)))
            }
        })
    }
}

#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    /// Scene file (TOML); with none, the embedded default scene.
    pub scene: Option<String>,
    /// Output PNG file (`-`: standard output, and the summary goes to standard error).
    #[arg(short = 'o', long = "output", default_value = "texshade.png")]
    pub output: String,
    /// Image size as WIDTHxHEIGHT (overrides the scene's).
    #[arg(long)]
    pub size: Option<String>,
    /// Which engine shades the fragments: naive, vm, lowp, multipass (1999 8-bit
    /// passes), multipass-float or multipass=FILE (a multitexture target file).
    #[arg(long, value_parser = parse_engine, default_value = "vm")]
    pub engine: RenderEngine,
    /// Sampler precision: exact (f32, the oracle) or unorm8 (8-bit textures filtered in
    /// fixed point, within 2/255 bilinear); default the scene's `sampler`.
    #[arg(long, value_parser = super::args::sampler)]
    pub sampler: Option<texshade_pipeline::texture::Precision>,
    /// No progress bar (it is shown only on a terminal, for renders of 2^20 pixels or more).
    #[arg(short = 'q', long)]
    pub quiet: bool,
}

/// `WxH` with both sides in 1..=16384.
pub fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("`{s}` is not a size: expected WIDTHxHEIGHT, e.g. 512x512"))?;
    let side = |t: &str| -> Result<u32, String> {
        let v: u32 = t
            .trim()
            .parse()
            .map_err(|_| format!("`{t}` in `{s}` is not a positive integer"))?;
        if v == 0 || v > texshade_pipeline::scene::MAX_SIZE {
            return Err(format!(
                "{v} in `{s}` is out of range (1 to {})",
                texshade_pipeline::scene::MAX_SIZE
            ));
        }
        Ok(v)
    };
    Ok((side(w)?, side(h)?))
}

pub fn run(args: &RenderArgs) -> CmdResult {
    let size = match &args.size {
        Some(s) => Some(parse_size(s).map_err(|e| Failure::Usage(format!("error: --size: {e}")))?),
        None => None,
    };
    let output = output::plan(&args.output)?;
    let mut scene = match &args.scene {
        Some(path) => source::load_scene_apart_from(path, &[&output], &[])?,
        None => Scene::default_scene().map_err(|e| Failure::from(&e))?,
    };
    if let Some(p) = args.sampler {
        scene.set_sampler(p);
    }
    source::print_material_warnings(&scene);
    let opts = RenderOptions {
        size,
        keep_f32: false,
        engine: args.engine.kind()?,
    };
    let start = Instant::now();
    let engines =
        engines(&scene, opts.engine).map_err(|e| Failure::Error(format!("error: {e}")))?;
    let (w, h) = size.unwrap_or((scene.width, scene.height));
    let bar = progress::tile_bar(tile_count(w, h), w as u64 * h as u64, args.quiet);
    let mut out = render_observed(&scene, &engines, &opts, &|k| bar.inc(k))
        .map_err(|e| Failure::Error(format!("error: {e}")))?;
    bar.finish_and_clear();
    out.elapsed = start.elapsed();
    let png = out
        .framebuffer
        .encode_png()
        .map_err(|e| Failure::Error(format!("error: {e}")))?;
    output.write(&png)?;
    let ms = out.elapsed.as_secs_f64() * 1e3;
    let frags = out.stats.fragments;
    let rate = if ms > 0.0 {
        frags as f64 / (ms * 1e3)
    } else {
        0.0
    };
    let passes = if matches!(opts.engine, EngineKind::Multipass(_)) {
        format!(", {} geometry passes", out.geometry_passes)
    } else {
        String::new()
    };
    // The depth passes ran when the scene was resolved (they do not depend on the view).
    let shadows = if scene.shadows.iter().flatten().count() > 0 {
        format!(
            " (+ {:.1} ms of shadow-map depth passes at load)",
            scene.shadow_pass.as_secs_f64() * 1e3
        )
    } else {
        String::new()
    };
    eprintln!(
        "{}: {}x{}, {} fragments{passes}, {:.1} ms, {:.2} Mfragments/s{shadows}",
        args.output, out.framebuffer.width, out.framebuffer.height, frags, ms, rate
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes() {
        assert_eq!(parse_size("64x32"), Ok((64, 32)));
        assert!(parse_size("64").is_err());
        assert!(parse_size("0x4").is_err());
        assert!(parse_size("100000x4").is_err());
        assert!(parse_size("ax4").is_err());
    }

    #[test]
    fn engines() {
        assert_eq!(parse_engine("vm"), Ok(RenderEngine::Vm));
        assert_eq!(parse_engine("multipass"), Ok(RenderEngine::Multipass1999));
        assert_eq!(
            parse_engine("multipass=t.toml"),
            Ok(RenderEngine::MultipassFile("t.toml".into()))
        );
        assert!(parse_engine("multipass=").is_err());
        assert!(parse_engine("gpu").is_err());
        let e = RenderEngine::MultipassFile("/nonexistent.toml".into()).kind();
        assert_eq!(e.unwrap_err().exit_code(), 1);
    }
}
