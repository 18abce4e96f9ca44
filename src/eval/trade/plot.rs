//! The trade plot: error against time, one curve per method, one column per sky, shadow error on
//! top and object error below, both axes logarithmic, the Pareto front dashed. SVG, drawn with
//! `plotters` (its SVG backend needs no font files: the viewer draws the text).

use super::Row;
use plotters::prelude::*;

/// Colours and names of the method families, in legend order.
const FAMILIES: [(&str, RGBColor); 10] = [
    ("uniform", RGBColor(31, 119, 180)),
    ("threshold", RGBColor(255, 127, 14)),
    ("error-budget", RGBColor(44, 160, 44)),
    ("ambient", RGBColor(148, 103, 189)),
    ("cut", RGBColor(214, 39, 40)),
    ("cut-error", RGBColor(140, 86, 75)),
    ("cut-regions", RGBColor(23, 190, 207)),
    ("sun", RGBColor(188, 189, 34)),
    ("cut+sun", RGBColor(227, 119, 194)),
    ("harmonics", RGBColor(127, 127, 127)),
];

/// The plot could not be drawn or written.
#[derive(Debug, thiserror::Error)]
#[error("drawing the trade plot {path}: {why}")]
pub struct PlotError {
    /// The output file.
    pub path: String,
    /// What failed.
    pub why: String,
}

/// Which error a panel plots.
#[derive(Clone, Copy)]
enum Metric {
    Shadow,
    Object,
}

impl Metric {
    fn of(self, r: &Row) -> f64 {
        100.0
            * match self {
                Metric::Shadow => r.rel_rmse_shadow,
                Metric::Object => r.rel_rmse_object,
            }
    }

    fn label(self) -> &'static str {
        match self {
            Metric::Shadow => "shadow-ratio error, relative RMSE (%)",
            Metric::Object => "object radiance error, relative RMSE (%)",
        }
    }
}

/// Draw `rows` (any number of skies) into the SVG file `path`.
///
/// # Errors
/// [`PlotError`] if drawing or writing fails.
pub fn write_svg(path: &std::path::Path, rows: &[Row]) -> Result<(), PlotError> {
    let err = |e: String| PlotError {
        path: path.display().to_string(),
        why: e,
    };
    let mut skies: Vec<&str> = Vec::new();
    for r in rows {
        if !skies.contains(&r.sky.as_str()) {
            skies.push(&r.sky);
        }
    }
    let cols = skies.len().max(1);
    let (pw, ph) = (520u32, 400u32);
    let root = SVGBackend::new(path, (pw * cols as u32, 2 * ph + 50)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(e.to_string()))?;
    let (title, body) = root.split_vertically(50);
    title
        .draw_text(
            "relight bench trade: error against the truth renderer vs time per lighting update",
            &("sans-serif", 22).into_font().color(&BLACK),
            (20, 15),
        )
        .map_err(|e| err(e.to_string()))?;
    let panels = body.split_evenly((2, cols));
    for (i, area) in panels.iter().enumerate() {
        let (metric, sky) = (
            if i < cols {
                Metric::Shadow
            } else {
                Metric::Object
            },
            skies.get(i % cols).copied().unwrap_or("none"),
        );
        let sky_rows: Vec<&Row> = rows.iter().filter(|r| r.sky == sky).collect();
        panel(area, sky, metric, &sky_rows, i == 0).map_err(err)?;
    }
    root.present().map_err(|e| err(e.to_string()))?;
    Ok(())
}

/// A tick label: two significant digits.
fn short(v: f64) -> String {
    if v >= 10.0 {
        format!("{v:.0}")
    } else if v >= 1.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.2}")
    }
}

fn range(v: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = v
        .filter(|x| x.is_finite() && *x > 0.0)
        .fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(x), b.max(x)));
    if lo.is_finite() && hi > 0.0 {
        // Whole decades, so that a log axis always carries at least two labelled powers of ten.
        let decade = |x: f64, up: bool| {
            let e = x.log10();
            10f64.powf(if up { e.ceil() } else { e.floor() })
        };
        (decade(lo / 1.1, false), decade(hi * 1.1, true))
    } else {
        (0.1, 10.0)
    }
}

fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    sky: &str,
    metric: Metric,
    rows: &[&Row],
    legend: bool,
) -> Result<(), String> {
    let e = |x: DrawingAreaErrorKind<DB::ErrorType>| x.to_string();
    let (x0, x1) = range(rows.iter().map(|r| r.ms));
    let (y0, y1) = range(rows.iter().map(|r| metric.of(r)));
    let mut chart = ChartBuilder::on(area)
        .caption(
            format!(
                "sky {sky}: {}",
                match metric {
                    Metric::Shadow => "shadows",
                    Metric::Object => "object",
                }
            ),
            ("sans-serif", 18),
        )
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(56)
        .build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())
        .map_err(e)?;
    chart
        .configure_mesh()
        .x_desc("ms per lighting update (median, log scale)")
        .y_desc(metric.label())
        .axis_desc_style(("sans-serif", 14))
        .x_labels(6)
        .y_labels(10)
        .max_light_lines(3)
        .x_label_formatter(&|v| short(*v))
        .y_label_formatter(&|v| short(*v))
        .draw()
        .map_err(e)?;
    for (name, colour) in FAMILIES {
        let mut pts: Vec<(f64, f64)> = rows
            .iter()
            .filter(|r| r.method == name)
            .map(|r| (r.ms, metric.of(r)))
            .filter(|(x, y)| *x > 0.0 && *y > 0.0)
            .collect();
        if pts.is_empty() {
            continue;
        }
        pts.sort_by(|a, b| a.0.total_cmp(&b.0));
        chart
            .draw_series(LineSeries::new(pts.clone(), colour.stroke_width(2)))
            .map_err(e)?
            .label(name)
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
            });
        chart
            .draw_series(pts.iter().map(|p| Circle::new(*p, 4, colour.filled())))
            .map_err(e)?;
    }
    // The Pareto front: the least error reachable in at most this much time.
    let mut all: Vec<(f64, f64)> = rows
        .iter()
        .map(|r| (r.ms, metric.of(r)))
        .filter(|(x, y)| *x > 0.0 && *y > 0.0)
        .collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut front: Vec<(f64, f64)> = Vec::new();
    for p in all {
        if front.last().is_none_or(|l| p.1 < l.1) {
            if let Some(l) = front.last().copied() {
                front.push((p.0, l.1));
            }
            front.push(p);
        }
    }
    chart
        .draw_series(DashedLineSeries::new(
            front,
            6,
            4,
            BLACK.mix(0.6).stroke_width(1),
        ))
        .map_err(e)?
        .label("Pareto front")
        .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK.mix(0.6)));
    if legend {
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperRight)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .draw()
            .map_err(e)?;
    }
    Ok(())
}
