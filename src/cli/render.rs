//! `texshade render [SCENE] [-o FILE.png] [--size WxH] [--engine naive|vm|lowp]`.
//!
//! Renders the scene (the embedded default scene when none is given), writes the PNG
//! atomically (nothing is left at the output path on failure) and prints a one-line
//! summary to standard error.

use std::path::Path;

use texshade_pipeline::{render, EngineKind, RenderOptions, Scene};

use super::{CmdResult, Failure};

/// The engine that shades the fragments.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum RenderEngine {
    /// The naive stack interpreter, one fragment at a time.
    Naive,
    /// The compiled program on the batched VM (the same image as `naive`, bit for bit).
    #[default]
    Vm,
    /// The compiled program in 16-bit fixed point (within the compiler's error bound;
    /// refused for programs with no bound).
    Lowp,
}

impl From<RenderEngine> for EngineKind {
    fn from(e: RenderEngine) -> EngineKind {
        match e {
            RenderEngine::Naive => EngineKind::Naive,
            RenderEngine::Vm => EngineKind::Vm,
            RenderEngine::Lowp => EngineKind::Lowp,
        }
    }
}

#[derive(clap::Args, Debug)]
pub struct RenderArgs {
    /// Scene file (TOML); with none, the embedded default scene.
    pub scene: Option<String>,
    /// Output PNG file.
    #[arg(short = 'o', long = "output", default_value = "texshade.png")]
    pub output: String,
    /// Image size as WIDTHxHEIGHT (overrides the scene's).
    #[arg(long)]
    pub size: Option<String>,
    /// Which engine shades the fragments.
    #[arg(long, value_enum, default_value = "vm")]
    pub engine: RenderEngine,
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
    let scene = match &args.scene {
        Some(path) => Scene::load(Path::new(path)),
        None => Scene::default_scene(),
    }
    .map_err(|e| Failure::Error(format!("error: {e}")))?;
    let opts = RenderOptions {
        size,
        keep_f32: false,
        engine: args.engine.into(),
    };
    let out = render(&scene, &opts).map_err(|e| Failure::Error(format!("error: {e}")))?;
    out.framebuffer
        .write_png(Path::new(&args.output))
        .map_err(|e| Failure::Error(format!("error: {e}")))?;
    let ms = out.elapsed.as_secs_f64() * 1e3;
    let frags = out.stats.fragments;
    let rate = if ms > 0.0 {
        frags as f64 / (ms * 1e3)
    } else {
        0.0
    };
    eprintln!(
        "{}: {}x{}, {} fragments, {:.1} ms, {:.2} Mfragments/s",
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
}
