//! The feedback loops of the compared controllers as a control engineer
//! reads them: the closed-loop poles (with a zoom on z = 1), the Bode
//! magnitude and phase of `L = H C` with the margins marked, and the
//! Nyquist plot near −1 with the Ms circle.

use anyhow::Result;
use fbilc::experiment::{ControllerAnalysis, ControllerId, ExperimentResult};
use fbilc::plant::freq;
use fbilc::plant::DiscreteSs;
use std::path::Path;

use crate::figures::{style_of, write_csv, write_svg, Figure};
use crate::plot::{self, Dash, Label, Panel, Series};
use crate::report::fmt_radius;

/// Poles within this distance of the unit circle are labelled with their radius.
pub const LABEL_NEAR_CIRCLE: f64 = 1e-3;

/// The loops to draw: a 2-DOF controller closes the same loop as its PID,
/// so it is drawn once.
fn loops(res: &ExperimentResult) -> Vec<&ControllerAnalysis> {
    res.controllers
        .iter()
        .filter(|c| {
            !matches!(
                c.id,
                ControllerId::Learned2Dof | ControllerId::DlIftWithFeedforward
            )
        })
        .collect()
}

fn arc(center: (f64, f64), r: f64, from: f64, to: f64, n: usize) -> Vec<(f64, f64)> {
    (0..=n)
        .map(|k| {
            let a = from + (to - from) * k as f64 / n as f64;
            (center.0 + r * a.cos(), center.1 + r * a.sin())
        })
        .collect()
}

/// Every controller's closed-loop poles: the whole z-plane with the unit
/// circle, and a zoom around z = 1 where the integrators' poles crowd,
/// with the radius of every pole within 1e-3 of the circle written beside it.
pub fn fig_poles(dir: &Path, res: &ExperimentResult) -> Result<Option<Figure>> {
    if res.controllers.is_empty() {
        return Ok(None);
    }
    write_csv(
        &dir.join("poles.csv"),
        &["controller_index", "re", "im", "modulus"],
        res.controllers.iter().enumerate().flat_map(|(i, c)| {
            c.poles
                .iter()
                .map(move |z| vec![Some(i as f64), Some(z.re), Some(z.im), Some(z.norm())])
        }),
    )?;
    let loops = loops(res);
    let (whole, names) = whole_plane(res, &loops);
    let window = ZoomWindow::around_one(&loops);
    let zoom = zoom_panel(res, &loops, &names, &window);
    let mut whole = Panel {
        title: "closed-loop poles (z-plane)".into(),
        labels: labels_outside(res, &loops, &window),
        x_label: "Re z".into(),
        y_label: "Im z".into(),
        series: whole,
        y_range: Some((-1.5, 1.5)),
        x_range: Some((-1.5, 1.5)),
        no_legend: true,
        equal_aspect: true,
        ..Default::default()
    };
    crate::figures::make_distinct(&mut whole);
    let zoom_width = 540 + plot::legend_width(&zoom, u32::MAX);
    let svg = plot::render_row(&[(whole, 540), (zoom, zoom_width)], 600)?;
    write_svg(dir, "poles.svg", &svg)?;
    Ok(Some(Figure {
        id: "poles".into(),
        caption: format!(
            "Closed-loop poles of every controller's loop on the actual plant (a 2-DOF controller shares its PID's \
             loop), with the unit circle; poles beyond |z| = 1.5 are counted in the legend. Right: a zoom around z = 1, \
             where every pole within {LABEL_NEAR_CIRCLE:.0e} of the unit circle carries its radius (a radius of \
             1 − 4e-9 is stable on paper and marginal in practice). In poles.csv, controller_index is the \
             order of the controller table."
        ),
        svg,
        files: vec!["poles.csv".into(), "poles.svg".into()],
    }))
}

fn pole_points(c: &ControllerAnalysis) -> Vec<(f64, f64)> {
    c.poles.iter().map(|z| (z.re, z.im)).collect()
}

/// The whole plane: the unit circle and every loop's poles, with each
/// loop's legend text (its largest radius, and how many poles are off the
/// plot).
fn whole_plane(
    res: &ExperimentResult,
    loops: &[&ControllerAnalysis],
) -> (Vec<Series>, Vec<String>) {
    let mut names = vec!["|z| = 1".to_string()];
    let mut whole = vec![Series::line(
        "|z| = 1",
        arc((0.0, 0.0), 1.0, 0.0, std::f64::consts::TAU, 360),
        plot::GREY,
    )
    .dashed()];
    for c in loops {
        let outside = c.poles.iter().filter(|z| z.norm() > 1.5).count();
        let mut label = format!("{}: max |z| = {}", c.label(), fmt_radius(c.max_pole_radius));
        if outside > 0 {
            label.push_str(&format!(", {outside} off the plot"));
        }
        whole.push(Series::points(
            c.label(),
            pole_points(c),
            style_of(&c.id, res).0,
        ));
        names.push(label);
    }
    (whole, names)
}

/// The zoom's window on z = 1: wide and tall enough for every pole within
/// 0.1 of it, with a 20 % margin.
struct ZoomWindow {
    x: (f64, f64),
    y: (f64, f64),
    half_width: f64,
}

impl ZoomWindow {
    fn around_one(loops: &[&ControllerAnalysis]) -> Self {
        let near: Vec<fbilc::c64> = loops
            .iter()
            .flat_map(|c| c.poles.iter().copied())
            .filter(|z| (z - fbilc::c64::new(1.0, 0.0)).norm() < 0.1)
            .collect();
        let left = near.iter().map(|z| 1.0 - z.re).fold(0.0, f64::max) * 1.2;
        let high = near.iter().map(|z| z.im.abs()).fold(0.0, f64::max) * 1.2;
        let d = left.max(high / 0.65).max(0.01);
        Self {
            x: (1.0 - d, 1.0 + 0.35 * d),
            y: (-0.65 * d, 0.65 * d),
            half_width: d,
        }
    }

    fn contains(&self, z: &fbilc::c64) -> bool {
        z.re >= self.x.0 && z.re <= self.x.1 && z.im >= self.y.0 && z.im <= self.y.1
    }
}

/// True for a pole in the upper half plane within [`LABEL_NEAR_CIRCLE`] of
/// the unit circle: it gets its radius written beside it.
fn near_circle(z: &fbilc::c64) -> bool {
    (1.0 - z.norm()).abs() <= LABEL_NEAR_CIRCLE && z.im >= -1e-12
}

/// The zoom on z = 1: the arc, every loop's poles, and a label with the
/// radius of every pole near the circle, stacked so none overlaps another.
fn zoom_panel(
    res: &ExperimentResult,
    loops: &[&ControllerAnalysis],
    names: &[String],
    w: &ZoomWindow,
) -> Panel {
    let half = w.half_width.min(1.0).asin();
    let mut zoom = vec![Series::line(
        "|z| = 1",
        arc((0.0, 0.0), 1.0, -half, half, 400),
        plot::GREY,
    )
    .dashed()];
    let mut labels = Vec::new();
    for (c, name) in loops.iter().zip(&names[1..]) {
        let color = style_of(&c.id, res).0;
        zoom.push(Series::points(name.clone(), pole_points(c), color));
        for z in c.poles.iter().filter(|z| w.contains(z) && near_circle(z)) {
            labels.push(Label {
                x: z.re,
                y: z.im,
                text: format!("{}: |z| = {}", c.label(), fmt_radius(z.norm())),
                color,
            });
        }
    }
    // Stack the labels downwards from their pole so none overlaps another;
    // they start left of the pole (the window's right part is outside the circle).
    labels.sort_by(|a, b| b.y.total_cmp(&a.y));
    let step = 0.07 * (w.y.1 - w.y.0);
    let mut next = f64::INFINITY;
    for l in &mut labels {
        let y = (l.y + 0.5 * step).min(next);
        l.y = y;
        l.x = w.x.0 + 0.03 * (w.x.1 - w.x.0);
        next = y - step;
    }
    let mut zoom = Panel {
        title: format!("zoom on z = 1 (±{:.2})", w.half_width),
        x_label: "Re z".into(),
        y_label: "Im z".into(),
        series: zoom,
        y_range: Some(w.y),
        x_range: Some(w.x),
        labels,
        equal_aspect: true,
        ..Default::default()
    };
    crate::figures::make_distinct(&mut zoom);
    zoom
}

/// Labels for the poles near the circle but outside the zoom, on the whole plane.
fn labels_outside(
    res: &ExperimentResult,
    loops: &[&ControllerAnalysis],
    w: &ZoomWindow,
) -> Vec<Label> {
    let mut labels = Vec::new();
    for c in loops {
        for z in c.poles.iter().filter(|z| !w.contains(z) && near_circle(z)) {
            labels.push(Label {
                x: z.re + 0.04,
                y: z.im + 0.12 * (1 + labels.len()) as f64,
                text: format!("|z| = {}", fmt_radius(z.norm())),
                color: style_of(&c.id, res).0,
            });
        }
    }
    labels
}

/// `arg` of `v` in degrees shifted by whole turns into (−360, 0] at the
/// first point of the curve, so every loop's phase starts on one scale.
fn shift_phase(phase_deg: &[f64]) -> Vec<f64> {
    let Some(&p0) = phase_deg.first() else {
        return Vec::new();
    };
    let turns = (p0 / 360.0).ceil();
    phase_deg.iter().map(|p| p - 360.0 * turns).collect()
}

/// Four significant digits, scientific beyond 1e4.
fn sig(v: f64) -> String {
    if v.abs() >= 1e4 {
        format!("{v:.3e}")
    } else {
        format!("{v:.4}")
    }
}

fn db(m: f64) -> f64 {
    20.0 * m.log10()
}

/// Phase of `L` at `omega` on the same turn as the curve's `near` value.
fn phase_at(plant: &DiscreteSs, c: &ControllerAnalysis, omega: f64, near: f64) -> f64 {
    let p = c.loop_gain(plant, omega).arg().to_degrees();
    p + 360.0 * ((near - p) / 360.0).round()
}

/// Linear interpolation of `ys` over the log-spaced grid `omega` at `w`.
fn interp_log(omega: &[f64], ys: &[f64], w: f64) -> f64 {
    let k = omega.partition_point(|x| *x < w).clamp(1, omega.len() - 1);
    let (a, b) = (omega[k - 1].ln(), omega[k].ln());
    let t = ((w.ln() - a) / (b - a)).clamp(0.0, 1.0);
    ys[k - 1] + t * (ys[k] - ys[k - 1])
}

/// The Bode diagram of every loop `L = H C` on a log-frequency axis:
/// magnitude with the 0 dB line and the gain margin marked at the phase
/// crossover, phase with the −180° line and the phase margin marked at the
/// gain crossover.
pub fn fig_bode(dir: &Path, res: &ExperimentResult, plant: &DiscreteSs) -> Result<Option<Figure>> {
    if res.controllers.is_empty() {
        return Ok(None);
    }
    let omega = freq::grid(plant.ts(), 600);
    let bodes: Vec<freq::Bode> = res
        .controllers
        .iter()
        .map(|c| freq::bode_of(&omega, |w| c.loop_gain(plant, w)))
        .collect();
    let mut header = vec!["omega".to_string()];
    for c in &res.controllers {
        header.push(format!("mag_db_{}", c.id.key()));
        header.push(format!("phase_deg_{}", c.id.key()));
    }
    let href: Vec<&str> = header.iter().map(String::as_str).collect();
    write_csv(
        &dir.join("bode.csv"),
        &href,
        (0..omega.len()).map(|k| {
            let mut row = vec![Some(omega[k])];
            for b in &bodes {
                row.push(Some(db(b.magnitude[k])));
                row.push(Some(b.phase_deg[k]));
            }
            row
        }),
    )?;
    let (w0, w1) = (omega[0], *omega.last().expect("grid"));
    let (mut mag, mut phase) = bode_series(res, plant, &omega, &bodes);
    mag.push(Series::line("0 dB", vec![(w0, 0.0), (w1, 0.0)], plot::GREY).styled(Dash::Dotted));
    phase.push(
        Series::line("−180°", vec![(w0, -180.0), (w1, -180.0)], plot::GREY).styled(Dash::Dotted),
    );
    mag.sort_by_key(|s| !s.in_legend);
    phase.sort_by_key(|s| !s.in_legend);
    let mut mag = Panel {
        title: "loop gain |L| = |H C| (dots: phase crossovers, where the gain margin is read)"
            .into(),
        x_label: "ω [rad/s]".into(),
        y_label: "|L| [dB]".into(),
        series: mag,
        log_x: true,
        ..Default::default()
    };
    let mut phase = Panel {
        title: "phase of L (dots: gain crossovers, where the phase margin is read)".into(),
        x_label: "ω [rad/s]".into(),
        y_label: "arg L [deg]".into(),
        series: phase,
        log_x: true,
        ..Default::default()
    };
    crate::figures::make_distinct(&mut mag);
    crate::figures::make_distinct(&mut phase);
    let svg = plot::render(&[mag, phase], 1, (1200, 480))?;
    write_svg(dir, "bode.svg", &svg)?;
    Ok(Some(Figure {
        id: "bode".into(),
        caption: format!(
            "Bode diagram of every loop L = H C on the actual plant, from 1e-4 π/Ts to the Nyquist frequency \
             π/Ts = {:.4} rad/s. The gain margin is the distance below 0 dB at a phase crossover (a dot on the \
             magnitude), the phase margin the distance above −180° at the gain crossover (a dot on the phase); the \
             legend gives both, as python-control reports them. An unstable loop has no margins. Each phase curve is \
             shifted by whole turns to start in (−360°, 0]. bode.csv holds the unshifted phase.",
            w1
        ),
        svg,
        files: vec!["bode.csv".into(), "bode.svg".into()],
    }))
}

/// The magnitude and phase curves of every loop shown, with its margins in
/// the legend, then the markers at the crossovers (unlisted).
fn bode_series(
    res: &ExperimentResult,
    plant: &DiscreteSs,
    omega: &[f64],
    bodes: &[freq::Bode],
) -> (Vec<Series>, Vec<Series>) {
    let (mut mag, mut phase) = (Vec::new(), Vec::new());
    let (mut marks_mag, mut marks_phase) = (Vec::new(), Vec::new());
    let shown = loops(res);
    for (c, b) in res.controllers.iter().zip(bodes) {
        if !shown.iter().any(|l| l.id == c.id) {
            continue;
        }
        let (color, dash) = style_of(&c.id, res);
        let m = &c.margins;
        let label = if c.stable() {
            let gm = m
                .gain_margin
                .map_or("GM ∞".into(), |g| format!("GM {:.1} dB", db(g)));
            let pm = m
                .phase_margin_deg
                .map_or("PM ∞".into(), |p| format!("PM {p:.0}°"));
            format!("{}: {gm}, {pm}", c.label())
        } else {
            format!("{}: unstable loop", c.label())
        };
        let mag_db: Vec<f64> = b.magnitude.iter().map(|v| db(*v)).collect();
        let ph = shift_phase(&b.phase_deg);
        let curve = |name: String, ys: &[f64]| {
            Series::line(
                name,
                omega.iter().copied().zip(ys.iter().copied()).collect(),
                color,
            )
            .styled(dash)
        };
        mag.push(curve(label, &mag_db));
        phase.push(curve(c.label(), &ph));
        if !c.stable() {
            continue;
        }
        if let Some(w) = m.phase_crossover {
            let at = (w, db(c.loop_gain(plant, w).norm()));
            marks_mag.push(Series::points("", vec![at], color).unlisted());
        }
        if let Some(w) = m.gain_crossover {
            let near = interp_log(omega, &ph, w);
            let at = (w, phase_at(plant, c, w, near));
            marks_phase.push(Series::points("", vec![at], color).unlisted());
        }
    }
    mag.extend(marks_mag);
    phase.extend(marks_phase);
    (mag, phase)
}

/// The Nyquist plot of every loop near −1: the curve `L(e^{jωTs})` for
/// 0 < ω < π/Ts, each loop's point closest to −1 (at distance 1/Ms), and
/// the Ms circle `|1 + L| = 1/Ms` of the recommended controller.
pub fn fig_nyquist(
    dir: &Path,
    res: &ExperimentResult,
    plant: &DiscreteSs,
) -> Result<Option<Figure>> {
    if res.controllers.is_empty() {
        return Ok(None);
    }
    let omega = freq::grid(plant.ts(), 2000);
    let mut series = Vec::new();
    let mut marks = Vec::new();
    let mut rows: Vec<Vec<Option<f64>>> = omega.iter().map(|w| vec![Some(*w)]).collect();
    let mut header = vec!["omega".to_string()];
    for c in loops(res) {
        let (color, dash) = style_of(&c.id, res);
        let l: Vec<fbilc::c64> = omega.iter().map(|&w| c.loop_gain(plant, w)).collect();
        header.push(format!("re_{}", c.id.key()));
        header.push(format!("im_{}", c.id.key()));
        for (r, v) in rows.iter_mut().zip(&l) {
            r.push(Some(v.re));
            r.push(Some(v.im));
        }
        let label = if c.stable() {
            format!("{}: Ms = {}", c.label(), sig(c.margins.sensitivity_peak))
        } else {
            format!("{}: unstable loop", c.label())
        };
        series.push(
            Series::line(label, l.iter().map(|v| (v.re, v.im)).collect(), color).styled(dash),
        );
        let w = c.margins.sensitivity_peak_omega;
        if c.stable() && w > 0.0 {
            let v = c.loop_gain(plant, w);
            marks.push(Series::points("", vec![(v.re, v.im)], color).unlisted());
        }
    }
    let href: Vec<&str> = header.iter().map(String::as_str).collect();
    write_csv(&dir.join("nyquist.csv"), &href, rows.into_iter())?;
    if let Some(rec) = res.recommended.as_ref().filter(|r| r.analysis.stable()) {
        let r = 1.0 / rec.analysis.margins.sensitivity_peak;
        series.push(
            Series::line(
                format!(
                    "|1 + L| = 1/Ms of {} (Ms = {})",
                    rec.id.label(),
                    sig(1.0 / r)
                ),
                arc((-1.0, 0.0), r, 0.0, std::f64::consts::TAU, 360),
                plotters::style::colors::BLACK,
            )
            .styled(Dash::Dashed),
        );
    }
    series.extend(marks);
    series.push(Series::points("−1", vec![(-1.0, 0.0)], plotters::style::colors::BLACK).crosses());
    let mut panel = Panel {
        title: "Nyquist plot of L = H C near −1 (dots: each loop's point closest to −1)".into(),
        x_label: "Re L".into(),
        y_label: "Im L".into(),
        series,
        x_range: Some((-3.0, 1.0)),
        y_range: Some((-2.0, 2.0)),
        break_outside: true,
        equal_aspect: true,
        ..Default::default()
    };
    crate::figures::make_distinct(&mut panel);
    let svg = plot::render(&[panel], 1, (1100, 760))?;
    write_svg(dir, "nyquist.svg", &svg)?;
    Ok(Some(Figure {
        id: "nyquist".into(),
        caption: "Nyquist plot of every loop L = H C on the actual plant for 0 < ω < π/Ts, in the window \
                  [−3, 1] × [−2, 2] around −1 (widened to equal scales). The distance from −1 to the curve is 1/Ms (the dots mark where it \
                  is reached); the dashed circle is that distance for the recommended controller, so a curve \
                  entering it is less robust."
            .into(),
        svg,
        files: vec!["nyquist.csv".into(), "nyquist.svg".into()],
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phases_start_within_one_turn_below_zero() {
        assert_eq!(shift_phase(&[90.0, 0.0]), vec![-270.0, -360.0]);
        assert_eq!(shift_phase(&[-180.0, -200.0]), vec![-180.0, -200.0]);
        assert_eq!(shift_phase(&[-400.0]), vec![-40.0]);
        assert_eq!(shift_phase(&[0.0]), vec![0.0]);
    }

    #[test]
    fn log_interpolation_hits_the_grid_and_between() {
        let w = [1.0, 10.0, 100.0];
        let y = [0.0, 1.0, 2.0];
        assert_eq!(interp_log(&w, &y, 10.0), 1.0);
        assert!((interp_log(&w, &y, 10f64.sqrt()) - 0.5).abs() < 1e-12);
    }
}
