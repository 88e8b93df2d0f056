//! SVG line charts (plotters, SVG backend only: no system fonts needed):
//! the [`Panel`] and [`Series`] a figure is made of ([`render`]), their axes
//! (`axes`) and the drawing itself (`draw`). Long series are reduced to
//! what a panel can show ([`envelope`]): the minimum and maximum of every
//! pixel column, so a peak is never lost.

mod axes;
mod draw;
#[cfg(test)]
mod tests;

pub use axes::{data_range, decade_label, legend_width};
use draw::draw_panel;

use anyhow::{anyhow, Result};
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

/// Pixel columns a long series is reduced to: a panel is at most about
/// 1100 pixels wide, and every column keeps its first, last, lowest and
/// highest point (at most 4 x this many points a series).
pub const COLUMNS: usize = 1024;

/// The indices of `0..len` that draw the same picture on `columns` pixel
/// columns as all of them (the M4 reduction of Jugel et al., "M4: a
/// visualization-oriented time series data aggregation", VLDB 2014): the
/// samples are split into `columns` equal runs, and each run keeps its first
/// and last sample and, for every series, the sample of its minimum and of
/// its maximum (non-finite values are kept, so a divergence shows). All of
/// them when `len <= 4 columns`. In increasing order, without repeats.
pub fn envelope(
    len: usize,
    columns: usize,
    series: &[&dyn Fn(usize) -> Option<f64>],
) -> Vec<usize> {
    let columns = columns.max(1);
    if len <= 4 * columns {
        return (0..len).collect();
    }
    let mut keep = Vec::with_capacity(columns * (2 + 2 * series.len()));
    for c in 0..columns {
        let (lo, hi) = (c * len / columns, (c + 1) * len / columns);
        if lo >= hi {
            continue;
        }
        keep.push(lo);
        keep.push(hi - 1);
        for s in series {
            let (mut min, mut max) = (None::<(f64, usize)>, None::<(f64, usize)>);
            for i in lo..hi {
                let Some(v) = s(i) else { continue };
                if !v.is_finite() {
                    keep.push(i);
                    continue;
                }
                if min.is_none_or(|(m, _)| v < m) {
                    min = Some((v, i));
                }
                if max.is_none_or(|(m, _)| v > m) {
                    max = Some((v, i));
                }
            }
            keep.extend(min.map(|m| m.1));
            keep.extend(max.map(|m| m.1));
        }
    }
    keep.sort_unstable();
    keep.dedup();
    keep
}

/// A line's points reduced by [`envelope`] to [`COLUMNS`] pixel columns.
fn reduce(points: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    if points.len() <= 4 * COLUMNS {
        return points;
    }
    let y = |i: usize| Some(points[i].1);
    envelope(points.len(), COLUMNS, &[&y])
        .into_iter()
        .map(|i| points[i])
        .collect()
}

impl Series {
    pub fn line(name: impl Into<String>, points: Vec<(f64, f64)>, color: RGBColor) -> Self {
        Self {
            name: name.into(),
            points: reduce(points),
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
pub(super) fn refuse_look_alikes<'a>(panels: impl Iterator<Item = &'a Panel>) -> Result<()> {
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

pub(super) type Area<'a> = DrawingArea<SVGBackend<'a>, plotters::coord::Shift>;

/// Series in drawing order: the reference (black, thick) last, on top.
pub(super) fn drawing_order(panel: &Panel) -> impl Iterator<Item = &Series> {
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
