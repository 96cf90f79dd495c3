//! The chart of `texshade explore` (plotters, PNG and SVG): hardware cost on the x axis,
//! fragments per cycle over the shader set on the y axis, one colour per binding
//! resource; a filled circle where every shader fits, a hollow one where some do not
//! (their throughput is over fewer shaders: on no front); the Pareto front a black line
//! through its points, each ringed and labelled with its machine. The font is the one
//! `texshade tradeoff` registers (`tradeoff_chart::font`); without one, the
//! images have no text.

use plotters::coord::Shift;
use plotters::prelude::*;

use super::tradeoff_chart::Chart;

/// One machine as the chart draws it (the sweep, [`super::explore`], fills these; the
/// chart does not import it).
#[derive(Clone, Debug)]
pub struct Point {
    pub label: String,
    pub cost: f64,
    pub fragments_per_cycle: Option<f64>,
    /// Every shader of the set fits.
    pub complete: bool,
    pub pareto: bool,
    pub binding: Option<String>,
}

impl Point {
    fn complete(&self) -> bool {
        self.complete
    }
}

/// What the chart shows.
#[derive(Clone, Debug)]
pub struct Table {
    pub points: Vec<Point>,
    pub shaders: usize,
    pub refused: usize,
    /// The cost weights (slot, register port, bus sample), for the axis title.
    pub weights: [f64; 3],
}

pub const WIDTH: u32 = 1100;
pub const HEIGHT: u32 = 750;

/// The binding resources in legend order, with their colours.
const RESOURCES: [(&str, RGBColor); 6] = [
    ("issue slots", RGBColor(31, 119, 180)),
    ("bank read ports", RGBColor(255, 127, 14)),
    ("bank write ports", RGBColor(140, 86, 75)),
    ("input bus", RGBColor(44, 160, 44)),
    ("output bus", RGBColor(148, 103, 189)),
    ("registers", RGBColor(214, 39, 40)),
];

fn colour(binding: Option<&str>) -> RGBColor {
    RESOURCES
        .iter()
        .find(|(n, _)| Some(*n) == binding)
        .map_or(RGBColor(127, 127, 127), |(_, c)| *c)
}

fn xy(p: &Point) -> Option<(f64, f64)> {
    Some((p.cost, p.fragments_per_cycle?))
}

/// A range around `v` with a margin, from 0.
fn span(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let hi = v.fold(0.0f64, f64::max);
    if hi > 0.0 {
        (0.0, hi * 1.08)
    } else {
        (0.0, 1.0)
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
    let (x0, x1) = span(plotted.iter().map(|p| p.cost));
    let (y0, y1) = span(plotted.iter().filter_map(|p| p.fragments_per_cycle));
    let partial = plotted.iter().filter(|p| !p.complete()).count();
    let mut builder = ChartBuilder::on(root);
    builder.margin(20);
    if text {
        let mut caption = format!(
            "{} machines over {} shaders: throughput against cost",
            t.points.len(),
            t.shaders
        );
        if partial > 0 {
            caption.push_str(&format!("; {partial} hollow: not every shader fits"));
        }
        if t.refused > 0 {
            caption.push_str(&format!("; {} refused", t.refused));
        }
        builder
            .caption(caption, ("sans-serif", 20))
            .x_label_area_size(45)
            .y_label_area_size(70);
    }
    let mut chart = builder.build_cartesian_2d(x0..x1, y0..y1).map_err(e)?;
    if text {
        chart
            .configure_mesh()
            .x_desc(format!(
                "hardware cost (register-port units: slot {}, register port {}, bus sample {})",
                t.weights[0], t.weights[1], t.weights[2]
            ))
            .y_desc("fragments per cycle over the shader set")
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&|y| format!("{y:.2}"))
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
    let mut seen: Vec<Option<&str>> = Vec::new();
    for p in &plotted {
        if !seen.contains(&p.binding.as_deref()) {
            seen.push(p.binding.as_deref());
        }
    }
    seen.sort_by_key(|b| RESOURCES.iter().position(|(n, _)| Some(*n) == *b));
    for binding in seen {
        let c = colour(binding);
        let of = |complete: bool| -> Vec<(f64, f64)> {
            plotted
                .iter()
                .filter(|p| p.binding.as_deref() == binding && p.complete() == complete)
                .filter_map(|p| xy(p))
                .collect()
        };
        let series = chart
            .draw_series(
                of(true)
                    .into_iter()
                    .map(|xy| Circle::new(xy, 5, c.filled())),
            )
            .map_err(e)?;
        if text {
            series
                .label(format!("bound by {}", binding.unwrap_or("-")))
                .legend(move |(x, y)| Circle::new((x, y), 5, c.filled()));
        }
        chart
            .draw_series(
                of(false)
                    .into_iter()
                    .map(|xy| Circle::new(xy, 5, c.stroke_width(2))),
            )
            .map_err(e)?;
    }
    let mut front: Vec<&Point> = plotted.iter().copied().filter(|p| p.pareto).collect();
    front.sort_by(|a, b| a.cost.total_cmp(&b.cost));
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
        // Label front points not crowded by the previous label.
        let (dx, dy) = ((x1 - x0) * 0.06, (y1 - y0) * 0.04);
        let mut last: Option<(f64, f64)> = None;
        let mut labelled = Vec::new();
        for p in &front {
            let Some((x, y)) = xy(p) else { continue };
            if last.is_none_or(|(a, b)| (x - a).abs() > dx || (y - b).abs() > dy) {
                labelled.push(*p);
                last = Some((x, y));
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
                                (8, 6),
                                ("sans-serif", 12).into_font().color(&BLACK),
                            )
                    }),
            )
            .map_err(e)?;
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 14))
            .draw()
            .map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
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
