//! SVG line charts (plotters, SVG backend only: no system fonts needed).

use anyhow::{anyhow, Result};
use plotters::coord::combinators::IntoLogRange;
use plotters::prelude::*;

/// How a line is stroked; with the colour it identifies a series.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dash {
    Solid,
    Dashed,
    Dotted,
}

/// One line on a panel.
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub color: RGBColor,
    pub dash: Dash,
    /// Drawn up to its divergence: never sets the axes, marked with a cross
    /// at its last point.
    pub diverged: bool,
    /// Stroke width (the reference is drawn thicker, on top).
    pub width: u32,
    pub markers: bool,
    /// A shaded min-max band `(x, lo, hi)` drawn under the line.
    pub band: Option<Vec<(f64, f64, f64)>>,
    /// Markers only, no connecting line.
    pub points_only: bool,
    /// Listed in the legend (markers that annotate a line are not).
    pub in_legend: bool,
    /// Markers drawn as crosses instead of dots.
    pub cross: bool,
}

/// Lines keep at most this many points (every k-th sample and the last);
/// the CSVs hold every sample.
pub const MAX_POINTS: usize = 4000;

fn decimate(points: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    if points.len() <= MAX_POINTS {
        return points;
    }
    let step = points.len().div_ceil(MAX_POINTS);
    let last = *points.last().expect("non-empty");
    let mut out: Vec<(f64, f64)> = points.into_iter().step_by(step).collect();
    if out.last() != Some(&last) {
        out.push(last);
    }
    out
}

impl Series {
    pub fn line(name: impl Into<String>, points: Vec<(f64, f64)>, color: RGBColor) -> Self {
        Self {
            name: name.into(),
            points: decimate(points),
            color,
            dash: Dash::Solid,
            diverged: false,
            width: 2,
            markers: false,
            band: None,
            points_only: false,
            in_legend: true,
            cross: false,
        }
    }

    pub fn points(name: impl Into<String>, points: Vec<(f64, f64)>, color: RGBColor) -> Self {
        let mut s = Self::line(name, points, color);
        s.points_only = true;
        s.markers = true;
        s
    }

    pub fn with_band(mut self, band: Vec<(f64, f64, f64)>) -> Self {
        self.band = Some(band);
        self
    }

    pub fn dashed(mut self) -> Self {
        self.dash = Dash::Dashed;
        self
    }

    pub fn styled(mut self, dash: Dash) -> Self {
        self.dash = dash;
        self
    }

    /// A series that diverged: drawn up to its last finite sample, marked,
    /// and left out of the axis range.
    pub fn diverged(mut self) -> Self {
        self.diverged = true;
        self
    }

    /// The reference: black, solid, thicker (draw it last, on top).
    pub fn reference(name: impl Into<String>, points: Vec<(f64, f64)>) -> Self {
        let mut s = Self::line(name, points, BLACK);
        s.width = 3;
        s
    }

    pub fn with_markers(mut self) -> Self {
        self.markers = true;
        self
    }

    /// Markers as crosses (a point of reference such as −1).
    pub fn crosses(mut self) -> Self {
        self.cross = true;
        self
    }

    /// Left out of the legend and of the look-alike check: markers that
    /// annotate a line already listed (crossovers, a closest point).
    pub fn unlisted(mut self) -> Self {
        self.in_legend = false;
        self
    }
}

/// A text placed at data coordinates, in a series' colour.
pub struct Label {
    pub x: f64,
    pub y: f64,
    pub text: String,
    pub color: RGBColor,
}

/// A heat map: `values[row][bin]` over the time bins `x_edges` (one more
/// edge than bins) and the rows `rows` (trial numbers), on a log colour
/// scale; zero and non-finite cells are drawn at the bottom of the scale.
pub struct Heat {
    pub x_edges: Vec<f64>,
    pub rows: Vec<f64>,
    pub values: Vec<Vec<f64>>,
    /// What the colour means (with its unit).
    pub label: String,
}

impl Heat {
    /// The colour scale's decades: from the largest value down at most
    /// 12 decades (or to the smallest positive value).
    pub fn scale(&self) -> (f64, f64) {
        let pos = self
            .values
            .iter()
            .flatten()
            .copied()
            .filter(|v| v.is_finite() && *v > 0.0);
        let (lo, hi) = pos.fold((f64::INFINITY, 0.0f64), |(a, b), v| (a.min(v), b.max(v)));
        if hi == 0.0 {
            return (-1.0, 0.0);
        }
        let top = hi.log10().ceil();
        let bottom = lo.log10().floor().max(top - 12.0);
        (bottom, if top > bottom { top } else { bottom + 1.0 })
    }
}

/// Viridis (perceptually uniform, colour-blind safe) at `t` in [0, 1].
pub fn viridis(t: f64) -> RGBColor {
    const STOPS: [(u8, u8, u8); 9] = [
        (68, 1, 84),
        (71, 44, 122),
        (59, 81, 139),
        (44, 113, 142),
        (33, 144, 141),
        (39, 173, 129),
        (92, 200, 99),
        (170, 220, 50),
        (253, 231, 37),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let f = t * (STOPS.len() - 1) as f64;
    let i = (f.floor() as usize).min(STOPS.len() - 2);
    let w = f - i as f64;
    let mix = |a: u8, b: u8| (a as f64 + w * (b as f64 - a as f64)).round() as u8;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    RGBColor(mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// One chart.
#[derive(Default)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub series: Vec<Series>,
    pub log_y: bool,
    /// Fixed y-range; by default the range of the data. Points outside are clipped.
    pub y_range: Option<(f64, f64)>,
    /// Fixed x-range; markers outside are left out, lines clipped.
    pub x_range: Option<(f64, f64)>,
    /// A logarithmic x axis (x must be positive), labelled at decades.
    pub log_x: bool,
    /// Texts at data coordinates (clipped to the range).
    pub labels: Vec<Label>,
    /// A heat map drawn instead of lines, with its colour bar in the legend column.
    pub heat: Option<Heat>,
    /// Lines leave the window instead of running along its edge (a
    /// Nyquist curve); by default a point outside is drawn on the edge.
    pub break_outside: bool,
    /// No legend column (the panel beside it has the legend).
    pub no_legend: bool,
    /// One unit is as long on both axes (a circle is round): the range of
    /// the shorter side is widened about its centre.
    pub equal_aspect: bool,
}

// Okabe & Ito's colour-blind-safe qualitative palette (black is kept for
// the reference), extended by three Tableau colours.
pub const ORANGE: RGBColor = RGBColor(230, 159, 0);
pub const SKY: RGBColor = RGBColor(86, 180, 233);
pub const GREEN: RGBColor = RGBColor(0, 158, 115);
pub const YELLOW: RGBColor = RGBColor(240, 228, 66);
pub const BLUE: RGBColor = RGBColor(0, 114, 178);
pub const RED: RGBColor = RGBColor(213, 94, 0);
pub const PURPLE: RGBColor = RGBColor(204, 121, 167);
pub const GREY: RGBColor = RGBColor(120, 120, 120);
pub const BROWN: RGBColor = RGBColor(140, 86, 75);
pub const OLIVE: RGBColor = RGBColor(188, 189, 34);

/// Ten distinct colours for one line per method, in order.
pub const PALETTE: [RGBColor; 10] = [
    GREY, BLUE, ORANGE, GREEN, PURPLE, SKY, RED, BROWN, OLIVE, YELLOW,
];

/// The axes: every point of every series that did not diverge (a diverged
/// one is drawn up to the edge, never allowed to set the range), 5 % margin
/// (a factor 1.5 on a log axis); a heat map's cells.
pub fn data_range(panel: &Panel) -> ((f64, f64), (f64, f64)) {
    if let Some(h) = &panel.heat {
        let (x0, x1) = match (h.x_edges.first(), h.x_edges.last()) {
            (Some(a), Some(b)) if b > a => (*a, *b),
            _ => (0.0, 1.0),
        };
        let lo = h.rows.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = h.rows.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let (y0, y1) = if lo.is_finite() {
            (lo - 0.5, hi + 0.5)
        } else {
            (0.0, 1.0)
        };
        return ((x0, x1), (y0, y1));
    }
    let kept = || panel.series.iter().filter(|s| !s.diverged);
    let pts = kept().flat_map(|s| s.points.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    let band_pts = kept().flat_map(|s| {
        s.band
            .iter()
            .flatten()
            .flat_map(|&(x, lo, hi)| [(x, lo), (x, hi)])
    });
    for (x, y) in pts.copied().chain(band_pts) {
        if !(x.is_finite() && y.is_finite())
            || (panel.log_y && y <= 0.0)
            || (panel.log_x && x <= 0.0)
        {
            continue;
        }
        x0 = x0.min(x);
        x1 = x1.max(x);
        y0 = y0.min(y);
        y1 = y1.max(y);
    }
    if !x0.is_finite() {
        return ((0.0, 1.0), (0.0, 1.0));
    }
    if x1 <= x0 {
        x1 = if panel.log_x { x0 * 10.0 } else { x0 + 1.0 };
    }
    if let Some(xr) = panel.x_range {
        x0 = xr.0;
        x1 = xr.1;
    }
    if let Some(r) = panel.y_range {
        return ((x0, x1), r);
    }
    if panel.log_y {
        return ((x0, x1), (y0 / 1.5, y1 * 1.5));
    }
    let pad = ((y1 - y0) * 0.05).max(1e-9 * y0.abs().max(y1.abs()).max(1.0));
    ((x0, x1), (y0 - pad, y1 + pad))
}

/// Two series of one panel that look alike (same colour and line style).
pub fn indistinct(panel: &Panel) -> Option<(&str, &str)> {
    let listed: Vec<&Series> = panel.series.iter().filter(|s| s.in_legend).collect();
    for (i, a) in listed.iter().enumerate() {
        for b in &listed[i + 1..] {
            // Markers differ by colour only; lines by colour and style.
            let alike = if a.points_only || b.points_only {
                a.points_only == b.points_only && a.color == b.color
            } else {
                a.color == b.color && a.dash == b.dash
            };
            if alike {
                return Some((&a.name, &b.name));
            }
        }
    }
    None
}

/// The error for the first panel with two series that look alike.
fn refuse_look_alikes<'a>(panels: impl Iterator<Item = &'a Panel>) -> Result<()> {
    for p in panels {
        if let Some((a, b)) = indistinct(p) {
            return Err(anyhow!(
                "plot `{}`: series `{a}` and `{b}` share colour and line style",
                p.title
            ));
        }
    }
    Ok(())
}

/// Renders panels side by side (`cols` per row) into one SVG document; each
/// panel's legend sits to the right of its plotting area. Refuses a panel
/// with two series that look alike.
pub fn render(panels: &[Panel], cols: usize, panel_size: (u32, u32)) -> Result<String> {
    refuse_look_alikes(panels.iter())?;
    let cols = cols.max(1);
    let rows = panels.len().div_ceil(cols);
    let size = (panel_size.0 * cols as u32, panel_size.1 * rows as u32);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow!("plot: {e}"))?;
        let areas = root.split_evenly((rows, cols));
        // One legend width for all, so stacked panels share their x axis.
        let lw = panels
            .iter()
            .filter(|p| !p.no_legend)
            .map(|p| legend_width(p, panel_size.0))
            .max();
        for (panel, area) in panels.iter().zip(areas.iter()) {
            draw_panel(panel, area, lw).map_err(|e| anyhow!("plot `{}`: {e}", panel.title))?;
        }
        root.present().map_err(|e| anyhow!("plot: {e}"))?;
    }
    Ok(svg)
}

/// Renders panels in one row, each with its own width, into one SVG.
pub fn render_row(panels: &[(Panel, u32)], height: u32) -> Result<String> {
    refuse_look_alikes(panels.iter().map(|(p, _)| p))?;
    let width: u32 = panels.iter().map(|(_, w)| *w).sum();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow!("plot: {e}"))?;
        let mut rest = root.clone();
        for (k, (panel, w)) in panels.iter().enumerate() {
            let (area, next) = if k + 1 < panels.len() {
                rest.split_horizontally(*w)
            } else {
                (rest.clone(), rest.clone())
            };
            draw_panel(panel, &area, None).map_err(|e| anyhow!("plot `{}`: {e}", panel.title))?;
            rest = next;
        }
        root.present().map_err(|e| anyhow!("plot: {e}"))?;
    }
    Ok(svg)
}

type Area<'a> = DrawingArea<SVGBackend<'a>, plotters::coord::Shift>;

/// Series in drawing order: the reference (black, thick) last, on top.
fn drawing_order(panel: &Panel) -> impl Iterator<Item = &Series> {
    let is_ref = |s: &&Series| s.color == BLACK && s.width >= 3;
    panel
        .series
        .iter()
        .filter(move |s| !is_ref(s))
        .chain(panel.series.iter().filter(is_ref))
}

/// The `i`-th of 30 distinct looks (10 colours x 3 line styles).
pub fn nth_style(i: usize) -> (RGBColor, Dash) {
    let dash = [Dash::Solid, Dash::Dashed, Dash::Dotted][(i / PALETTE.len()) % 3];
    (PALETTE[i % PALETTE.len()], dash)
}

/// `10⁻²`-style label at a decade, nothing between (those are minor ticks).
pub fn decade_label(v: f64) -> String {
    let e = v.log10();
    if !(e.is_finite() && (e - e.round()).abs() < 1e-9) {
        return String::new();
    }
    let e = e.round() as i64;
    if e == 0 {
        return "1".into();
    }
    let sup = |c: char| match c {
        '-' => '⁻',
        '0' => '⁰',
        '1' => '¹',
        '2' => '²',
        '3' => '³',
        '4' => '⁴',
        '5' => '⁵',
        '6' => '⁶',
        '7' => '⁷',
        '8' => '⁸',
        _ => '⁹',
    };
    format!("10{}", e.to_string().chars().map(sup).collect::<String>())
}

/// True when every x of every series is a whole number (a trial axis).
fn integer_x(panel: &Panel) -> bool {
    let mut any = false;
    for s in &panel.series {
        for &(x, _) in &s.points {
            any = true;
            if (x - x.round()).abs() > 1e-12 || x.abs() > 1e6 {
                return false;
            }
        }
    }
    any
}

/// The number of x labels and their formatter: whole numbers only on an
/// integer (trial) axis, at most 11 of them.
fn x_axis(panel: &Panel, x0: f64, x1: f64) -> (usize, impl Fn(&f64) -> String) {
    let int = integer_x(panel);
    let n = if int {
        ((x1 - x0).round() as usize + 1).clamp(2, 11)
    } else {
        10
    };
    (n, move |v: &f64| {
        if !int {
            let a = v.abs();
            if a != 0.0 && !(1e-3..1e5).contains(&a) {
                format!("{v:.1e}")
            } else {
                let s = format!("{v:.3}");
                let s = s.trim_end_matches('0').trim_end_matches('.');
                if s == "-0" {
                    "0".into()
                } else {
                    s.to_string()
                }
            }
        } else if (v - v.round()).abs() < 1e-9 {
            format!("{}", v.round() as i64)
        } else {
            String::new()
        }
    })
}

/// Width of the legend column for `panel` (about 7 px per character), at
/// most half the panel's width `total`.
pub fn legend_width(panel: &Panel, total: u32) -> u32 {
    let chars = panel
        .series
        .iter()
        .map(|s| s.name.chars().count())
        .max()
        .unwrap_or(0) as u32;
    (chars * 7 + 44).clamp(120, (total / 2).max(120))
}

/// Tick labels of one axis.
type Fmt = Box<dyn Fn(&f64) -> String>;

/// A log axis's labels: `10ⁿ` at every decade when the range spans one,
/// else three significant digits.
fn log_labels(lo: f64, hi: f64) -> Fmt {
    if (hi / lo).log10() >= 1.0 {
        Box::new(|v: &f64| decade_label(*v))
    } else {
        Box::new(|v: &f64| format!("{v:.3}"))
    }
}

/// Margin, label areas and caption of a panel, pixels (see `draw_panel`).
const MARGIN: u32 = 12;
const X_LABELS: u32 = 40;
const Y_LABELS: u32 = 70;
const CAPTION: u32 = 30;

/// Widens one range about its centre so a unit has the same length in
/// pixels on both axes of a `w` x `h` plotting area.
fn equalise(
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
    (w, h): (u32, u32),
) -> ((f64, f64), (f64, f64)) {
    let (w, h) = (w.max(1) as f64, h.max(1) as f64);
    let u = ((x1 - x0) / w).max((y1 - y0) / h);
    let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    (
        (cx - u * w / 2.0, cx + u * w / 2.0),
        (cy - u * h / 2.0, cy + u * h / 2.0),
    )
}

/// Draws one panel into `whole`, its legend `legend` pixels wide (by
/// default as wide as its names need).
fn draw_panel(
    panel: &Panel,
    whole: &Area<'_>,
    legend: Option<u32>,
) -> Result<(), Box<dyn std::error::Error>> {
    let ((mut x0, mut x1), (mut y0, mut y1)) = data_range(panel);
    let (w, h) = whole.dim_in_pixel();
    let lw = if panel.no_legend {
        0
    } else {
        legend.unwrap_or_else(|| legend_width(panel, w))
    };
    let (area, legend_area) = whole.split_horizontally(w - lw);
    let area = &area;
    if !panel.no_legend {
        draw_legend(panel, &legend_area)?;
    }
    if panel.equal_aspect {
        let pw = (w - lw).saturating_sub(2 * MARGIN + Y_LABELS);
        let ph = h.saturating_sub(2 * MARGIN + X_LABELS + CAPTION);
        ((x0, x1), (y0, y1)) = equalise((x0, x1), (y0, y1), (pw, ph));
    }
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(&panel.title, ("sans-serif", 18))
        .margin(MARGIN)
        .x_label_area_size(X_LABELS)
        .y_label_area_size(Y_LABELS);
    let (xn, xlab) = x_axis(panel, x0, x1);
    let xfmt: Fmt = if panel.log_x {
        log_labels(x0, x1)
    } else {
        Box::new(xlab)
    };
    let yfmt: Fmt = if panel.log_y {
        log_labels(y0, y1)
    } else {
        let tiny = 1e-9 * (y1 - y0).abs();
        Box::new(move |v: &f64| {
            let v = if v.abs() < tiny { 0.0 } else { *v };
            let s = format!("{v}");
            if s.len() <= 8 {
                s
            } else if v.abs() >= 1e-3 && v.abs() < 1e5 {
                let s = format!("{v:.4}");
                s.trim_end_matches('0').trim_end_matches('.').to_string()
            } else {
                format!("{v:.2e}")
            }
        })
    };
    let ax = Axes {
        xn,
        xfmt,
        yfmt,
        ranges: ((x0, x1), (y0, y1)),
    };
    match (panel.log_x, panel.log_y) {
        (false, false) => finish(panel, builder.build_cartesian_2d(x0..x1, y0..y1)?, ax),
        (false, true) => finish(
            panel,
            builder.build_cartesian_2d(x0..x1, (y0..y1).log_scale())?,
            ax,
        ),
        (true, false) => finish(
            panel,
            builder.build_cartesian_2d((x0..x1).log_scale(), y0..y1)?,
            ax,
        ),
        (true, true) => finish(
            panel,
            builder.build_cartesian_2d((x0..x1).log_scale(), (y0..y1).log_scale())?,
            ax,
        ),
    }
}

/// A panel's axes: the number of x labels, both formatters, the ranges.
struct Axes {
    xn: usize,
    xfmt: Fmt,
    yfmt: Fmt,
    ranges: ((f64, f64), (f64, f64)),
}

/// Draws the mesh, the frame of the plotting area, the heat map or the
/// series (the reference last) and the labels.
fn finish<'a, X, Y>(
    panel: &Panel,
    mut chart: ChartContext<'a, SVGBackend<'a>, Cartesian2d<X, Y>>,
    ax: Axes,
) -> Result<(), Box<dyn std::error::Error>>
where
    X: plotters::coord::ranged1d::Ranged<ValueType = f64>
        + plotters::coord::ranged1d::ValueFormatter<f64>,
    Y: plotters::coord::ranged1d::Ranged<ValueType = f64>
        + plotters::coord::ranged1d::ValueFormatter<f64>,
{
    let ((x0, x1), (y0, y1)) = ax.ranges;
    let int = integer_x(panel);
    chart
        .configure_mesh()
        .x_desc(&panel.x_label)
        .y_desc(&panel.y_label)
        .x_labels(ax.xn)
        .x_label_formatter(&ax.xfmt)
        .y_label_formatter(&ax.yfmt)
        .x_max_light_lines(if int { 0 } else { 4 })
        .draw()?;
    if let Some(h) = &panel.heat {
        draw_heat(&mut chart, h)?;
    }
    let inside = |x: f64, y: f64| x >= x0 && x <= x1 && y >= y0 && y <= y1;
    let usable = |x: f64, y: f64| (!panel.log_x || x > 0.0) && (!panel.log_y || y > 0.0);
    for s in drawing_order(panel) {
        if panel.break_outside && !s.points_only {
            // One line per stretch inside the window, each with the
            // neighbours that leave it (clamped onto the edge).
            let mut run: Vec<(f64, f64)> = Vec::new();
            let pts = &s.points;
            for (k, &(x, y)) in pts.iter().enumerate() {
                let near_inside = inside(x, y)
                    || (k > 0 && inside(pts[k - 1].0, pts[k - 1].1))
                    || pts.get(k + 1).is_some_and(|p| inside(p.0, p.1));
                if near_inside && usable(x, y) {
                    run.push((x.clamp(x0, x1), y.clamp(y0, y1)));
                } else if !run.is_empty() {
                    draw_series(&mut chart, s, std::mem::take(&mut run))?;
                }
            }
            if !run.is_empty() {
                draw_series(&mut chart, s, run)?;
            }
            continue;
        }
        let pts: Vec<(f64, f64)> = s
            .points
            .iter()
            .filter(|&&(x, y)| usable(x, y) && (!s.points_only || inside(x, y)))
            .map(|&(x, y)| (x.clamp(x0, x1), y.clamp(y0, y1)))
            .collect();
        draw_series(&mut chart, s, pts)?;
    }
    let font = ("sans-serif", 12).into_font();
    for l in &panel.labels {
        if inside(l.x, l.y) && usable(l.x, l.y) {
            chart.draw_series(std::iter::once(Text::new(
                l.text.clone(),
                (l.x, l.y),
                font.clone().color(&l.color),
            )))?;
        }
    }
    // The frame: the plotting area's edges (a clipped line lies on it).
    chart.draw_series(std::iter::once(Rectangle::new(
        [(x0, y0), (x1, y1)],
        BLACK.stroke_width(1),
    )))?;
    Ok(())
}

/// The heat map's cells, each in the viridis colour of its log10 value.
fn draw_heat<'a, X, Y>(
    chart: &mut ChartContext<'a, SVGBackend<'a>, Cartesian2d<X, Y>>,
    h: &Heat,
) -> Result<(), Box<dyn std::error::Error>>
where
    X: plotters::coord::ranged1d::Ranged<ValueType = f64>,
    Y: plotters::coord::ranged1d::Ranged<ValueType = f64>,
{
    let (lo, hi) = h.scale();
    let cells = h.rows.iter().zip(&h.values).flat_map(|(&r, vals)| {
        vals.iter().enumerate().filter_map(move |(j, &v)| {
            let (a, b) = (*h.x_edges.get(j)?, *h.x_edges.get(j + 1)?);
            let t = if v > 0.0 && v.is_finite() {
                (v.log10() - lo) / (hi - lo)
            } else {
                0.0
            };
            Some(Rectangle::new(
                [(a, r - 0.5), (b, r + 0.5)],
                viridis(t).filled(),
            ))
        })
    });
    chart.draw_series(cells)?;
    Ok(())
}

fn draw_series<'a, X, Y>(
    chart: &mut ChartContext<'a, SVGBackend<'a>, Cartesian2d<X, Y>>,
    s: &Series,
    pts: Vec<(f64, f64)>,
) -> Result<(), Box<dyn std::error::Error>>
where
    X: plotters::coord::ranged1d::Ranged<ValueType = f64>,
    Y: plotters::coord::ranged1d::Ranged<ValueType = f64>,
{
    let color = s.color;
    if let Some(band) = &s.band {
        let mut poly: Vec<(f64, f64)> = band.iter().map(|&(x, _, hi)| (x, hi)).collect();
        poly.extend(band.iter().rev().map(|&(x, lo, _)| (x, lo)));
        chart.draw_series(std::iter::once(Polygon::new(
            poly,
            color.mix(0.18).filled(),
        )))?;
    }
    let style = color.stroke_width(s.width);
    if s.points_only && s.cross {
        chart.draw_series(pts.iter().map(|&p| Cross::new(p, 6, color.stroke_width(2))))?;
        return Ok(());
    }
    if s.points_only {
        chart.draw_series(pts.iter().map(|&p| Circle::new(p, 4, color.filled())))?;
        return Ok(());
    }
    // Dashes along a long, dense curve would emit one SVG element per dash.
    match s.dash {
        Dash::Dashed if pts.len() <= 1500 => {
            chart.draw_series(DashedLineSeries::new(pts.clone(), 8, 5, style))?;
        }
        Dash::Dotted if pts.len() <= 1500 => {
            chart.draw_series(DashedLineSeries::new(pts.clone(), 2, 4, style))?;
        }
        _ => {
            chart.draw_series(LineSeries::new(pts.clone(), style))?;
        }
    }
    if s.markers {
        chart.draw_series(pts.iter().map(|&p| Circle::new(p, 3, color.filled())))?;
    }
    if s.diverged {
        if let Some(&p) = pts.last() {
            chart.draw_series(std::iter::once(Cross::new(p, 7, color.stroke_width(3))))?;
        }
    }
    Ok(())
}

/// The legend, outside the plotting area: one swatch per series in its own
/// colour and line style (a cross for a diverged one), then its name.
fn draw_legend(panel: &Panel, area: &Area<'_>) -> Result<(), Box<dyn std::error::Error>> {
    let font = ("sans-serif", 13).into_font();
    let row = 20;
    let top = 40;
    if let Some(h) = &panel.heat {
        return draw_colour_bar(h, area);
    }
    for (i, s) in panel.series.iter().filter(|s| s.in_legend).enumerate() {
        let y = top + row * i as i32;
        let c = s.color;
        let st = c.stroke_width(s.width.min(3));
        if s.points_only && s.cross {
            area.draw(&Cross::new((14, y), 5, c.stroke_width(2)))?;
        } else if s.points_only {
            area.draw(&Circle::new((14, y), 4, c.filled()))?;
        } else {
            match s.dash {
                Dash::Solid => area.draw(&PathElement::new(vec![(2, y), (28, y)], st))?,
                Dash::Dashed => {
                    for x in [2, 15] {
                        area.draw(&PathElement::new(vec![(x, y), (x + 8, y)], st))?;
                    }
                }
                Dash::Dotted => {
                    for x in [2, 8, 14, 20, 26] {
                        area.draw(&PathElement::new(vec![(x, y), (x + 2, y)], st))?;
                    }
                }
            }
            if s.diverged {
                area.draw(&Cross::new((31, y), 4, c.stroke_width(2)))?;
            }
        }
        area.draw(&Text::new(s.name.clone(), (40, y - 7), font.clone()))?;
    }
    Ok(())
}

/// The heat map's colour bar: a vertical gradient labelled at its decades.
fn draw_colour_bar(h: &Heat, area: &Area<'_>) -> Result<(), Box<dyn std::error::Error>> {
    let (lo, hi) = h.scale();
    let (_, height) = area.dim_in_pixel();
    let (top, bottom) = (50i32, height as i32 - 60);
    let steps = 64;
    let span = (bottom - top).max(steps);
    for k in 0..steps {
        let y_a = bottom - span * k / steps;
        let y_b = bottom - span * (k + 1) / steps;
        let c = viridis((k as f64 + 0.5) / steps as f64);
        area.draw(&Rectangle::new([(8, y_b), (28, y_a)], c.filled()))?;
    }
    area.draw(&Rectangle::new([(8, bottom - span), (28, bottom)], BLACK))?;
    let font = ("sans-serif", 12).into_font();
    let decades = (hi - lo).round() as i32;
    let every = (decades / 8).max(1);
    for d in (0..=decades).step_by(every as usize) {
        let y = bottom - span * d / decades.max(1);
        area.draw(&PathElement::new(vec![(28, y), (33, y)], BLACK))?;
        area.draw(&Text::new(
            decade_label(10f64.powi(lo as i32 + d)),
            (36, y - 6),
            font.clone(),
        ))?;
    }
    area.draw(&Text::new(h.label.clone(), (2, top - 30), font))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn panel(series: Vec<Series>) -> Panel {
        Panel {
            title: "t".into(),
            x_label: "x".into(),
            y_label: "y".into(),
            series,
            log_y: false,
            y_range: None,
            x_range: None,
            ..Default::default()
        }
    }

    #[test]
    fn a_diverged_series_never_sets_the_range() {
        let p = panel(vec![
            Series::line("a", vec![(0.0, 0.0), (10.0, 40.0)], BLUE),
            Series::line("bad", vec![(0.0, 0.0), (0.1, 1e9)], RED).diverged(),
            Series::reference("y_d", vec![(0.0, -1.0), (10.0, 41.0)]),
        ]);
        let ((x0, x1), (y0, y1)) = data_range(&p);
        assert_eq!((x0, x1), (0.0, 10.0));
        // The reference and `a` are covered, with 5 % margin, not the 1e9.
        assert!((y0 - (-1.0 - 2.1)).abs() < 1e-12 && (y1 - (41.0 + 2.1)).abs() < 1e-12);
    }

    #[test]
    fn look_alike_series_are_refused() {
        let p = panel(vec![
            Series::line("a", vec![(0.0, 0.0)], BLUE),
            Series::line("b", vec![(0.0, 1.0)], BLUE),
        ]);
        let e = render(&[p], 1, (400, 300)).unwrap_err();
        assert_eq!(
            e.to_string(),
            "plot `t`: series `a` and `b` share colour and line style"
        );
        let ok = panel(vec![
            Series::line("a", vec![(0.0, 0.0)], BLUE),
            Series::line("b", vec![(0.0, 1.0)], BLUE).dashed(),
        ]);
        assert!(render(&[ok], 1, (400, 300)).is_ok());
    }

    #[test]
    fn decade_labels() {
        assert_eq!(decade_label(0.01), "10⁻²");
        assert_eq!(decade_label(1.0), "1");
        assert_eq!(decade_label(1000.0), "10³");
        assert_eq!(decade_label(0.02), "");
    }

    #[test]
    fn palette_has_ten_distinct_colours() {
        for (i, a) in PALETTE.iter().enumerate() {
            for b in &PALETTE[i + 1..] {
                assert_ne!(a, b);
            }
        }
    }
}
