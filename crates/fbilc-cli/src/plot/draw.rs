//! Drawing one panel with plotters: the chart, its series, heat map,
//! legend and colour bar.

use super::axes::*;
use super::*;
use plotters::coord::combinators::IntoLogRange;

/// Draws one panel into `whole`, its legend `legend` pixels wide (by
/// default as wide as its names need).
pub(super) fn draw_panel(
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
