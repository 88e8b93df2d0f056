//! SVG line charts (plotters, SVG backend only: no system fonts needed).

use anyhow::{anyhow, Result};
use plotters::coord::combinators::IntoLogRange;
use plotters::prelude::*;

/// One line on a panel.
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub color: RGBColor,
    pub dashed: bool,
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
            dashed: false,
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
        self.dashed = true;
        self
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

pub const RED: RGBColor = RGBColor(214, 39, 40);
pub const BLUE: RGBColor = RGBColor(31, 119, 180);
pub const GREEN: RGBColor = RGBColor(44, 160, 44);
pub const ORANGE: RGBColor = RGBColor(255, 127, 14);
pub const GREY: RGBColor = RGBColor(90, 90, 90);
pub const PURPLE: RGBColor = RGBColor(148, 103, 189);

/// Colours for one line per controller or method, in order.
pub const PALETTE: [RGBColor; 6] = [GREY, BLUE, GREEN, ORANGE, PURPLE, BROWN];
pub const BROWN: RGBColor = RGBColor(140, 86, 75);

fn data_range(panel: &Panel) -> ((f64, f64), (f64, f64)) {
    let pts = panel.series.iter().flat_map(|s| s.points.iter());
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    let band_pts = panel.series.iter().flat_map(|s| {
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

/// Renders panels side by side (`cols` per row) into one SVG document.
pub fn render(panels: &[Panel], cols: usize, panel_size: (u32, u32)) -> Result<String> {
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

fn draw_panel(panel: &Panel, area: &Area<'_>) -> Result<(), Box<dyn std::error::Error>> {
    let ((x0, x1), (y0, y1)) = data_range(panel);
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
        chart
            .configure_mesh()
            .x_desc(&panel.x_label)
            .y_desc(&panel.y_label)
            .y_label_formatter(&|v| format!("{v:.0e}"))
            .draw()?;
        for s in &panel.series {
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .filter(|p| p.1 > 0.0)
                .map(|&(x, y)| (x, clip(y)))
                .collect();
            draw_series(&mut chart, s, pts)?;
        }
        legend(&mut chart)?;
    } else {
        let mut chart = builder.build_cartesian_2d(x0..x1, y0..y1)?;
        chart
            .configure_mesh()
            .x_desc(&panel.x_label)
            .y_desc(&panel.y_label)
            .draw()?;
        for s in &panel.series {
            let pts: Vec<(f64, f64)> = s
                .points
                .iter()
                .filter(|&&(x, y)| keep(s, x, y))
                .map(|&(x, y)| (x.clamp(x0, x1), clip(y)))
                .collect();
            draw_series(&mut chart, s, pts)?;
        }
        legend(&mut chart)?;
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
    let style = color.stroke_width(2);
    if s.points_only {
        chart
            .draw_series(pts.iter().map(|&p| Circle::new(p, 4, color.filled())))?
            .label(s.name.clone())
            .legend(move |(x, y)| Circle::new((x + 10, y), 4, color.filled()));
        return Ok(());
    }
    // Dashes along a long, dense curve would emit one SVG element per dash.
    let anno = if s.dashed && pts.len() <= 1500 {
        chart.draw_series(DashedLineSeries::new(pts.clone(), 6, 4, style))?
    } else {
        chart.draw_series(LineSeries::new(pts.clone(), style))?
    };
    anno.label(s.name.clone())
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], color.stroke_width(2)));
    if s.markers {
        chart.draw_series(pts.iter().map(|&p| Circle::new(p, 3, color.filled())))?;
    }
    Ok(())
}

fn legend<'a, X, Y>(
    chart: &mut ChartContext<'a, SVGBackend<'a>, Cartesian2d<X, Y>>,
) -> Result<(), Box<dyn std::error::Error>>
where
    X: plotters::coord::ranged1d::Ranged<ValueType = f64>,
    Y: plotters::coord::ranged1d::Ranged<ValueType = f64>,
{
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()?;
    Ok(())
}
