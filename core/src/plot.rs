//! Plots for reports: learning curves, solve rate against budget (anytime
//! curves) and search-effort histograms, each written as `STEM.svg` and
//! `STEM.png` with plotters.
//!
//! Text in the PNGs is drawn with the DejaVu Sans bundled in
//! `assets/fonts/` (compiled in and registered with plotters' `ab_glyph`
//! backend), so plots look the same on a bare CI machine as on a laptop;
//! the SVGs name the `sans-serif` family and leave fonts to the viewer.
//! Axes that count things (steps, tasks, effort, problems) get integer ticks.

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use plotters::coord::Shift;
use plotters::prelude::*;
use thiserror::Error;

/// Size of every plot in pixels (PNG) and user units (SVG).
pub const PLOT_SIZE: (u32, u32) = (960, 600);

static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");
const FAMILY: &str = "sans-serif";

/// Line colours: distinguishable, and readable in grey print.
const COLORS: [RGBColor; 8] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
    RGBColor(255, 127, 14),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(23, 190, 207),
    RGBColor(127, 127, 127),
];

#[derive(Debug, Error)]
pub enum PlotError {
    #[error("plot `{title}`: {what}")]
    NoData { title: String, what: String },
    #[error("cannot draw {}: {message} (check that the folder exists and is writable)", path.display())]
    Draw { path: PathBuf, message: String },
    #[error("the bundled font assets/fonts/DejaVuSans.ttf could not be loaded (the file in the build is damaged)")]
    Font,
}

/// The files a plot was written to.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PlotFiles {
    pub svg: PathBuf,
    pub png: PathBuf,
}

/// Registers the bundled font with plotters, once per process.
fn font() -> Result<(), PlotError> {
    static DONE: OnceLock<bool> = OnceLock::new();
    let ok = *DONE.get_or_init(|| plotters::style::register_font(FAMILY, FontStyle::Normal, FONT).is_ok());
    if ok { Ok(()) } else { Err(PlotError::Font) }
}

fn with_ext(stem: &Path, ext: &str) -> PathBuf {
    let mut s = stem.as_os_str().to_owned();
    s.push(".");
    s.push(ext);
    PathBuf::from(s)
}

/// An axis: its range and tick positions.
#[derive(Debug, Clone, PartialEq)]
struct Axis {
    lo: f64,
    hi: f64,
    ticks: Vec<f64>,
    integer: bool,
}

/// A "nice" axis over `[lo, hi]` (1, 2 or 5 × 10^k between ticks, at most
/// about 8 ticks). An integer axis has whole-number ticks only.
fn nice_axis(lo: f64, hi: f64, integer: bool) -> Axis {
    let (mut lo, mut hi) = if lo <= hi { (lo, hi) } else { (hi, lo) };
    if hi - lo < 1e-12 {
        let pad = if integer { 1.0 } else { lo.abs().max(1.0) * 0.05 };
        lo -= pad;
        hi += pad;
    }
    let raw = (hi - lo) / 8.0;
    let mag = 10f64.powf(raw.log10().floor());
    let mut step = [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * mag).find(|s| *s >= raw).unwrap_or(10.0 * mag);
    if integer {
        step = step.max(1.0).round();
    }
    let first = (lo / step).floor() * step;
    let last = (hi / step).ceil() * step;
    let n = ((last - first) / step).round() as usize;
    let ticks = (0..=n).map(|k| first + k as f64 * step).map(|t| if t.abs() < step * 1e-9 { 0.0 } else { t }).collect();
    Axis { lo: first, hi: last, ticks, integer }
}

/// An f64 axis whose ticks are exactly [`Axis::ticks`] (plotters' own
/// key-point wrapper has no label formatter, so configure_mesh refuses it).
struct Ticked(Axis);

impl Ranged for Ticked {
    type FormatOption = plotters::coord::ranged1d::DefaultFormatting;
    type ValueType = f64;

    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        let span = self.0.hi - self.0.lo;
        if span <= 0.0 || !v.is_finite() {
            return (limit.0 + limit.1) / 2;
        }
        let a = ((v - self.0.lo) / span).clamp(-10.0, 10.0);
        limit.0 + ((limit.1 - limit.0) as f64 * a).round() as i32
    }

    fn key_points<H: plotters::coord::ranged1d::KeyPointHint>(&self, hint: H) -> Vec<f64> {
        // Only bold (labelled) grid lines: no light ones between them.
        if hint.weight().allow_light_points() { Vec::new() } else { self.0.ticks.clone() }
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.0.lo..self.0.hi
    }
}

fn is_count(values: impl IntoIterator<Item = f64>) -> bool {
    values.into_iter().all(|v| v.fract() == 0.0)
}

fn tick_label(v: f64, integer: bool) -> String {
    if integer {
        format!("{v:.0}")
    } else {
        // Enough digits for ticks 1, 2 or 5 × 10^k apart, no trailing noise.
        let s = format!("{v:.4}");
        let s = s.trim_end_matches('0').trim_end_matches('.');
        if s == "-0" { "0".into() } else { s.to_string() }
    }
}

/// What one chart draws.
struct Chart<'a> {
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
    x: Axis,
    y: Axis,
    lines: &'a [(String, Vec<(f64, f64)>)],
    /// Histogram bars as (x0, x1, count).
    bars: &'a [(f64, f64, f64)],
    /// The x values are log10 of the data: ticks are labelled 10^x.
    x_log: bool,
}

fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, c: &Chart) -> Result<(), String>
where
    DB::ErrorType: 'static,
{
    let e = |err: DrawingAreaErrorKind<DB::ErrorType>| err.to_string();
    root.fill(&WHITE).map_err(e)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(c.title, (FAMILY, 26))
        .margin(18)
        .x_label_area_size(56)
        .y_label_area_size(76)
        .build_cartesian_2d(Ticked(c.x.clone()), Ticked(c.y.clone()))
        .map_err(e)?;
    let (xi, yi, xlog) = (c.x.integer, c.y.integer, c.x_log);
    chart
        .configure_mesh()
        .x_desc(c.x_label)
        .y_desc(c.y_label)
        .label_style((FAMILY, 16))
        .axis_desc_style((FAMILY, 18))
        .bold_line_style(RGBColor(220, 220, 220))
        .x_label_formatter(&|v| if xlog { tick_label(10f64.powf(*v), false) } else { tick_label(*v, xi) })
        .y_label_formatter(&|v| tick_label(*v, yi))
        .draw()
        .map_err(e)?;
    for &(x0, x1, n) in c.bars {
        let bar = Rectangle::new([(x0, 0.0), (x1, n)], COLORS[0].mix(0.75).filled());
        let edge = Rectangle::new([(x0, 0.0), (x1, n)], COLORS[0].stroke_width(1));
        chart.draw_series([bar, edge]).map_err(e)?;
    }
    for (i, (name, pts)) in c.lines.iter().enumerate() {
        let color = COLORS[i % COLORS.len()];
        let pts: Vec<(f64, f64)> = pts.iter().copied().filter(|(x, y)| x.is_finite() && y.is_finite()).collect();
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), color.stroke_width(2)))
            .map_err(e)?
            .label(name.as_str())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], color.stroke_width(3)));
        chart.draw_series(pts.iter().map(|&p| Circle::new(p, 3, color.filled()))).map_err(e)?;
    }
    if !c.lines.is_empty() {
        chart
            .configure_series_labels()
            .label_font((FAMILY, 16))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .position(SeriesLabelPosition::LowerRight)
            .draw()
            .map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}

fn write_both(stem: &Path, c: &Chart) -> Result<PlotFiles, PlotError> {
    font()?;
    let files = PlotFiles { svg: with_ext(stem, "svg"), png: with_ext(stem, "png") };
    draw(SVGBackend::new(&files.svg, PLOT_SIZE).into_drawing_area(), c).map_err(|message| PlotError::Draw { path: files.svg.clone(), message })?;
    draw(BitMapBackend::new(&files.png, PLOT_SIZE).into_drawing_area(), c).map_err(|message| PlotError::Draw { path: files.png.clone(), message })?;
    Ok(files)
}

fn finite_points(series: &[(String, Vec<(f64, f64)>)]) -> impl Iterator<Item = (f64, f64)> + '_ {
    series.iter().flat_map(|(_, p)| p.iter().copied()).filter(|(x, y)| x.is_finite() && y.is_finite())
}

fn xy_axes(title: &str, series: &[(String, Vec<(f64, f64)>)], y_range: Option<(f64, f64)>) -> Result<(Axis, Axis), PlotError> {
    if finite_points(series).next().is_none() {
        return Err(PlotError::NoData { title: title.into(), what: "no series has a finite point to draw".into() });
    }
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for (x, y) in finite_points(series) {
        (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
    }
    let x = nice_axis(x0, x1, is_count(finite_points(series).map(|p| p.0)));
    let y = match y_range {
        Some((lo, hi)) => nice_axis(lo.min(y0), hi.max(y1), false),
        None => nice_axis(y0, y1, is_count(finite_points(series).map(|p| p.1))),
    };
    Ok((x, y))
}

/// A learning curve: one line per series (e.g. per method) of `(x, y)`
/// points, e.g. x = meta-training iterations, y = solve % or search effort.
/// Writes `path_stem.svg` and `path_stem.png`.
pub fn learning_curve(path_stem: &Path, title: &str, x_label: &str, y_label: &str, series: &[(String, Vec<(f64, f64)>)]) -> Result<PlotFiles, PlotError> {
    let (x, y) = xy_axes(title, series, None)?;
    write_both(path_stem, &Chart { title, x_label, y_label, x, y, lines: series, bars: &[], x_log: false })
}

/// A curve of percentages (e.g. solve % against meta-training iteration or
/// adaptation batches): like [`learning_curve`], with the y axis fixed to
/// 0–100 % so that flat or empty curves read as what they are.
pub fn percent_curve(path_stem: &Path, title: &str, x_label: &str, y_label: &str, series: &[(String, Vec<(f64, f64)>)]) -> Result<PlotFiles, PlotError> {
    let (x, mut y) = xy_axes(title, series, Some((0.0, 100.0)))?;
    if y.lo >= 0.0 && y.hi <= 100.0 {
        y = Axis { lo: 0.0, hi: 100.0, ticks: (0..=10).map(|k| 10.0 * k as f64).collect(), integer: true };
    }
    write_both(path_stem, &Chart { title, x_label, y_label, x, y, lines: series, bars: &[], x_log: false })
}

/// An anytime curve: solve rate (% of problems, 0–100) against the search
/// budget (effort or seconds), one line per method.
pub fn solve_vs_budget(path_stem: &Path, title: &str, budget_label: &str, series: &[(String, Vec<(f64, f64)>)]) -> Result<PlotFiles, PlotError> {
    let (x, mut y) = xy_axes(title, series, Some((0.0, 100.0)))?;
    // Percentages: 0..100 in steps of 10 unless the data leave that range.
    if y.lo >= 0.0 && y.hi <= 100.0 {
        y = Axis { lo: 0.0, hi: 100.0, ticks: (0..=10).map(|k| 10.0 * k as f64).collect(), integer: true };
    }
    write_both(path_stem, &Chart { title, x_label: budget_label, y_label: "solved (%)", x, y, lines: series, bars: &[], x_log: false })
}

/// An anytime curve over budgets spanning decades (e.g. 0.01 s to 30 s):
/// solve % against the budget on a log10 x axis with a tick per decade.
/// Non-positive budgets are left out.
pub fn solve_vs_budget_log(path_stem: &Path, title: &str, budget_label: &str, series: &[(String, Vec<(f64, f64)>)]) -> Result<PlotFiles, PlotError> {
    let logged: Vec<(String, Vec<(f64, f64)>)> = series.iter().map(|(n, p)| (n.clone(), p.iter().filter(|(x, _)| *x > 0.0).map(|&(x, y)| (x.log10(), y)).collect())).collect();
    if finite_points(&logged).next().is_none() {
        return Err(PlotError::NoData { title: title.into(), what: "no series has a positive, finite budget to draw".into() });
    }
    let (lo, hi) = finite_points(&logged).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (x, _)| (a.min(x), b.max(x)));
    let (lo, hi) = (lo.floor(), hi.ceil().max(lo.floor() + 1.0));
    let x = Axis { lo, hi, ticks: (0..=(hi - lo) as usize).map(|k| lo + k as f64).collect(), integer: true };
    let y = Axis { lo: 0.0, hi: 100.0, ticks: (0..=10).map(|k| 10.0 * k as f64).collect(), integer: true };
    write_both(path_stem, &Chart { title, x_label: budget_label, y_label: "solved (%)", x, y, lines: &logged, bars: &[], x_log: true })
}

/// A histogram of `values` (e.g. search effort per problem) in `bins` equal
/// bins; the y axis counts problems. Integer values get bins of whole numbers.
pub fn histogram(path_stem: &Path, title: &str, x_label: &str, values: &[f64], bins: usize) -> Result<PlotFiles, PlotError> {
    let v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return Err(PlotError::NoData { title: title.into(), what: "no finite value to count".into() });
    }
    if bins == 0 {
        return Err(PlotError::NoData { title: title.into(), what: "the number of bins must be at least 1".into() });
    }
    let (lo, hi) = v.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
    let integer = is_count(v.iter().copied());
    // Integer data: whole-number bin widths, bins centred on the values.
    let (start, width) = if integer {
        let w = ((hi - lo + 1.0) / bins as f64).ceil().max(1.0);
        (lo - 0.5, w)
    } else if hi > lo {
        (lo, (hi - lo) / bins as f64)
    } else {
        (lo - 0.5, 1.0 / bins as f64)
    };
    let n_bins = if integer { ((hi - lo + 1.0) / width).ceil() as usize } else { bins };
    let mut counts = vec![0usize; n_bins.max(1)];
    for &x in &v {
        let k = (((x - start) / width).floor() as usize).min(counts.len() - 1);
        counts[k] += 1;
    }
    let bars: Vec<(f64, f64, f64)> = counts.iter().enumerate().map(|(k, &n)| (start + k as f64 * width, start + (k + 1) as f64 * width, n as f64)).collect();
    let x = nice_axis(start, start + counts.len() as f64 * width, integer);
    let x = Axis { lo: x.lo.min(start), hi: x.hi.max(start + counts.len() as f64 * width), ..x };
    let max = counts.iter().copied().max().unwrap_or(1) as f64;
    // Headroom above the tallest bar.
    let y = nice_axis(0.0, (max * 1.1).ceil(), true);
    write_both(path_stem, &Chart { title, x_label, y_label: "count", x, y, lines: &[], bars: &bars, x_log: false })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integer_axes_have_whole_ticks() {
        let a = nice_axis(0.0, 7.0, true);
        assert!(a.ticks.iter().all(|t| t.fract() == 0.0), "{a:?}");
        assert!(a.lo <= 0.0 && a.hi >= 7.0);
        let b = nice_axis(0.0, 3.0, true);
        assert_eq!(b.ticks, vec![0.0, 1.0, 2.0, 3.0]);
        let c = nice_axis(0.0, 1.0, false);
        assert!(c.ticks.iter().any(|t| t.fract() != 0.0), "{c:?}");
        assert_eq!(tick_label(0.25, false), "0.25");
        assert_eq!(tick_label(3.0, true), "3");
    }

    #[test]
    fn log_budget_plots_need_positive_budgets() {
        let dir = std::env::temp_dir().join(format!("metatamp-plot-log-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let stem = dir.join("anytime");
        let ok = vec![("a".to_string(), vec![(0.01, 0.0), (0.5, 40.0), (30.0, 90.0)])];
        let files = solve_vs_budget_log(&stem, "t", "budget (s)", &ok).expect("plot");
        assert!(std::fs::metadata(&files.svg).map(|m| m.len()).unwrap_or(0) > 500);
        // The SVG labels decades as budgets, not as their logarithms.
        let svg = std::fs::read_to_string(&files.svg).expect("svg");
        let label = |t: &str| svg.lines().any(|l| l.trim() == t);
        assert!(label("0.01") && label("0.1") && label("10") && !label("-2"), "decade labels missing");
        let bad = vec![("a".to_string(), vec![(0.0, 10.0), (-1.0, 20.0)])];
        assert!(matches!(solve_vs_budget_log(&stem, "t", "budget (s)", &bad), Err(PlotError::NoData { .. })));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
