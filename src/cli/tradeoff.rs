//! `texshade tradeoff SCENE [--quick] [--out-dir DIR] [--name NAME] [--size WxH]
//! [--frames K]`: what every method costs against what it gets wrong.
//!
//! The exact reference ([`texshade_pipeline::reference`]) is rendered once; then for each
//! point of the sweep the scene is reloaded with the point's settings forced on every
//! `brdf` material ([`texshade_pipeline::brdf::material::Override`]), its engines built
//! (compilation outside the timing), one frame rendered with unquantised colours for the
//! error (RMSE, max, PSNR against the reference over the measured pixels) and then `K`
//! timed frames, as `texshade bench SCENE` times them: the median wall time (with the
//! fastest and slowest) and the median CPU time of all the process's threads per frame.
//! The chart and the Pareto front rank by the CPU time: a sweep takes minutes, and on a
//! shared machine the wall time of one point moved 2-10x with the other work of those
//! minutes (the session-8 fig6 sweep timed `naive` at R = 8 slower than at R = 32), where
//! the CPU time counts only the frame's own work.
//!
//! The sweep (a scene without `brdf` materials has one point per engine):
//!
//! * full: engines `naive`, `vm`, `lowp` x `N` = 1..5 terms x `R` = 8, 16, 32 with 8-bit
//!   factor textures, plus `float` textures at `R` = 16 for `vm` and `lowp`, the
//!   multipass engine on the 1999 target (8-bit buffers) and the float target at `R` = 16,
//!   8-bit factors, and `vm` and `lowp` with the `unorm8` sampler
//!   ([`texshade_pipeline::texture::unorm8`]: 8-bit textures filtered in fixed point) at
//!   `R` = 16, 8-bit factors; `K` = 5;
//! * `--quick`: `vm` at `N` = 1 and 3, `lowp` at `N` = 1, and `lowp` with `unorm8` at
//!   `N` = 1, `R` = 8, 8-bit, 24 x 24, `K` = 1 (for the end-to-end test).
//!
//! A scene without `brdf` materials sweeps `naive`, `vm`, `lowp`, the two multipass
//! targets, and `vm` and `lowp` with `unorm8` (quick: `vm`, `lowp`, `lowp` with `unorm8`).
//! Every other point samples at `exact` precision, whatever the scene file's `sampler`;
//! `--sampler P` keeps only the points at precision `P`.
//!
//! `N` terms are the first `N` of one 5-term fit per `R` (`use_terms`), so a sweep fits
//! each BRDF once per resolution. A `lowp` point whose program the compiler gives no error
//! bound, or a multipass point the planner cannot split into passes, is listed as refused,
//! with the reason, and left out of the chart.
//!
//! What the `unorm8` sampler buys and costs, on `brdf-trio.toml` (256x256, 2 threads,
//! release, Intel Xeon with AVX-512, machine shared: times noisy to some 30 %): at R = 16,
//! 8-bit factors, its RMSE against the reference moves by at most 1e-4 either way (0.10313
//! against 0.10324 at N = 1; the factorisation's error dwarfs the filter's), and `vm N1 R16
//! 8bit unorm8` took 5.8 ms a frame against `vm N1 R16 8bit`'s 6.8, the fastest point of
//! the sweep.
//!
//! Writes `DIR/NAME.csv`, `NAME.json`, `NAME.png` and `NAME.svg` (default `tradeoff`), each
//! whole (temporary file + rename). The chart ([`super::tradeoff_chart`]) has the time per
//! frame on a log axis, the RMSE on a log axis, and the Pareto front (no other point both
//! faster and more accurate) drawn and labelled.

use std::path::Path;
use std::time::Instant;

use texshade_pipeline::brdf::material::{Override, TextureFormat};
use texshade_pipeline::file_limit;
use texshade_pipeline::reference::{self, ReferenceImage, ReferenceOptions};
use texshade_pipeline::scene::SceneDocument;
use texshade_pipeline::texture::Precision;
use texshade_pipeline::{engines, render_with, EngineKind, RenderOptions, Scene};

use super::clock::process_cpu_time;
use super::output::{self, Batch};
use super::reference::MetricsJson;
use super::render::parse_size;
pub use super::tradeoff_table::{csv, mark_pareto, Point, Refused, Table};
use super::{CmdResult, Failure};

#[derive(clap::Args, Debug)]
pub struct TradeoffArgs {
    /// Scene file (TOML).
    pub scene: String,
    /// A small sweep (four points with BRDF materials, three without, 24x24, one frame each) for tests.
    #[arg(long)]
    pub quick: bool,
    /// Directory for the CSV, JSON, PNG and SVG (created if missing).
    #[arg(long, default_value = ".")]
    pub out_dir: String,
    /// File name stem of the outputs.
    #[arg(long, default_value = "tradeoff")]
    pub name: String,
    /// Image size as WIDTHxHEIGHT (default: the scene's; --quick: 24x24).
    #[arg(long)]
    pub size: Option<String>,
    /// Timed frames per point, 1 to 10000 (default 5; --quick: 1).
    #[arg(long, value_parser = super::args::count(super::args::MAX_FRAMES))]
    pub frames: Option<usize>,
    /// Only the points at this sampler precision (exact or unorm8; default both).
    #[arg(long, value_parser = super::args::sampler)]
    pub sampler: Option<Precision>,
}

/// One method of the sweep.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Method {
    pub engine: EngineKind,
    /// `None` for a scene without `brdf` materials.
    pub terms: Option<usize>,
    pub resolution: Option<usize>,
    pub format: Option<TextureFormat>,
    /// How the 8-bit textures are filtered.
    pub sampler: Precision,
}

impl Method {
    pub fn label(&self) -> String {
        let base = match (self.terms, self.resolution, self.format) {
            (Some(n), Some(r), Some(f)) => {
                format!("{} N{n} R{r} {}", self.engine.name(), f.name())
            }
            _ => self.engine.name(),
        };
        match self.sampler {
            Precision::Exact => base,
            p => format!("{base} {}", p.name()),
        }
    }

    /// The same method with the `unorm8` sampler.
    fn unorm8(self) -> Method {
        Method {
            sampler: Precision::Unorm8,
            ..self
        }
    }
}

/// The methods of the sweep.
pub fn methods(brdf: bool, quick: bool) -> Vec<Method> {
    let plain = |engine| Method {
        engine,
        terms: None,
        resolution: None,
        format: None,
        sampler: Precision::Exact,
    };
    let point = |engine, n, r, f| Method {
        engine,
        terms: Some(n),
        resolution: Some(r),
        format: Some(f),
        sampler: Precision::Exact,
    };
    let eight = TextureFormat::EightBit;
    match (brdf, quick) {
        (false, true) => vec![
            plain(EngineKind::Vm),
            plain(EngineKind::Lowp),
            plain(EngineKind::Lowp).unorm8(),
        ],
        (false, false) => vec![
            plain(EngineKind::Naive),
            plain(EngineKind::Vm),
            plain(EngineKind::Lowp),
            plain(EngineKind::multipass_1999()),
            plain(EngineKind::multipass_float()),
            plain(EngineKind::Vm).unorm8(),
            plain(EngineKind::Lowp).unorm8(),
        ],
        (true, true) => vec![
            point(EngineKind::Vm, 1, 8, eight),
            point(EngineKind::Vm, 3, 8, eight),
            point(EngineKind::Lowp, 1, 8, eight),
            point(EngineKind::Lowp, 1, 8, eight).unorm8(),
        ],
        (true, false) => {
            let mut v = Vec::new();
            for r in [8, 16, 32] {
                for n in 1..=5 {
                    for e in [EngineKind::Naive, EngineKind::Vm, EngineKind::Lowp] {
                        v.push(point(e, n, r, eight));
                    }
                }
            }
            for n in 1..=5 {
                for e in [EngineKind::Vm, EngineKind::Lowp] {
                    v.push(point(e, n, 16, TextureFormat::Float));
                }
                for e in [EngineKind::multipass_1999(), EngineKind::multipass_float()] {
                    v.push(point(e, n, 16, eight));
                }
                for e in [EngineKind::Vm, EngineKind::Lowp] {
                    v.push(point(e, n, 16, eight).unorm8());
                }
            }
            v
        }
    }
}

fn error(e: impl std::fmt::Display) -> Failure {
    Failure::Error(format!("error: {e}"))
}

/// Resolve, render and time one method. `Ok(Err(reason))` when the engine refuses it.
fn measure(
    doc: &SceneDocument,
    dir: &Path,
    m: &Method,
    max_terms: usize,
    reference: &ReferenceImage,
    frames: usize,
) -> Result<Result<Point, String>, Failure> {
    let scene = match m.terms {
        Some(n) => {
            let mut doc = doc.clone();
            doc.file.override_brdf(&Override {
                terms: Some(max_terms),
                use_terms: Some(n),
                resolution: m.resolution,
                format: m.format,
            });
            Scene::from_document(&doc, dir)
        }
        None => Scene::from_document(doc, dir),
    }
    .map_err(|e| Failure::from(&e))?;
    let mut scene = scene;
    scene.set_sampler(m.sampler);
    let engines = match engines(&scene, m.engine) {
        Ok(e) => e,
        Err(e) if !matches!(m.engine, EngineKind::Naive | EngineKind::Vm) => {
            return Ok(Err(e.to_string()))
        }
        Err(e) => return Err(error(e)),
    };
    let size = Some((reference.width, reference.height));
    let mut opts = RenderOptions {
        size,
        keep_f32: true,
        engine: m.engine,
    };
    let out = render_with(&scene, &engines, &opts).map_err(error)?;
    let colours = out
        .framebuffer
        .rgba32f
        .ok_or_else(|| error("the renderer kept no f32 colours"))?;
    let metrics = reference::compare(reference, &colours).map_err(error)?;
    opts.keep_f32 = false;
    let mut times = Vec::with_capacity(frames);
    let mut cpu = Vec::with_capacity(frames);
    for _ in 0..frames {
        let (t0, c0) = (Instant::now(), process_cpu_time());
        render_with(&scene, &engines, &opts).map_err(error)?;
        times.push(t0.elapsed().as_secs_f64() * 1e3);
        if let (Some(c0), Some(c1)) = (c0, process_cpu_time()) {
            cpu.push((c1 - c0).as_secs_f64() * 1e3);
        }
    }
    times.sort_by(f64::total_cmp);
    cpu.sort_by(f64::total_cmp);
    let fits: Vec<_> = scene
        .materials
        .iter()
        .flat_map(|mat| mat.brdf_fits.iter())
        .collect();
    let mean = |f: &dyn Fn(&texshade_pipeline::brdf::material::FitSummary) -> f64| {
        (!fits.is_empty()).then(|| fits.iter().map(|s| f(s)).sum::<f64>() / fits.len() as f64)
    };
    Ok(Ok(Point {
        label: m.label(),
        engine: m.engine.name(),
        terms: m.terms,
        resolution: m.resolution,
        format: m.format.map(TextureFormat::name),
        sampler: m.sampler.name(),
        ms_per_frame: times[times.len() / 2],
        ms_min: times[0],
        ms_max: times[times.len() - 1],
        cpu_ms_per_frame: (cpu.len() == frames).then(|| cpu[cpu.len() / 2]),
        metrics: (metrics.pixels > 0).then(|| MetricsJson::from(&metrics)),
        fit_relative: mean(&|s| s.relative),
        fit_relative_8bit: mean(&|s| s.relative_8bit),
        pareto: false,
    }))
}

/// Run the sweep on the scene text `text` (paths relative to `dir`).
pub fn sweep(
    text: &str,
    dir: &Path,
    name: &str,
    quick: bool,
    size: Option<(u32, u32)>,
    frames: usize,
    sampler: Option<Precision>,
) -> Result<Table, Failure> {
    let doc = SceneDocument::parse(text, name).map_err(|e| Failure::from(&e))?;
    let scene = Scene::from_document(&doc, dir).map_err(|e| Failure::from(&e))?;
    // Once here: each point below resolves the scene again with its settings forced.
    super::source::print_material_warnings(&scene);
    let size = size.or(quick.then_some((24, 24)));
    let t0 = Instant::now();
    let reference =
        reference::render(&scene, &ReferenceOptions::for_scene(&scene, size)).map_err(error)?;
    let reference_ms = t0.elapsed().as_secs_f64() * 1e3;
    let mut list = methods(doc.file.has_brdf(), quick);
    list.retain(|m| sampler.is_none_or(|p| p == m.sampler));
    let max_terms = list.iter().filter_map(|m| m.terms).max().unwrap_or(1);
    let mut points = Vec::new();
    let mut refused = Vec::new();
    for m in &list {
        match measure(&doc, dir, m, max_terms, &reference, frames)? {
            Ok(p) => {
                let cpu = p
                    .cpu_ms_per_frame
                    .map_or(String::new(), |c| format!("  cpu {c:>8.2} ms"));
                match &p.metrics {
                    Some(e) => eprintln!(
                        "{:<24} {:>9.2} ms{cpu}  rmse {:.5}  max {:.4}",
                        p.label, p.ms_per_frame, e.rmse, e.max
                    ),
                    None => eprintln!(
                        "{:<24} {:>9.2} ms{cpu}  error not measured",
                        p.label, p.ms_per_frame
                    ),
                }
                points.push(p);
            }
            Err(reason) => {
                eprintln!("{:<24} refused: {reason}", m.label());
                refused.push(Refused {
                    label: m.label(),
                    reason,
                });
            }
        }
    }
    mark_pareto(&mut points);
    Ok(Table {
        scene: name.to_string(),
        size: [reference.width, reference.height],
        frames,
        threads: texshade_pipeline::render::threads(),
        reference_ms,
        unmeasured: reference
            .unmeasured
            .iter()
            .map(|(m, why)| [m.clone(), why.clone()])
            .collect(),
        points,
        refused,
    })
}

pub fn run(args: &TradeoffArgs) -> CmdResult {
    let size = match &args.size {
        Some(s) => Some(parse_size(s).map_err(|e| Failure::Usage(format!("error: --size: {e}")))?),
        None => None,
    };
    let frames = args.frames.unwrap_or(if args.quick { 1 } else { 5 });
    if frames == 0 {
        return Err(Failure::Usage(
            "error: --frames: at least one frame is needed".into(),
        ));
    }
    if args.name.is_empty() || args.name.contains(['/', '\\']) {
        return Err(Failure::Usage(format!(
            "error: --name `{}` must be a plain file name stem",
            args.name
        )));
    }
    let path = Path::new(&args.scene);
    let text = file_limit::read_text(path, file_limit::MAX_SCENE_BYTES)
        .map_err(|e| error(format!("cannot read `{}`: {e}", args.scene)))?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    // The four outputs checked before the sweep (minutes), written all or none after it.
    std::fs::create_dir_all(&args.out_dir)
        .map_err(|e| error(format!("cannot create `{}`: {e}", args.out_dir)))?;
    let out = |ext: &str| {
        output::plan(
            &Path::new(&args.out_dir)
                .join(format!("{}.{ext}", args.name))
                .display()
                .to_string(),
        )
    };
    let (o_csv, o_json, o_png, o_svg) = (out("csv")?, out("json")?, out("png")?, out("svg")?);
    let named: Vec<String> = SceneDocument::parse(&text, &args.scene)
        .map_err(|e| Failure::from(&e))?
        .file
        .files(&dir)
        .iter()
        .map(|p| p.display().to_string())
        .collect();
    let mut inputs = vec![args.scene.as_str()];
    inputs.extend(named.iter().map(String::as_str));
    output::Planned::distinct(&[&o_csv, &o_json, &o_png, &o_svg], &inputs)?;
    let table = sweep(
        &text,
        &dir,
        &args.scene,
        args.quick,
        size,
        frames,
        args.sampler,
    )?;
    if table.points.is_empty() {
        return Err(error("no method could be measured"));
    }
    let json = serde_json::to_string_pretty(&table).map_err(error)?;
    let (png, svg, labelled) = super::tradeoff_chart::draw(&table).map_err(error)?;
    let mut batch = Batch::default();
    batch.add(o_csv, csv(&table).into_bytes());
    batch.add(o_json, json.into_bytes());
    batch.add(o_png, png);
    batch.add(o_svg, svg.into_bytes());
    batch.commit()?;
    let unmeasured = table.points.iter().filter(|p| p.metrics.is_none()).count();
    println!(
        "{}: {} points ({} refused), {} on the Pareto front; reference {:.0} ms; wrote {}.{{csv,json,png,svg}}{}{}",
        args.scene,
        table.points.len(),
        table.refused.len(),
        table.points.iter().filter(|p| p.pareto).count(),
        table.reference_ms,
        Path::new(&args.out_dir).join(&args.name).display(),
        if labelled {
            ""
        } else {
            " (no font found: chart without text; set TEXSHADE_FONT to a .ttf)"
        },
        match unmeasured {
            0 => String::new(),
            n => format!(
                "\nnote: {n} of the points have no measured error (no pixel shows a material with an exact model): timed, listed, and left off the chart"
            ),
        }
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sweeps_have_the_documented_sizes() {
        assert_eq!(methods(true, false).len(), 75);
        assert_eq!(methods(true, true).len(), 4);
        assert_eq!(methods(false, false).len(), 7);
        let u = methods(true, false)
            .into_iter()
            .filter(|m| m.sampler == Precision::Unorm8)
            .count();
        assert_eq!(u, 10);
        assert_eq!(
            methods(false, true)[2].label(),
            "lowp unorm8",
            "the precision shows in the label"
        );
    }
}
