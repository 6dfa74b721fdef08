//! Plots for reports: learning curves, solve rate against budget (anytime
//! curves), search-effort histograms and box plots, each written as
//! `STEM.svg` and `STEM.png` with plotters.
//!
//! Intervals live in one place: a [`Curve`] may carry `(lower, upper)` at
//! each point, drawn as a shaded band or as dodged error bars and clipped to
//! the axes ([`wilson_interval`] gives the 95 % binomial one). Dashed curves
//! are reference lines (baselines). A title's further lines (after `\n`) are
//! a smaller subtitle. The legend goes to the corner where it hides no drawn
//! point, else in rows below the plot.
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
use plotters::style::text_anchor::{HPos, Pos, VPos};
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

/// How a curve's intervals are drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum IntervalStyle {
    /// A shaded band between the lower and the upper ends, in the line's
    /// colour (e.g. a pooled curve).
    #[default]
    Band,
    /// A capped error bar at each point. Several curves with bars in one
    /// chart are dodged a few pixels apart in x so that their bars do not
    /// hide each other.
    Bars,
}

/// One line of a chart: its points, optionally an interval (e.g. a 95 %
/// binomial interval) at each point, and how it is drawn.
#[derive(Debug, Clone, PartialEq)]
pub struct Curve {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    /// `(lower, upper)` at each point, as many as `points`; empty: none.
    /// Ends outside the y axis are clipped to it.
    pub intervals: Vec<(f64, f64)>,
    pub style: IntervalStyle,
    /// A reference line (e.g. a baseline that takes no training data):
    /// dashed, without point markers.
    pub dashed: bool,
    /// Line width in pixels.
    pub width: u32,
    /// The colour; `None` takes the next colour of the palette.
    pub color: Option<(u8, u8, u8)>,
}

impl Curve {
    /// A plain line of `points`, 2 px wide, in the palette's next colour.
    pub fn new(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        Curve { name: name.into(), points, intervals: Vec::new(), style: IntervalStyle::Band, dashed: false, width: 2, color: None }
    }

    /// With `(lower, upper)` at each point, drawn as `style`.
    pub fn with_intervals(mut self, intervals: Vec<(f64, f64)>, style: IntervalStyle) -> Self {
        self.intervals = intervals;
        self.style = style;
        self
    }

    /// Drawn dashed, without markers (a reference line).
    pub fn dashed(mut self) -> Self {
        self.dashed = true;
        self
    }

    pub fn width(mut self, px: u32) -> Self {
        self.width = px.max(1);
        self
    }

    pub fn color(mut self, rgb: (u8, u8, u8)) -> Self {
        self.color = Some(rgb);
        self
    }
}

/// The two-sided 95 % normal quantile.
pub const Z95: f64 = 1.959_963_985;

/// The Wilson score interval of `successes` out of `n` trials at normal
/// quantile `z` (use [`Z95`]), as proportions in [0, 1]. Unlike the normal
/// approximation it is not empty at 0 or n successes (0 of 150 gives
/// 0–2.5 %). `n == 0` gives (0, 1).
pub fn wilson_interval(successes: u64, n: u64, z: f64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (k, n) = (successes.min(n) as f64, n as f64);
    let p = k / n;
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = z / (1.0 + z2 / n) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// A box of a box plot: Tukey's five numbers over `n` values.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxStats {
    pub n: usize,
    pub q1: f64,
    pub median: f64,
    pub q3: f64,
    /// The whiskers: the most extreme values within 1.5 × IQR of the box.
    pub low: f64,
    pub high: f64,
    /// Values beyond the whiskers (each distinct value once).
    pub outliers: Vec<f64>,
    pub mean: f64,
}

/// The box of `values` (non-finite ones left out); `None` when none is left.
/// Quartiles interpolate linearly between order statistics (R's type 7).
pub fn box_stats(values: &[f64]) -> Option<BoxStats> {
    let mut v: Vec<f64> = values.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return None;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let q = |p: f64| {
        let h = (v.len() - 1) as f64 * p;
        let (i, f) = (h.floor() as usize, h.fract());
        if i + 1 < v.len() { v[i] + f * (v[i + 1] - v[i]) } else { v[i] }
    };
    let (q1, median, q3) = (q(0.25), q(0.5), q(0.75));
    let (lo_fence, hi_fence) = (q1 - 1.5 * (q3 - q1), q3 + 1.5 * (q3 - q1));
    let low = v.iter().copied().find(|&x| x >= lo_fence).unwrap_or(q1);
    let high = v.iter().rev().copied().find(|&x| x <= hi_fence).unwrap_or(q3);
    let mut outliers: Vec<f64> = v.iter().copied().filter(|&x| x < low || x > high).collect();
    outliers.dedup();
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    Some(BoxStats { n: v.len(), q1, median, q3, low, high, outliers, mean })
}

/// One category of a box plot (e.g. a system): a box per key (e.g.
/// "solved problems", "all problems"), in the order of the plot's keys.
#[derive(Debug, Clone, PartialEq)]
pub struct BoxGroup {
    pub label: String,
    pub boxes: Vec<Vec<f64>>,
}

/// A drawn box: x centre, half width, key index, its numbers (`None`: no values).
type PlacedBox = (f64, f64, usize, Option<BoxStats>);

/// What one chart draws.
struct Chart<'a> {
    /// The first line is the caption; further lines (after `\n`) are drawn
    /// smaller beneath it.
    title: &'a str,
    x_label: &'a str,
    y_label: &'a str,
    x: Axis,
    y: Axis,
    lines: &'a [Curve],
    /// Histogram bars as (x0, x1, count).
    bars: &'a [(f64, f64, f64)],
    /// Boxes of a box plot, and the legend's name of each key.
    boxes: &'a [PlacedBox],
    box_keys: &'a [String],
    /// Category names for the x ticks 1, 2, … (a box plot); empty: numbers.
    x_names: &'a [String],
    /// The x values are log10 of the data: ticks are labelled 10^x.
    x_log: bool,
    /// Where the legend goes; `None`: the corner that hides no data point,
    /// else below the plot.
    legend: Option<LegendAt>,
}

/// Where a chart's legend is drawn.
#[derive(Debug, Clone)]
enum LegendAt {
    Corner(SeriesLabelPosition),
    /// In rows beneath the plot, outside the axes.
    Below,
}

/// What a drawing found out: the plotting area's pixel ranges, and (when
/// the legend was left to choose) the best corner and how much it hides.
struct Drawn {
    #[cfg_attr(not(test), allow(dead_code))]
    px: std::ops::Range<i32>,
    #[cfg_attr(not(test), allow(dead_code))]
    py: std::ops::Range<i32>,
    corner: Option<(SeriesLabelPosition, usize)>,
}

impl<'a> Chart<'a> {
    fn new(title: &'a str, x_label: &'a str, y_label: &'a str, x: Axis, y: Axis) -> Self {
        Chart { title, x_label, y_label, x, y, lines: &[], bars: &[], boxes: &[], box_keys: &[], x_names: &[], x_log: false, legend: None }
    }
}

fn rgb(i: usize, c: Option<(u8, u8, u8)>) -> RGBColor {
    c.map_or(COLORS[i % COLORS.len()], |(r, g, b)| RGBColor(r, g, b))
}

/// Draws a chart; returns the plotting area's pixel ranges (x, y), inside
/// which every series is drawn.
fn draw<DB: DrawingBackend>(root: DrawingArea<DB, Shift>, c: &Chart) -> Result<Drawn, String>
where
    DB::ErrorType: 'static,
{
    let e = |err: DrawingAreaErrorKind<DB::ErrorType>| err.to_string();
    root.fill(&WHITE).map_err(e)?;
    let legend_font = TextStyle::from((FAMILY, 16).into_font());
    let measure = root.clone();
    let text_w = |n: &str| measure.estimate_text_size(n, &legend_font).map(|d| d.0 as i32).unwrap_or(9 * n.len() as i32);
    // A legend below the plot: as many columns as fit, rows of 24 px.
    let (root, below) = match c.legend {
        Some(LegendAt::Below) if !c.lines.is_empty() => {
            let col = c.lines.iter().map(|s| text_w(&s.name)).max().unwrap_or(0) + 30 + 24;
            let cols = ((PLOT_SIZE.0 as i32 - 40) / col.max(1)).clamp(1, c.lines.len() as i32);
            let rows = (c.lines.len() as i32 + cols - 1) / cols;
            let (top, bottom) = root.split_vertically(root.dim_in_pixel().1 as i32 - (24 * rows + 12));
            (top, Some((bottom, col, cols)))
        }
        _ => (root, None),
    };
    let mut title_lines = c.title.lines();
    let caption = title_lines.next().unwrap_or("");
    let mut area = root.clone();
    let rest: Vec<&str> = title_lines.collect();
    if !rest.is_empty() {
        area = area.titled(caption, (FAMILY, 24)).map_err(e)?;
        for (k, l) in rest.iter().enumerate() {
            let last = k + 1 == rest.len();
            area = area.titled(l, (FAMILY, 16).into_font().color(&RGBColor(70, 70, 70))).map_err(e)?;
            if last {
                area = area.margin(4, 0, 0, 0);
            }
        }
    }
    let mut builder = ChartBuilder::on(&area);
    if rest.is_empty() {
        builder.caption(caption, (FAMILY, 26));
    }
    // A wider right margin: the last x tick's label is centred on the edge.
    let mut chart = builder
        .margin(18)
        .margin_right(34)
        .x_label_area_size(56)
        .y_label_area_size(76)
        .build_cartesian_2d(Ticked(c.x.clone()), Ticked(c.y.clone()))
        .map_err(e)?;
    let (xi, yi, xlog) = (c.x.integer, c.y.integer, c.x_log);
    let names = c.x_names;
    chart
        .configure_mesh()
        .x_desc(c.x_label)
        .y_desc(c.y_label)
        .label_style((FAMILY, 16))
        .axis_desc_style((FAMILY, 18))
        .bold_line_style(RGBColor(220, 220, 220))
        .x_label_formatter(&|v| {
            if !names.is_empty() {
                let k = v.round() as i64 - 1;
                if (v - v.round()).abs() < 1e-9 && k >= 0 && (k as usize) < names.len() { names[k as usize].clone() } else { String::new() }
            } else if xlog {
                tick_label(10f64.powf(*v), false)
            } else {
                tick_label(*v, xi)
            }
        })
        .y_label_formatter(&|v| tick_label(*v, yi))
        .draw()
        .map_err(e)?;
    let (px, py) = chart.plotting_area().get_pixel_range();
    let x_per_px = (c.x.hi - c.x.lo) / ((px.end - px.start).max(1) as f64);
    let clip_y = |v: f64| v.clamp(c.y.lo, c.y.hi);
    for &(x0, x1, n) in c.bars {
        let bar = Rectangle::new([(x0, 0.0), (x1, n)], COLORS[0].mix(0.75).filled());
        let edge = Rectangle::new([(x0, 0.0), (x1, n)], COLORS[0].stroke_width(1));
        chart.draw_series([bar, edge]).map_err(e)?;
    }
    // Curves with bars are dodged: the k-th of m is shifted (k - (m-1)/2) × 7 px.
    let barred: Vec<usize> = (0..c.lines.len()).filter(|&i| c.lines[i].style == IntervalStyle::Bars && !c.lines[i].intervals.is_empty()).collect();
    let dodge = |i: usize| -> f64 {
        match barred.iter().position(|&j| j == i) {
            Some(k) => (k as f64 - (barred.len() as f64 - 1.0) / 2.0) * 7.0 * x_per_px,
            None => 0.0,
        }
    };
    // (x, y, lo, hi) of a curve's finite points, lo/hi clipped to the axis.
    let triples = |s: &Curve, dx: f64| -> Vec<(f64, f64, f64, f64)> {
        s.points
            .iter()
            .enumerate()
            .filter(|(_, (x, y))| x.is_finite() && y.is_finite())
            .map(|(k, &(x, y))| {
                let (lo, hi) = s.intervals.get(k).copied().unwrap_or((f64::NAN, f64::NAN));
                (x + dx, y, clip_y(lo.min(hi)), clip_y(hi.max(lo)))
            })
            .collect()
    };
    // Bands first, under every line.
    for (i, s) in c.lines.iter().enumerate() {
        if s.style != IntervalStyle::Band || s.intervals.is_empty() {
            continue;
        }
        let color = rgb(i, s.color);
        let t: Vec<_> = triples(s, 0.0).into_iter().filter(|p| p.2.is_finite() && p.3.is_finite()).collect();
        if t.len() < 2 {
            continue;
        }
        let mut poly: Vec<(f64, f64)> = t.iter().map(|p| (p.0, p.3)).collect();
        poly.extend(t.iter().rev().map(|p| (p.0, p.2)));
        chart.draw_series([Polygon::new(poly, color.mix(if s.dashed { 0.10 } else { 0.18 }).filled())]).map_err(e)?;
    }
    for (i, s) in c.lines.iter().enumerate() {
        let color = rgb(i, s.color);
        let dx = dodge(i);
        let t = triples(s, dx);
        let pts: Vec<(f64, f64)> = t.iter().map(|p| (p.0, p.1)).collect();
        let style = color.stroke_width(s.width);
        let w = s.width.max(2) as i32 + 1;
        if s.dashed {
            chart
                .draw_series(DashedLineSeries::new(pts.clone(), 10, 6, style))
                .map_err(e)?
                .label(s.name.as_str())
                .legend(move |(x, y)| EmptyElement::at((x, y)) + PathElement::new(vec![(0, 0), (9, 0)], color.stroke_width(w as u32)) + PathElement::new(vec![(14, 0), (22, 0)], color.stroke_width(w as u32)));
        } else {
            chart
                .draw_series(LineSeries::new(pts.iter().copied(), style))
                .map_err(e)?
                .label(s.name.as_str())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], color.stroke_width(w as u32)));
            chart.draw_series(pts.iter().map(|&p| Circle::new(p, s.width.max(2) + 1, color.filled()))).map_err(e)?;
        }
        if s.style == IntervalStyle::Bars {
            let cap = 4.0 * x_per_px;
            for &(x, _, lo, hi) in t.iter().filter(|p| p.2.is_finite() && p.3.is_finite()) {
                let bar = color.stroke_width(1);
                chart
                    .draw_series([
                        PathElement::new(vec![(x, lo), (x, hi)], bar),
                        PathElement::new(vec![(x - cap, lo), (x + cap, lo)], bar),
                        PathElement::new(vec![(x - cap, hi), (x + cap, hi)], bar),
                    ])
                    .map_err(e)?;
            }
        }
    }
    draw_boxes(&mut chart, c, x_per_px).map_err(e)?;
    let mut corner = None;
    if let Some((area, col, cols)) = below {
        for (i, s) in c.lines.iter().enumerate() {
            let color = rgb(i, s.color);
            let (x, y) = (20 + col * (i as i32 % cols), 12 + 24 * (i as i32 / cols));
            let st = color.stroke_width(s.width.max(2) + 1);
            if s.dashed {
                area.draw(&PathElement::new(vec![(x, y), (x + 9, y)], st)).map_err(e)?;
                area.draw(&PathElement::new(vec![(x + 14, y), (x + 22, y)], st)).map_err(e)?;
            } else {
                area.draw(&PathElement::new(vec![(x, y), (x + 22, y)], st)).map_err(e)?;
                area.draw(&Circle::new((x + 11, y), s.width.max(2) + 1, color.filled())).map_err(e)?;
            }
            area.draw(&Text::new(s.name.clone(), (x + 30, y), legend_font.pos(Pos::new(HPos::Left, VPos::Center)))).map_err(e)?;
        }
    } else if !c.lines.is_empty() || !c.box_keys.is_empty() {
        let position = match &c.legend {
            Some(LegendAt::Corner(p)) => p.clone(),
            _ => {
                // The corner whose legend box would hide the fewest drawn
                // points (lines sampled along their segments, interval ends).
                let w = c.lines.iter().map(|s| text_w(&s.name)).max().unwrap_or(0) + 30 + 20;
                let h = 20 * c.lines.len() as i32 + 24;
                let samples = curve_samples(c, &|p| chart.backend_coord(&p), &dodge);
                let best = legend_corner(&samples, (w, h), &px, &py);
                corner = Some(best.clone());
                best.0
            }
        };
        chart
            .configure_series_labels()
            .label_font((FAMILY, 16))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(160, 160, 160))
            .position(position)
            .draw()
            .map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(Drawn { px, py, corner })
}

/// Pixels the curves of `c` cover: points along every segment (every 4 px
/// or so), markers and the ends and middles of intervals.
fn curve_samples(c: &Chart, to_px: &dyn Fn((f64, f64)) -> (i32, i32), dodge: &dyn Fn(usize) -> f64) -> Vec<(i32, i32)> {
    let mut out = Vec::new();
    let clip = |v: f64| v.clamp(c.y.lo, c.y.hi);
    for (i, s) in c.lines.iter().enumerate() {
        let dx = dodge(i);
        let pts: Vec<(f64, f64)> = s.points.iter().filter(|(x, y)| x.is_finite() && y.is_finite()).map(|&(x, y)| (x + dx, clip(y))).collect();
        for w in pts.windows(2) {
            let (a, b) = (to_px(w[0]), to_px(w[1]));
            let steps = ((b.0 - a.0).abs().max((b.1 - a.1).abs()) / 4).max(1);
            out.extend((0..=steps).map(|k| (a.0 + (b.0 - a.0) * k / steps, a.1 + (b.1 - a.1) * k / steps)));
        }
        out.extend(pts.iter().map(|&p| to_px(p)));
        for (k, &(lo, hi)) in s.intervals.iter().enumerate() {
            if let Some(&(x, _)) = s.points.get(k).filter(|_| lo.is_finite() && hi.is_finite()) {
                let (lo, hi) = (clip(lo), clip(hi));
                out.extend((0..=4).map(|j| to_px((x + dx, lo + (hi - lo) * j as f64 / 4.0))));
            }
        }
    }
    out
}

/// Where a legend of `size` pixels hides the fewest of `samples` inside the
/// plotting area `px` × `py`; ties go to lower right, then upper right, upper
/// left, lower left (plotters puts the legend 5 px in from the corner).
fn legend_corner(samples: &[(i32, i32)], size: (i32, i32), px: &std::ops::Range<i32>, py: &std::ops::Range<i32>) -> (SeriesLabelPosition, usize) {
    let (w, h) = size;
    let (l, r) = (px.start + 5, px.end - 5 - w);
    let (t, b) = (py.start + 5, py.end - 5 - h);
    let corners = [(SeriesLabelPosition::LowerRight, r, b), (SeriesLabelPosition::UpperRight, r, t), (SeriesLabelPosition::UpperLeft, l, t), (SeriesLabelPosition::LowerLeft, l, b)];
    let hidden = |x0: i32, y0: i32| samples.iter().filter(|&&(x, y)| x >= x0 - 3 && x <= x0 + w + 3 && y >= y0 - 3 && y <= y0 + h + 3).count();
    let mut best = (usize::MAX, SeriesLabelPosition::LowerRight);
    for (pos, x0, y0) in corners {
        let n = hidden(x0, y0);
        if n < best.0 {
            best = (n, pos);
        }
    }
    (best.1, best.0)
}

fn draw_boxes<DB: DrawingBackend>(
    chart: &mut ChartContext<'_, DB, Cartesian2d<Ticked, Ticked>>,
    c: &Chart,
    x_per_px: f64,
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>>
where
    DB::ErrorType: 'static,
{
    for (k, name) in c.box_keys.iter().enumerate() {
        let color = rgb(k, None);
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
            .label(name.as_str())
            .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 22, y + 6)], ShapeStyle { color: color.mix(0.45), filled: true, stroke_width: 1 }));
    }
    let label = (FAMILY, 14).into_font().color(&RGBColor(60, 60, 60)).pos(Pos::new(HPos::Center, VPos::Bottom));
    for (x, half, k, st) in c.boxes {
        let (x, half) = (*x, *half);
        let color = rgb(*k, None);
        let Some(b) = st else {
            chart.draw_series([Text::new("n=0".to_string(), (x, c.y.lo.max(0.0)), label.clone())])?;
            continue;
        };
        let line = color.stroke_width(2);
        chart.draw_series([
            Rectangle::new([(x - half, b.q1), (x + half, b.q3)], color.mix(0.30).filled()),
            Rectangle::new([(x - half, b.q1), (x + half, b.q3)], line),
        ])?;
        let cap = half * 0.5;
        chart.draw_series([
            PathElement::new(vec![(x - half, b.median), (x + half, b.median)], BLACK.stroke_width(3)),
            PathElement::new(vec![(x, b.q3), (x, b.high)], line),
            PathElement::new(vec![(x, b.q1), (x, b.low)], line),
            PathElement::new(vec![(x - cap, b.high), (x + cap, b.high)], line),
            PathElement::new(vec![(x - cap, b.low), (x + cap, b.low)], line),
        ])?;
        chart.draw_series(b.outliers.iter().map(|&o| Circle::new((x, o), 3, color.stroke_width(1))))?;
        // The mean as a white diamond.
        let d = 5.0 * x_per_px;
        let (m, dy) = (b.mean, 5.0 * (c.y.hi - c.y.lo) / 480.0);
        chart.draw_series([Polygon::new(vec![(x - d, m), (x, m + dy), (x + d, m), (x, m - dy)], WHITE.filled())])?;
        chart.draw_series([PathElement::new(vec![(x - d, m), (x, m + dy), (x + d, m), (x, m - dy), (x - d, m)], BLACK.stroke_width(1))])?;
        let top = b.outliers.iter().copied().fold(b.high, f64::max);
        chart.draw_series([EmptyElement::at((x, top)) + Text::new(format!("n={}", b.n), (0, -6), label.clone())])?;
    }
    Ok(())
}

/// The legend's place for `c`: as given, or the corner that hides no drawn
/// point, or (when every corner would) below the plot.
fn place_legend(c: &Chart) -> Result<Option<LegendAt>, String> {
    if c.legend.is_some() || c.lines.is_empty() {
        return Ok(c.legend.clone());
    }
    let mut scratch = String::new();
    let d = draw(SVGBackend::with_string(&mut scratch, PLOT_SIZE).into_drawing_area(), c)?;
    Ok(Some(match d.corner {
        Some((pos, 0)) => LegendAt::Corner(pos),
        _ => LegendAt::Below,
    }))
}

fn write_both(stem: &Path, c: &Chart) -> Result<PlotFiles, PlotError> {
    font()?;
    let files = PlotFiles { svg: with_ext(stem, "svg"), png: with_ext(stem, "png") };
    let legend = place_legend(c).map_err(|message| PlotError::Draw { path: files.svg.clone(), message })?;
    let c = &Chart { legend, x: c.x.clone(), y: c.y.clone(), ..*c };
    draw(SVGBackend::new(&files.svg, PLOT_SIZE).into_drawing_area(), c).map_err(|message| PlotError::Draw { path: files.svg.clone(), message })?;
    draw(BitMapBackend::new(&files.png, PLOT_SIZE).into_drawing_area(), c).map_err(|message| PlotError::Draw { path: files.png.clone(), message })?;
    Ok(files)
}

fn plain(series: &[(String, Vec<(f64, f64)>)]) -> Vec<Curve> {
    series.iter().map(|(n, p)| Curve::new(n.clone(), p.clone())).collect()
}

fn finite_points(series: &[Curve]) -> impl Iterator<Item = (f64, f64)> + '_ {
    series.iter().flat_map(|s| s.points.iter().copied()).filter(|(x, y)| x.is_finite() && y.is_finite())
}

fn check_curves(title: &str, series: &[Curve]) -> Result<(), PlotError> {
    if finite_points(series).next().is_none() {
        return Err(PlotError::NoData { title: title.into(), what: "no series has a finite point to draw".into() });
    }
    if let Some(s) = series.iter().find(|s| !s.intervals.is_empty() && s.intervals.len() != s.points.len()) {
        return Err(PlotError::NoData { title: title.into(), what: format!("series `{}` has {} intervals for {} points", s.name, s.intervals.len(), s.points.len()) });
    }
    Ok(())
}

fn xy_axes(title: &str, series: &[Curve], y_range: Option<(f64, f64)>) -> Result<(Axis, Axis), PlotError> {
    check_curves(title, series)?;
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for (x, y) in finite_points(series) {
        (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
    }
    let x = nice_axis(x0, x1, is_count(finite_points(series).map(|p| p.0)));
    let y = match y_range {
        Some((lo, hi)) => nice_axis(lo.min(y0), hi.max(y1), false),
        None => {
            // Interval ends count too (a free axis shows whole intervals).
            for (lo, hi) in series.iter().flat_map(|s| s.intervals.iter().copied()).filter(|(a, b)| a.is_finite() && b.is_finite()) {
                (y0, y1) = (y0.min(lo.min(hi)), y1.max(hi.max(lo)));
            }
            let ends = series.iter().flat_map(|s| s.intervals.iter().flat_map(|&(a, b)| [a, b]));
            nice_axis(y0, y1, is_count(finite_points(series).map(|p| p.1).chain(ends)))
        }
    };
    Ok((x, y))
}

/// The 0–100 axis of percentages, in steps of 10 (when the data stay in it).
fn percent_axis(y: Axis) -> Axis {
    if y.lo >= 0.0 && y.hi <= 100.0 { Axis { lo: 0.0, hi: 100.0, ticks: (0..=10).map(|k| 10.0 * k as f64).collect(), integer: true } } else { y }
}

/// A learning curve: one line per series (e.g. per method) of `(x, y)`
/// points, e.g. x = meta-training iterations, y = solve % or search effort.
/// Writes `path_stem.svg` and `path_stem.png`.
pub fn learning_curve(path_stem: &Path, title: &str, x_label: &str, y_label: &str, series: &[(String, Vec<(f64, f64)>)]) -> Result<PlotFiles, PlotError> {
    curves(path_stem, title, x_label, y_label, &plain(series))
}

/// Like [`learning_curve`], with [`Curve`]s: intervals (bands or error
/// bars), dashed reference lines, widths and colours. A title with `\n`
/// has its further lines drawn as a smaller subtitle.
pub fn curves(path_stem: &Path, title: &str, x_label: &str, y_label: &str, series: &[Curve]) -> Result<PlotFiles, PlotError> {
    let (x, y) = xy_axes(title, series, None)?;
    write_both(path_stem, &Chart { lines: series, ..Chart::new(title, x_label, y_label, x, y) })
}

/// A curve of percentages (e.g. solve % against meta-training iteration or
/// adaptation batches): like [`learning_curve`], with the y axis fixed to
/// 0–100 % so that flat or empty curves read as what they are.
pub fn percent_curve(path_stem: &Path, title: &str, x_label: &str, y_label: &str, series: &[(String, Vec<(f64, f64)>)]) -> Result<PlotFiles, PlotError> {
    percent_curves(path_stem, title, x_label, y_label, &plain(series))
}

/// [`percent_curve`] with [`Curve`]s (intervals, reference lines): the y
/// axis is 0–100 and intervals are clipped to it.
pub fn percent_curves(path_stem: &Path, title: &str, x_label: &str, y_label: &str, series: &[Curve]) -> Result<PlotFiles, PlotError> {
    let (x, y) = xy_axes(title, series, Some((0.0, 100.0)))?;
    write_both(path_stem, &Chart { lines: series, ..Chart::new(title, x_label, y_label, x, percent_axis(y)) })
}

/// An anytime curve: solve rate (% of problems, 0–100) against the search
/// budget (effort or seconds), one line per method.
pub fn solve_vs_budget(path_stem: &Path, title: &str, budget_label: &str, series: &[(String, Vec<(f64, f64)>)]) -> Result<PlotFiles, PlotError> {
    percent_curves(path_stem, title, budget_label, "solved (%)", &plain(series))
}

/// An anytime curve over budgets spanning decades (e.g. 0.01 s to 30 s):
/// solve % against the budget on a log10 x axis with a tick per decade.
/// Non-positive budgets are left out.
pub fn solve_vs_budget_log(path_stem: &Path, title: &str, budget_label: &str, series: &[(String, Vec<(f64, f64)>)]) -> Result<PlotFiles, PlotError> {
    let logged: Vec<Curve> = series.iter().map(|(n, p)| Curve::new(n.clone(), p.iter().filter(|(x, _)| *x > 0.0).map(|&(x, y)| (x.log10(), y)).collect())).collect();
    if finite_points(&logged).next().is_none() {
        return Err(PlotError::NoData { title: title.into(), what: "no series has a positive, finite budget to draw".into() });
    }
    let (lo, hi) = finite_points(&logged).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), (x, _)| (a.min(x), b.max(x)));
    let (lo, hi) = (lo.floor(), hi.ceil().max(lo.floor() + 1.0));
    let x = Axis { lo, hi, ticks: (0..=(hi - lo) as usize).map(|k| lo + k as f64).collect(), integer: true };
    let y = Axis { lo: 0.0, hi: 100.0, ticks: (0..=10).map(|k| 10.0 * k as f64).collect(), integer: true };
    write_both(path_stem, &Chart { lines: &logged, x_log: true, ..Chart::new(title, budget_label, "solved (%)", x, y) })
}

/// Lays out a box plot: the axes and the placed boxes.
fn box_layout(title: &str, keys: &[String], groups: &[BoxGroup]) -> Result<(Axis, Axis, Vec<PlacedBox>), PlotError> {
    if groups.is_empty() || keys.is_empty() {
        return Err(PlotError::NoData { title: title.into(), what: "a box plot needs at least one group and one key".into() });
    }
    if let Some(g) = groups.iter().find(|g| g.boxes.len() != keys.len()) {
        return Err(PlotError::NoData { title: title.into(), what: format!("group `{}` has {} boxes for {} keys", g.label, g.boxes.len(), keys.len()) });
    }
    let all = || groups.iter().flat_map(|g| g.boxes.iter().flatten().copied()).filter(|v| v.is_finite());
    if all().next().is_none() {
        return Err(PlotError::NoData { title: title.into(), what: "no box has a finite value".into() });
    }
    let (lo, hi) = all().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    let integer = is_count(all());
    // Counts and efforts start at 0; headroom above for the n= labels and the legend.
    let lo = if lo >= 0.0 { 0.0 } else { lo };
    let y = nice_axis(lo, hi + 0.3 * (hi - lo).max(1.0), integer);
    let n = groups.len();
    let x = Axis { lo: 0.5, hi: n as f64 + 0.5, ticks: (1..=n).map(|k| k as f64).collect(), integer: true };
    let width = 0.8 / keys.len() as f64;
    let mut placed = Vec::new();
    for (gi, g) in groups.iter().enumerate() {
        for (k, vals) in g.boxes.iter().enumerate() {
            let centre = gi as f64 + 1.0 - 0.4 + width * (k as f64 + 0.5);
            placed.push((centre, width * 0.38, k, box_stats(vals)));
        }
    }
    Ok((x, y, placed))
}

/// A box plot (e.g. search effort per problem, per system): one category
/// on the x axis per group, within it one box per key (coloured by key, the
/// legend names them). Boxes are Tukey's: quartiles, the median (black),
/// whiskers to the furthest value within 1.5 × IQR, outliers as rings, the
/// mean as a white diamond, and `n=` above each box.
pub fn box_plot(path_stem: &Path, title: &str, y_label: &str, keys: &[String], groups: &[BoxGroup]) -> Result<PlotFiles, PlotError> {
    let (x, y, placed) = box_layout(title, keys, groups)?;
    let names: Vec<String> = groups.iter().map(|g| g.label.clone()).collect();
    let chart = Chart { boxes: &placed, box_keys: keys, x_names: &names, legend: Some(LegendAt::Corner(SeriesLabelPosition::UpperRight)), ..Chart::new(title, "", y_label, x, y) };
    write_both(path_stem, &chart)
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
    write_both(path_stem, &Chart { bars: &bars, ..Chart::new(title, x_label, "count", x, y) })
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

    /// Draws `c` into an SVG string; returns it with the plotting area's
    /// pixel ranges.
    fn svg_of(c: &Chart) -> (String, std::ops::Range<i32>, std::ops::Range<i32>) {
        font().expect("font");
        let mut s = String::new();
        let d = draw(SVGBackend::with_string(&mut s, PLOT_SIZE).into_drawing_area(), c).expect("draw");
        (s, d.px, d.py)
    }

    /// The `points` of every `<polygon>` of an SVG.
    fn polygons(svg: &str) -> Vec<Vec<(f64, f64)>> {
        svg.split("<polygon")
            .skip(1)
            .filter_map(|p| {
                let pts = p.split_once("points=\"")?.1.split_once('"')?.0;
                Some(pts.split_whitespace().filter_map(|xy| xy.split_once(',')).map(|(x, y)| (x.parse().unwrap(), y.parse().unwrap())).collect())
            })
            .collect()
    }

    #[test]
    fn wilson_intervals() {
        let (lo, hi) = wilson_interval(0, 150, Z95);
        assert_eq!(lo, 0.0);
        assert!((hi - 0.0250).abs() < 5e-4, "{hi}");
        let (lo, hi) = wilson_interval(15, 30, Z95);
        assert!((lo - 0.3315).abs() < 1e-3 && (hi - 0.6685).abs() < 1e-3, "{lo} {hi}");
        assert_eq!(wilson_interval(30, 30, Z95).1, 1.0);
        assert_eq!(wilson_interval(0, 0, Z95), (0.0, 1.0));
    }

    #[test]
    fn interval_band_is_drawn_inside_the_axes() {
        // A band whose upper end leaves the 0–100 axis (130) is clipped to it.
        let pts = vec![(0.0, 10.0), (5.0, 50.0), (10.0, 90.0)];
        let iv = vec![(0.0, 25.0), (35.0, 65.0), (70.0, 130.0)];
        let series = vec![
            Curve::new("pooled", pts.clone()).with_intervals(iv.clone(), IntervalStyle::Band),
            Curve::new("seed 0", pts.iter().map(|&(x, y)| (x, y - 5.0)).collect()).with_intervals(iv.clone(), IntervalStyle::Bars),
            Curve::new("hand-crafted", vec![(0.0, 60.0), (10.0, 60.0)]).dashed(),
        ];
        let (x, y) = xy_axes("t", &series, Some((0.0, 100.0))).unwrap();
        let y = percent_axis(y);
        assert_eq!((y.lo, y.hi), (0.0, 100.0));
        let (svg, px, py) = svg_of(&Chart { lines: &series, ..Chart::new("Band\nsubtitle", "x", "solve %", x, y) });
        let polys = polygons(&svg);
        // One band (the bars curve draws bars, the dashed line no band).
        assert_eq!(polys.len(), 1, "expected one band polygon: {polys:?}");
        let band = &polys[0];
        assert_eq!(band.len(), 6, "upper ends forward, lower ends back: {band:?}");
        for &(bx, by) in band {
            assert!(bx >= px.start as f64 - 0.5 && bx <= px.end as f64 + 0.5, "band x {bx} outside {px:?}");
            assert!(by >= py.start as f64 - 0.5 && by <= py.end as f64 + 0.5, "band y {by} outside {py:?}");
        }
        // The clipped end touches the top of the plotting area; the lower end
        // of the first point (0 %) its bottom.
        let top = band.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
        let bottom = band.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
        assert!((top - py.start as f64).abs() <= 1.5, "top {top} vs {py:?}");
        assert!((bottom - (py.end - 1) as f64).abs() <= 1.5, "bottom {bottom} vs {py:?}");
        // It is shaded (translucent fill), the subtitle is drawn, and the
        // legend names all three curves.
        assert!(svg.contains("opacity=\"0.18"), "band not translucent");
        for t in ["subtitle", "pooled", "seed 0", "hand-crafted"] {
            assert!(svg.contains(t), "SVG lacks {t:?}");
        }
        // Intervals that do not match the points are refused.
        let bad = vec![Curve::new("a", pts).with_intervals(vec![(0.0, 1.0)], IntervalStyle::Band)];
        assert!(matches!(xy_axes("t", &bad, None), Err(PlotError::NoData { .. })));
    }

    #[test]
    fn box_plot_boxes_and_stats() {
        let b = box_stats(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 100.0]).unwrap();
        assert_eq!((b.n, b.q1, b.median, b.q3), (9, 3.0, 5.0, 7.0));
        assert_eq!((b.low, b.high), (1.0, 8.0));
        assert_eq!(b.outliers, vec![100.0]);
        assert!(box_stats(&[f64::NAN]).is_none());
        let keys = vec!["solved".to_string(), "all problems".to_string()];
        let groups = vec![
            BoxGroup { label: "random".into(), boxes: vec![vec![13.0, 16.0, 20.0, 29.0, 43.0], vec![13.0, 16.0, 20.0, 29.0, 43.0, 45.0, 45.0]] },
            BoxGroup { label: "untrained".into(), boxes: vec![vec![], vec![12.0, 16.0, 24.0, 45.0]] },
        ];
        let (x, y, placed) = box_layout("t", &keys, &groups).unwrap();
        assert_eq!(placed.len(), 4);
        assert!(y.lo == 0.0 && y.hi >= 45.0 && y.integer, "{y:?}");
        let (svg, px, py) = svg_of(&Chart { boxes: &placed, box_keys: &keys, x_names: &["random".into(), "untrained".into()], ..Chart::new("Effort", "", "effort", x, y) });
        for t in ["random", "untrained", "solved", "all problems", "n=5", "n=7", "n=0", "n=4"] {
            assert!(svg.contains(t), "SVG lacks {t:?}");
        }
        // Three boxes with values, each a filled and an outlined rectangle,
        // all inside the plotting area.
        let rects: Vec<(f64, f64, f64, f64)> = svg
            .split("<rect")
            .skip(1)
            .filter_map(|r| {
                let a = |k: &str| -> Option<f64> { r.split_once(&format!(" {k}=\""))?.1.split_once('"')?.0.parse().ok() };
                Some((a("x")?, a("y")?, a("width")?, a("height")?))
            })
            .filter(|r| r.2 < 300.0 && r.3 > 0.0 && r.3 < 400.0)
            .collect();
        let inside: Vec<_> = rects.iter().filter(|r| r.0 >= px.start as f64 && r.0 + r.2 <= px.end as f64 && r.1 >= py.start as f64 && r.1 + r.3 <= py.end as f64).collect();
        assert!(inside.len() >= 6, "boxes: {rects:?} in {px:?} {py:?}");
        assert!(matches!(box_layout("t", &keys[..1], &groups), Err(PlotError::NoData { .. })));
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
