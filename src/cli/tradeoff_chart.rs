//! The speed-against-accuracy chart of `texshade tradeoff` (plotters, PNG and SVG).
//!
//! Time per frame on the x axis (the CPU time of all threads, [`Point::cost_ms`]), RMSE
//! against the reference on the y axis, both logarithmic; one colour per engine (another for
//! `vm` and `lowp` with the `unorm8` sampler), a filled circle for 8-bit factor textures and a
//! triangle for float ones (a cross for scenes without BRDF materials); the Pareto front
//! is a black line through its points, each ringed and labelled with its method.
//!
//! Text needs a font, and plotters' bitmap and SVG backends both measure text with the one
//! registered through its `ab_glyph` feature (no system font lookup): the first readable
//! of `$TEXSHADE_FONT` and a few usual paths of DejaVu Sans / Liberation Sans is
//! registered. Without one, both images are drawn without any text (points, front and
//! frame only) and the command says so; the CSV and JSON carry the labels either way.

use plotters::coord::Shift;
use plotters::prelude::*;
use std::sync::OnceLock;
use texshade_pipeline::framebuffer::Framebuffer;

use super::tradeoff_table::{Point, Table};

pub const WIDTH: u32 = 1000;
pub const HEIGHT: u32 = 700;

const FONT_PATHS: [&str; 4] = [
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/TTF/DejaVuSans.ttf",
    "/usr/share/fonts/dejavu/DejaVuSans.ttf",
    "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf",
];

/// Registers a font once; whether one is available (the explore chart uses it too).
pub(crate) fn font() -> bool {
    static FONT: OnceLock<bool> = OnceLock::new();
    *FONT.get_or_init(|| {
        let env = std::env::var("TEXSHADE_FONT").ok();
        let paths = env.iter().map(String::as_str).chain(FONT_PATHS);
        for p in paths {
            if let Ok(bytes) = std::fs::read(p) {
                // plotters keeps the font for the whole process: leaked once, by design.
                let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
                if plotters::style::register_font("sans-serif", FontStyle::Normal, bytes).is_ok() {
                    return true;
                }
            }
        }
        false
    })
}

fn engine_colour(engine: &str, sampler: &str) -> RGBColor {
    match (engine, sampler) {
        ("vm", "unorm8") => RGBColor(255, 127, 14),
        ("lowp", "unorm8") => RGBColor(188, 189, 34),
        ("naive", _) => RGBColor(214, 39, 40),
        ("vm", _) => RGBColor(31, 119, 180),
        ("lowp", _) => RGBColor(44, 160, 44),
        (e, _) if e.contains("float") => RGBColor(140, 86, 75),
        _ => RGBColor(148, 103, 189),
    }
}

/// Where a point sits on the chart; `None` for a point without a measured error.
fn xy(p: &Point) -> Option<(f64, f64)> {
    let m = p.metrics.as_ref()?;
    Some((p.cost_ms().max(1e-3), m.rmse.max(1e-6)))
}

/// Ticks of a log axis over `lo..hi`, (labelled, unlabelled): 1, 2, 5 per decade where
/// that gives at least three, every 1..9 where not, and evenly spaced round values when
/// the range is narrower than that (a `--quick` sweep spans a fraction of a decade).
fn log_ticks(lo: f64, hi: f64) -> (Vec<f64>, Vec<f64>) {
    let decades = lo.log10().floor() as i32..=hi.log10().ceil() as i32;
    let within = |mantissas: &[f64]| -> Vec<f64> {
        decades
            .clone()
            .flat_map(|k| mantissas.iter().map(move |m| m * 10f64.powi(k)))
            .filter(|v| (lo..=hi).contains(v))
            .collect()
    };
    let all: Vec<f64> = within(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
    let mut bold = within(&[1.0, 2.0, 5.0]);
    if bold.len() < 3 {
        bold = all.clone();
    }
    if bold.len() < 3 {
        // A round step of at most a third of the range: three to eight ticks.
        let raw = (hi - lo) / 7.5;
        let scale = 10f64.powf(raw.log10().floor());
        let step = [1.0, 2.0, 5.0, 10.0]
            .iter()
            .map(|m| m * scale)
            .find(|&s| s >= raw)
            .unwrap_or(10.0 * scale);
        let first = (lo / step).ceil() as i64;
        bold = (first..)
            .map(|i| i as f64 * step)
            .take_while(|&v| v <= hi)
            .collect();
    }
    (bold, all)
}

/// A tick value with three significant digits and no trailing zeros.
fn tick_label(v: f64) -> String {
    let decimals = (2 - v.abs().log10().floor() as i32).clamp(0, 12) as usize;
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

fn range(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = v.fold((f64::INFINITY, 0.0f64), |(lo, hi), x| {
        (lo.min(x), hi.max(x))
    });
    if lo.is_finite() && hi > 0.0 {
        (lo / 1.5, hi * 1.5)
    } else {
        (1e-3, 1.0)
    }
}

fn draw_on<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    t: &Table,
    text: bool,
) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| e.to_string();
    root.fill(&WHITE).map_err(e)?;
    let plotted: Vec<&Point> = t.points.iter().filter(|p| xy(p).is_some()).collect();
    let left_off = t.points.len() - plotted.len();
    let (x0, x1) = range(plotted.iter().filter_map(|p| xy(p)).map(|c| c.0));
    let (y0, y1) = range(plotted.iter().filter_map(|p| xy(p)).map(|c| c.1));
    let (x_bold, x_light) = log_ticks(x0, x1);
    let (y_bold, y_light) = log_ticks(y0, y1);
    let mut builder = ChartBuilder::on(root);
    builder.margin(20);
    if text {
        builder
            .caption(
                format!(
                    "{}: time per frame against error ({}x{}, {} threads){}",
                    t.scene,
                    t.size[0],
                    t.size[1],
                    t.threads,
                    match left_off {
                        0 => String::new(),
                        n => format!(
                            "; {n} point{} without a measured error left off",
                            if n == 1 { "" } else { "s" }
                        ),
                    }
                ),
                ("sans-serif", 20),
            )
            .x_label_area_size(45)
            .y_label_area_size(70);
    }
    let mut chart = builder
        .build_cartesian_2d(
            (x0..x1)
                .log_scale()
                .with_key_points(x_bold)
                .with_light_points(x_light),
            (y0..y1)
                .log_scale()
                .with_key_points(y_bold)
                .with_light_points(y_light),
        )
        .map_err(e)?;
    if text {
        chart
            .configure_mesh()
            .x_desc(if plotted.iter().all(|p| p.cpu_ms_per_frame.is_some()) {
                "CPU time per frame, all threads (ms, log scale)"
            } else {
                "time per frame (ms, log scale)"
            })
            .y_desc("RMSE against the exact reference (log scale)")
            .x_label_formatter(&|x| tick_label(*x))
            .y_label_formatter(&|y| tick_label(*y))
            .label_style(("sans-serif", 14))
            .draw()
            .map_err(e)?;
    } else {
        let (w, h) = root.dim_in_pixel();
        root.draw(&Rectangle::new(
            [(20, 20), (w as i32 - 20, h as i32 - 20)],
            BLACK.stroke_width(1),
        ))
        .map_err(e)?;
    }
    // One series per engine, factor format and sampler precision.
    let mut groups: Vec<(&str, Option<&str>, &str)> = Vec::new();
    for p in &plotted {
        let key = (p.engine.as_str(), p.format, p.sampler);
        if !groups.contains(&key) {
            groups.push(key);
        }
    }
    for (engine, format, sampler) in groups {
        let colour = engine_colour(engine, sampler);
        let pts: Vec<(f64, f64)> = plotted
            .iter()
            .filter(|p| p.engine == engine && p.format == format && p.sampler == sampler)
            .filter_map(|p| xy(p))
            .collect();
        let engine = match sampler {
            "exact" => engine.to_string(),
            s => format!("{engine} + {s} sampler"),
        };
        let name = match format {
            Some(f) => format!("{engine}, {f} factors"),
            None => engine,
        };
        let series = match format {
            Some("float") => chart.draw_series(
                pts.iter()
                    .map(|&c| TriangleMarker::new(c, 7, colour.filled()).into_dyn()),
            ),
            Some(_) => chart.draw_series(
                pts.iter()
                    .map(|&c| Circle::new(c, 5, colour.filled()).into_dyn()),
            ),
            None => chart.draw_series(
                pts.iter()
                    .map(|&c| Cross::new(c, 6, colour.stroke_width(2)).into_dyn()),
            ),
        }
        .map_err(e)?;
        if text {
            let legend = match format {
                Some("float") => 1,
                Some(_) => 0,
                None => 2,
            };
            series.label(name).legend(move |(x, y)| match legend {
                1 => TriangleMarker::new((x, y), 7, colour.filled()).into_dyn(),
                0 => Circle::new((x, y), 5, colour.filled()).into_dyn(),
                _ => Cross::new((x, y), 6, colour.stroke_width(2)).into_dyn(),
            });
        }
    }
    let mut front: Vec<&Point> = plotted.iter().copied().filter(|p| p.pareto).collect();
    front.sort_by(|a, b| a.cost_ms().total_cmp(&b.cost_ms()));
    chart
        .draw_series(LineSeries::new(
            front.iter().filter_map(|p| xy(p)),
            BLACK.stroke_width(2),
        ))
        .map_err(e)?
        .label("Pareto front")
        .legend(|(x, y)| PathElement::new([(x - 10, y), (x + 10, y)], BLACK.stroke_width(2)));
    chart
        .draw_series(
            front
                .iter()
                .filter_map(|p| xy(p))
                .map(|c| Circle::new(c, 9, BLACK.stroke_width(1))),
        )
        .map_err(e)?;
    if text {
        // Label front points that are not crowded by the previous label (in log units).
        let mut last: Option<(f64, f64)> = None;
        let mut labelled = Vec::new();
        for p in &front {
            let Some((x, y)) = xy(p) else { continue };
            let (lx, ly) = (x.log10(), y.log10());
            if last.is_none_or(|(a, b)| (lx - a).abs() > 0.06 || (ly - b).abs() > 0.04) {
                labelled.push(*p);
                last = Some((lx, ly));
            }
        }
        chart
            .draw_series(
                labelled
                    .iter()
                    .filter_map(|p| Some((p, xy(p)?)))
                    .map(|(p, c)| {
                        EmptyElement::at(c)
                            + Text::new(
                                p.label.clone(),
                                (10, -16),
                                ("sans-serif", 13).into_font().color(&BLACK),
                            )
                    }),
            )
            .map_err(e)?;
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()
            .map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}

/// A chart that draws on any plotters backend: both images are made from it.
pub(crate) trait Chart {
    /// The images' size in pixels.
    const SIZE: (u32, u32);
    /// Draw the chart on `root`, with text where a font was registered.
    fn draw_on<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        text: bool,
    ) -> Result<(), String>;
}

impl Chart for Table {
    const SIZE: (u32, u32) = (WIDTH, HEIGHT);
    fn draw_on<DB: DrawingBackend>(
        &self,
        root: &DrawingArea<DB, Shift>,
        text: bool,
    ) -> Result<(), String> {
        draw_on(root, self, text)
    }
}

/// `chart` as PNG bytes and SVG text, and whether it has text (the tradeoff and the
/// explore charts alike).
pub(crate) fn draw<C: Chart>(chart: &C) -> Result<(Vec<u8>, String, bool), String> {
    let (width, height) = C::SIZE;
    let text = font();
    let mut rgb = vec![0u8; width as usize * height as usize * 3];
    {
        let root = BitMapBackend::with_buffer(&mut rgb, (width, height)).into_drawing_area();
        chart.draw_on(&root, text)?;
    }
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (width, height)).into_drawing_area();
        chart.draw_on(&root, text)?;
    }
    // The framebuffer's row 0 is the bottom; the bitmap's the top.
    let rgba8 = rgb
        .chunks(width as usize * 3)
        .rev()
        .flat_map(|row| row.chunks(3).map(|c| [c[0], c[1], c[2], 255]))
        .collect();
    let png = Framebuffer {
        width,
        height,
        rgba8,
        rgba32f: None,
    }
    .encode_png()
    .map_err(|e| e.to_string())?;
    Ok((png, svg, text))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_axes_have_labelled_ticks_over_any_range() {
        // Several decades: 1, 2, 5 per decade.
        assert_eq!(log_ticks(0.9, 60.0).0, [1.0, 2.0, 5.0, 10.0, 20.0, 50.0]);
        // Within a decade: every integer mantissa.
        assert_eq!(log_ticks(1.5, 6.5).0, [2.0, 3.0, 4.0, 5.0, 6.0]);
        // A quick sweep's sliver of a decade still gets at least three labels.
        for (lo, hi) in [(0.21, 0.29), (3.1, 3.9), (0.0123, 0.0131), (150.0, 170.0)] {
            let (bold, _) = log_ticks(lo, hi);
            assert!(bold.len() >= 3, "{lo}..{hi}: {bold:?}");
            assert!(bold.iter().all(|v| (lo..=hi).contains(v)), "{bold:?}");
        }
    }

    #[test]
    fn tick_labels_keep_three_significant_digits() {
        assert_eq!(tick_label(0.25), "0.25");
        assert_eq!(tick_label(0.0125), "0.0125");
        assert_eq!(tick_label(20.0), "20");
        assert_eq!(tick_label(3.5), "3.5");
        assert_eq!(tick_label(1500.0), "1500");
    }
}
