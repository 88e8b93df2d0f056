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
}

/// One chart.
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
/// one is drawn up to the edge, never allowed to set the range), 5 % margin.
pub fn data_range(panel: &Panel) -> ((f64, f64), (f64, f64)) {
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
        if !(x.is_finite() && y.is_finite()) || (panel.log_y && y <= 0.0) {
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
        x1 = x0 + 1.0;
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
    let pad = ((y1 - y0) * 0.05).max(1e-9);
    ((x0, x1), (y0 - pad, y1 + pad))
}

/// Two series of one panel that look alike (same colour and line style).
pub fn indistinct(panel: &Panel) -> Option<(&str, &str)> {
    for (i, a) in panel.series.iter().enumerate() {
        for b in &panel.series[i + 1..] {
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

/// Renders panels side by side (`cols` per row) into one SVG document; each
/// panel's legend sits to the right of its plotting area. Refuses a panel
/// with two series that look alike.
pub fn render(panels: &[Panel], cols: usize, panel_size: (u32, u32)) -> Result<String> {
    for p in panels {
        if let Some((a, b)) = indistinct(p) {
            return Err(anyhow!(
                "plot `{}`: series `{a}` and `{b}` share colour and line style",
                p.title
            ));
        }
    }
    let cols = cols.max(1);
    let rows = panels.len().div_ceil(cols);
    let size = (panel_size.0 * cols as u32, panel_size.1 * rows as u32);
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(|e| anyhow!("plot: {e}"))?;
        let areas = root.split_evenly((rows, cols));
        for (panel, area) in panels.iter().zip(areas.iter()) {
            draw_panel(panel, area).map_err(|e| anyhow!("plot `{}`: {e}", panel.title))?;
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

/// Width of the legend column for `panel` (about 7 px per character).
fn legend_width(panel: &Panel, total: u32) -> u32 {
    let chars = panel
        .series
        .iter()
        .map(|s| s.name.chars().count())
        .max()
        .unwrap_or(0) as u32;
    (chars * 7 + 44).clamp(120, total * 2 / 5)
}

fn draw_panel(panel: &Panel, whole: &Area<'_>) -> Result<(), Box<dyn std::error::Error>> {
    let ((x0, x1), (y0, y1)) = data_range(panel);
    let (w, _) = whole.dim_in_pixel();
    let (area, legend_area) = whole.split_horizontally(w - legend_width(panel, w));
    let area = &area;
    draw_legend(panel, &legend_area)?;
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(&panel.title, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(70);
    let clip = |y: f64| y.clamp(y0, y1);
    let keep =
        |s: &Series, x: f64, y: f64| !s.points_only || (x >= x0 && x <= x1 && y >= y0 && y <= y1);
    if panel.log_y {
        let mut chart = builder.build_cartesian_2d(x0..x1, (y0..y1).log_scale())?;
        let decades = (y1 / y0).log10();
        let ylab = |v: &f64| {
            if decades >= 1.0 {
                decade_label(*v)
            } else {
                format!("{v:.3}")
            }
        };
        let (xn, xlab) = x_axis(panel, x0, x1);
        chart
            .configure_mesh()
            .x_desc(&panel.x_label)
            .y_desc(&panel.y_label)
            .y_label_formatter(&ylab)
            .x_labels(xn)
            .x_label_formatter(&xlab)
            .x_max_light_lines(if integer_x(panel) { 0 } else { 4 })
            .draw()?;
        for s in drawing_order(panel) {
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .filter(|p| p.1 > 0.0)
                .map(|&(x, y)| (x, clip(y)))
                .collect();
            draw_series(&mut chart, s, pts)?;
        }
    } else {
        let mut chart = builder.build_cartesian_2d(x0..x1, y0..y1)?;
        let (xn, xlab) = x_axis(panel, x0, x1);
        chart
            .configure_mesh()
            .x_desc(&panel.x_label)
            .y_desc(&panel.y_label)
            .x_labels(xn)
            .x_label_formatter(&xlab)
            .x_max_light_lines(if integer_x(panel) { 0 } else { 4 })
            .draw()?;
        for s in drawing_order(panel) {
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .filter(|&&(x, y)| keep(s, x, y))
                .map(|&(x, y)| (x.clamp(x0, x1), clip(y)))
                .collect();
            draw_series(&mut chart, s, pts)?;
        }
    }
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
    for (i, s) in panel.series.iter().enumerate() {
        let y = top + row * i as i32;
        let c = s.color;
        let st = c.stroke_width(s.width.min(3));
        if s.points_only {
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
                area.draw(&Cross::new((30, y), 5, c.stroke_width(2)))?;
            }
        }
        area.draw(&Text::new(s.name.clone(), (38, y - 7), font.clone()))?;
    }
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
