//! `texshade reference SCENE [-o REF.png] [--size WxH] [--engine E | --against IMAGE.png]
//! [--render OUT.png] [--error-map ERR.png] [--scale S] [--json]`.
//!
//! Renders the exact f64 reference of the scene ([`texshade_pipeline::reference`]) to
//! `-o` (default `reference.png`, 8-bit). With `--engine naive|vm|lowp` the scene is also
//! rendered by that engine at the same size and its unquantised colours are compared with
//! the reference (`--render` writes that image); with `--against IMAGE.png` a PNG of the
//! same size is compared instead (its 8-bit values, so the error includes the 8-bit
//! quantisation). The metrics (RMSE, max, PSNR over the measured pixels, per channel and
//! overall) go to standard output, as text or with `--json` as JSON; materials without an
//! exact model are named and their pixels left out. `--error-map` writes the false-colour
//! map of the largest channel error per pixel: black 0, through blue, cyan, green and
//! yellow, to red at `--scale` (default 0.1) and above; background grey, unmeasured
//! magenta. Every file is written whole (temporary file + rename).

use std::path::Path;

use serde::Serialize;
use texshade_pipeline::framebuffer::Framebuffer;
use texshade_pipeline::reference::{self, Coverage, Metrics, ReferenceImage, ReferenceOptions};
use texshade_pipeline::texture::{Filter, Format, Texture, Wrap};
use texshade_pipeline::{render, RenderOptions};

use super::output::{self, Batch, Planned};
use super::render::{parse_engine, parse_size, RenderEngine};
use super::{CmdResult, Failure};

#[derive(clap::Args, Debug)]
pub struct ReferenceArgs {
    /// Scene file (TOML).
    pub scene: String,
    /// Output PNG of the reference (`-`: standard output; the report then goes to
    /// standard error).
    #[arg(short = 'o', long = "output", default_value = "reference.png")]
    pub output: String,
    /// Image size as WIDTHxHEIGHT (overrides the scene's).
    #[arg(long)]
    pub size: Option<String>,
    /// Render the scene with this engine (as `render --engine`) and compare its
    /// unquantised colours.
    #[arg(long, value_parser = parse_engine, conflicts_with = "against")]
    pub engine: Option<RenderEngine>,
    /// Compare this PNG (same size) with the reference.
    #[arg(long)]
    pub against: Option<String>,
    /// With --engine: write the engine's image here.
    #[arg(long, requires = "engine")]
    pub render: Option<String>,
    /// Write the false-colour error map here (needs --engine or --against).
    #[arg(long)]
    pub error_map: Option<String>,
    /// The error shown as full red in the error map.
    #[arg(long, default_value_t = 0.1)]
    pub scale: f64,
    /// Print the metrics as JSON.
    #[arg(long)]
    pub json: bool,
}

fn error(e: impl std::fmt::Display) -> Failure {
    Failure::Error(format!("error: {e}"))
}

/// A PSNR as JSON: a number, or `null` when infinite (identical images).
fn psnr_json(p: f64) -> Option<f64> {
    p.is_finite().then_some(p)
}

/// The metrics as the CLI prints them in JSON.
#[derive(Clone, Debug, Serialize)]
pub struct MetricsJson {
    pub pixels: usize,
    pub unmeasured_pixels: usize,
    pub rmse: f64,
    pub max: f64,
    pub psnr: Option<f64>,
    pub psnr_infinite: bool,
    pub rmse_rgb: [f64; 3],
    pub max_rgb: [f64; 3],
}

impl From<&Metrics> for MetricsJson {
    fn from(m: &Metrics) -> MetricsJson {
        MetricsJson {
            pixels: m.pixels,
            unmeasured_pixels: m.unmeasured,
            rmse: m.rmse_all,
            max: m.max_all,
            psnr: psnr_json(m.psnr),
            psnr_infinite: m.psnr.is_infinite(),
            rmse_rgb: m.rmse,
            max_rgb: m.max,
        }
    }
}

#[derive(Serialize)]
struct Report<'a> {
    scene: &'a str,
    size: [u32; 2],
    reference_ms: f64,
    unmeasured: Vec<[String; 2]>,
    metrics: Option<MetricsJson>,
}

/// The reference as an 8-bit framebuffer (row 0 = bottom).
pub fn reference_framebuffer(r: &ReferenceImage) -> Framebuffer {
    Framebuffer {
        width: r.width,
        height: r.height,
        rgba8: r
            .rgba
            .iter()
            .map(|p| p.map(|c| texshade_pipeline::framebuffer::quantise(c as f32)))
            .collect(),
        rgba32f: None,
    }
}

/// A PNG as linear `[0, 1]` colours, row 0 = bottom (the framebuffer's order).
fn load_image(path: &str, width: u32, height: u32) -> Result<Vec<[f32; 4]>, Failure> {
    let tex = Texture::load_png(
        Path::new(path),
        Format::Unsigned,
        Filter::Nearest,
        Wrap::Clamp,
    )
    .map_err(|e| error(format!("--against: {e}")))?;
    let level = &tex.levels[0];
    if (level.width, level.height) != (width, height) {
        return Err(error(format!(
            "--against: `{path}` is {}x{}, the reference {width}x{height}",
            level.width, level.height
        )));
    }
    // The texture's row 0 is the PNG's first row, the top of the picture.
    Ok(level
        .texels
        .chunks(width as usize)
        .rev()
        .flatten()
        .copied()
        .collect())
}

/// The error map of `image` against `r`, as PNG bytes.
pub fn error_map_png(
    r: &ReferenceImage,
    image: &[[f32; 4]],
    scale: f64,
) -> Result<Vec<u8>, Failure> {
    let map = reference::error_map(r, image, scale).map_err(error)?;
    Framebuffer {
        width: r.width,
        height: r.height,
        rgba8: map,
        rgba32f: None,
    }
    .encode_png()
    .map_err(error)
}

pub fn run(args: &ReferenceArgs) -> CmdResult {
    let size = match &args.size {
        Some(s) => Some(parse_size(s).map_err(|e| Failure::Usage(format!("error: --size: {e}")))?),
        None => None,
    };
    if args.error_map.is_some() && args.engine.is_none() && args.against.is_none() {
        return Err(Failure::Usage(
            "error: --error-map needs an image to compare: --engine or --against".into(),
        ));
    }
    if !(args.scale > 0.0 && args.scale.is_finite()) {
        return Err(Failure::Usage(format!(
            "error: --scale {} must be positive",
            args.scale
        )));
    }
    // Every output checked, and kept apart from the inputs and each other, before any work.
    let out_ref = output::plan(&args.output)?;
    let out_render = args.render.as_deref().map(output::plan).transpose()?;
    let out_map = args.error_map.as_deref().map(output::plan).transpose()?;
    let planned: Vec<&Planned> = [Some(&out_ref), out_render.as_ref(), out_map.as_ref()]
        .into_iter()
        .flatten()
        .collect();
    let against: Vec<&str> = args.against.iter().map(String::as_str).collect();
    let scene = super::source::load_scene_apart_from(&args.scene, &planned, &against)?;
    let report_to_stderr = planned.iter().any(|p| p.is_stdout());
    super::source::print_material_warnings(&scene);
    let t0 = std::time::Instant::now();
    let r = reference::render(&scene, &ReferenceOptions::for_scene(&scene, size)).map_err(error)?;
    let reference_ms = t0.elapsed().as_secs_f64() * 1e3;
    // An RMSE over no pixel is no measurement (it printed 0 and PSNR inf): refused before
    // the engine renders.
    if r.coverage.iter().all(|c| !matches!(c, Coverage::Measured)) {
        let mut why = format!(
            "error: {}: nothing was measured: no pixel shows a material with an exact model",
            args.scene
        );
        for (m, reason) in &r.unmeasured {
            why.push_str(&format!("\n  material `{m}`: {reason}"));
        }
        return Err(Failure::Error(why));
    }
    let mut batch = Batch::default();
    let image = match (&args.engine, &args.against) {
        (Some(engine), _) => {
            let out = render(
                &scene,
                &RenderOptions {
                    size: Some((r.width, r.height)),
                    keep_f32: true,
                    engine: engine.kind()?,
                },
            )
            .map_err(error)?;
            if let Some(o) = out_render {
                let png = out.framebuffer.encode_png().map_err(error)?;
                batch.add(o, png);
            }
            out.framebuffer.rgba32f
        }
        (None, Some(path)) => Some(load_image(path, r.width, r.height)?),
        (None, None) => None,
    };
    let metrics = match &image {
        Some(img) => Some(reference::compare(&r, img).map_err(error)?),
        None => None,
    };
    batch.add(
        out_ref,
        reference_framebuffer(&r).encode_png().map_err(error)?,
    );
    if let (Some(o), Some(img)) = (out_map, &image) {
        batch.add(o, error_map_png(&r, img, args.scale)?);
    }
    batch.commit()?;
    let mut report = String::new();
    write_report(args, &r, reference_ms, metrics.as_ref(), &mut report)?;
    if report_to_stderr {
        eprint!("{report}");
    } else {
        print!("{report}");
    }
    Ok(())
}

/// The report `reference` prints: the JSON with `--json`, else the text summary.
fn write_report(
    args: &ReferenceArgs,
    r: &ReferenceImage,
    reference_ms: f64,
    metrics: Option<&Metrics>,
    out: &mut String,
) -> CmdResult {
    use std::fmt::Write;
    let w = |e: std::fmt::Error| error(e);
    if args.json {
        let report = Report {
            scene: &args.scene,
            size: [r.width, r.height],
            reference_ms,
            unmeasured: r
                .unmeasured
                .iter()
                .map(|(m, why)| [m.clone(), why.clone()])
                .collect(),
            metrics: metrics.map(MetricsJson::from),
        };
        let text = serde_json::to_string_pretty(&report).map_err(error)?;
        writeln!(out, "{text}").map_err(w)?;
        return Ok(());
    }
    writeln!(
        out,
        "{}: {}x{} reference in {reference_ms:.0} ms",
        args.output, r.width, r.height
    )
    .map_err(w)?;
    for (m, why) in &r.unmeasured {
        writeln!(out, "material `{m}`: not measured ({why})").map_err(w)?;
    }
    if let Some(m) = metrics {
        let psnr = if m.psnr.is_infinite() {
            "inf".to_string()
        } else {
            format!("{:.2}", m.psnr)
        };
        writeln!(
            out,
            "pixels {} measured, {} unmeasured\nrmse  {:.6}  (r {:.6} g {:.6} b {:.6})\n\
             max   {:.6}  (r {:.6} g {:.6} b {:.6})\npsnr  {psnr} dB",
            m.pixels,
            m.unmeasured,
            m.rmse_all,
            m.rmse[0],
            m.rmse[1],
            m.rmse[2],
            m.max_all,
            m.max[0],
            m.max[1],
            m.max[2]
        )
        .map_err(w)?;
        if let Some(path) = &args.error_map {
            writeln!(out, "{path}: error map, full red at {}", args.scale).map_err(w)?;
        }
    }
    Ok(())
}
