//! The table a `texshade tradeoff` sweep produces: its points, the Pareto front over them
//! and its CSV form. The sweep ([`super::tradeoff`]) fills it; the chart
//! ([`super::tradeoff_chart`]) and the files read it, so neither imports the other.

use serde::Serialize;

use super::reference::MetricsJson;

/// A measured point.
#[derive(Clone, Debug, Serialize)]
pub struct Point {
    pub label: String,
    pub engine: String,
    pub terms: Option<usize>,
    pub resolution: Option<usize>,
    pub format: Option<&'static str>,
    /// The sampler precision (`exact` or `unorm8`).
    pub sampler: &'static str,
    pub ms_per_frame: f64,
    pub ms_min: f64,
    pub ms_max: f64,
    /// Median CPU time per frame of all the process's threads (`None` where the clock
    /// could not be read): what the chart and the front rank by, see [`Point::cost_ms`].
    pub cpu_ms_per_frame: Option<f64>,
    /// The error against the reference; `None` (JSON `null`) where no pixel shows a
    /// material with an exact model: such a point is timed, listed and left off the chart.
    pub metrics: Option<MetricsJson>,
    /// Mean relative fit error (float factors) over the scene's BRDFs.
    pub fit_relative: Option<f64>,
    /// The same with the 8-bit factors.
    pub fit_relative_8bit: Option<f64>,
    pub pareto: bool,
}

impl Point {
    /// The time a point is ranked and charted by: its CPU time per frame, which the other
    /// work of a shared machine does not inflate, or its wall time where there is none.
    pub fn cost_ms(&self) -> f64 {
        self.cpu_ms_per_frame.unwrap_or(self.ms_per_frame)
    }
}

/// A method the engine refused.
#[derive(Clone, Debug, Serialize)]
pub struct Refused {
    pub label: String,
    pub reason: String,
}

#[derive(Clone, Debug, Serialize)]
pub struct Table {
    pub scene: String,
    pub size: [u32; 2],
    pub frames: usize,
    pub threads: usize,
    pub reference_ms: f64,
    pub unmeasured: Vec<[String; 2]>,
    pub points: Vec<Point>,
    pub refused: Vec<Refused>,
}

/// Marks the measured points no other measured point beats in both time and error (a
/// point without an error is on no front).
pub fn mark_pareto(points: &mut [Point]) {
    let keys: Vec<Option<(f64, f64)>> = points
        .iter()
        .map(|p| p.metrics.as_ref().map(|m| (p.cost_ms(), m.rmse)))
        .collect();
    for (i, p) in points.iter_mut().enumerate() {
        p.pareto = keys[i].is_some_and(|(t, e)| {
            !keys.iter().enumerate().any(|(j, k)| {
                k.is_some_and(|(tj, ej)| j != i && tj <= t && ej <= e && (tj < t || ej < e))
            })
        });
    }
}

fn opt<T: std::fmt::Display>(v: Option<T>) -> String {
    v.map_or(String::new(), |x| x.to_string())
}

/// The table as CSV (one row per point; PSNR empty when infinite, the error columns empty
/// and pixels 0 where nothing was measured).
pub fn csv(t: &Table) -> String {
    let mut s = String::from(
        "label,engine,terms,resolution,format,sampler,ms_per_frame,ms_min,ms_max,cpu_ms_per_frame,\
         rmse,max,psnr,pixels,fit_relative,fit_relative_8bit,pareto\n",
    );
    for p in &t.points {
        s.push_str(&format!(
            "{},{},{},{},{},{},{:.4},{:.4},{:.4},{},{},{},{},{},{},{},{}\n",
            p.label,
            p.engine,
            opt(p.terms),
            opt(p.resolution),
            opt(p.format),
            p.sampler,
            p.ms_per_frame,
            p.ms_min,
            p.ms_max,
            opt(p.cpu_ms_per_frame.map(|x| format!("{x:.4}"))),
            opt(p.metrics.as_ref().map(|m| format!("{:.6}", m.rmse))),
            opt(p.metrics.as_ref().map(|m| format!("{:.6}", m.max))),
            opt(p
                .metrics
                .as_ref()
                .and_then(|m| m.psnr)
                .map(|x| format!("{x:.3}"))),
            p.metrics.as_ref().map_or(0, |m| m.pixels),
            opt(p.fit_relative.map(|x| format!("{x:.5}"))),
            opt(p.fit_relative_8bit.map(|x| format!("{x:.5}"))),
            p.pareto
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn point(ms: f64, rmse: f64) -> Point {
        Point {
            label: String::new(),
            engine: "vm".into(),
            terms: None,
            resolution: None,
            format: None,
            sampler: "exact",
            ms_per_frame: ms,
            ms_min: ms,
            ms_max: ms,
            cpu_ms_per_frame: None,
            metrics: Some(MetricsJson {
                pixels: 1,
                unmeasured_pixels: 0,
                rmse,
                max: rmse,
                psnr: None,
                psnr_infinite: true,
                rmse_rgb: [rmse; 3],
                max_rgb: [rmse; 3],
            }),
            fit_relative: None,
            fit_relative_8bit: None,
            pareto: false,
        }
    }

    #[test]
    fn pareto_front_keeps_the_undominated_points() {
        let mut p = vec![
            point(1.0, 0.5),
            point(2.0, 0.1),
            point(3.0, 0.2),
            point(2.0, 0.1),
            point(0.5, 0.9),
        ];
        mark_pareto(&mut p);
        let front: Vec<bool> = p.iter().map(|p| p.pareto).collect();
        assert_eq!(front, [true, true, false, true, true]);
    }

    #[test]
    fn a_point_without_an_error_is_on_no_front_and_hides_none() {
        let mut p = vec![point(1.0, 0.5), point(0.5, 0.0), point(2.0, 0.1)];
        p[1].metrics = None;
        mark_pareto(&mut p);
        let front: Vec<bool> = p.iter().map(|p| p.pareto).collect();
        assert_eq!(front, [true, false, true]);
        assert!(csv(&Table {
            scene: "s".into(),
            size: [1, 1],
            frames: 1,
            threads: 1,
            reference_ms: 0.0,
            unmeasured: vec![],
            points: p,
            refused: vec![],
        })
        .contains(",0.5000,0.5000,0.5000,,,,,0,"));
    }

    #[test]
    fn the_front_ranks_by_cpu_time_where_there_is_one() {
        // b's frame was faster by the wall clock only because a's shared the cores with
        // other work: by CPU time a is the cheaper, and it keeps its place on the front.
        let mut p = vec![point(3.0, 0.1), point(1.0, 0.2)];
        p[0].cpu_ms_per_frame = Some(0.8);
        p[1].cpu_ms_per_frame = Some(1.2);
        mark_pareto(&mut p);
        assert_eq!(
            p.iter().map(|p| p.pareto).collect::<Vec<_>>(),
            [true, false]
        );
        assert_eq!((p[0].cost_ms(), p[1].cost_ms()), (0.8, 1.2));
        p[1].cpu_ms_per_frame = None;
        assert_eq!(p[1].cost_ms(), 1.0, "no CPU clock: the wall time");
    }
}
