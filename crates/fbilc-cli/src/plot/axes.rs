//! Axes of a panel: the data range, tick labels and the legend's width.

use super::Panel;

/// The axes: every point of every series that did not diverge (a diverged
/// one is drawn up to the edge, never allowed to set the range), 5 % margin
/// (a factor 1.5 on a log axis, widened by [`log_span`] until it holds two
/// labelled ticks); a heat map's cells.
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
    if panel.log_x {
        (x0, x1) = log_span(x0, x1);
    }
    if let Some(xr) = panel.x_range {
        x0 = xr.0;
        x1 = xr.1;
    }
    if let Some(r) = panel.y_range {
        return ((x0, x1), r);
    }
    if panel.log_y {
        return ((x0, x1), log_span(y0 / 1.5, y1 * 1.5));
    }
    let pad = ((y1 - y0) * 0.05).max(1e-9 * y0.abs().max(y1.abs()).max(1.0));
    ((x0, x1), (y0 - pad, y1 + pad))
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
pub(super) fn integer_x(panel: &Panel) -> bool {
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
pub(super) fn x_axis(panel: &Panel, x0: f64, x1: f64) -> (usize, impl Fn(&f64) -> String) {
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
pub(super) type Fmt = Box<dyn Fn(&f64) -> String>;

/// The decades `10ⁿ` inside `[lo, hi]`.
fn decades_in(lo: f64, hi: f64) -> i64 {
    let (a, b) = (lo.log10() - 1e-9, hi.log10() + 1e-9);
    (b.floor() - a.ceil() + 1.0).max(0.0) as i64
}

/// A log axis's range, widened so plotters' ticks (the decades inside the
/// range and, when it holds one decade `D`, the multiples `2D, 3D, ..`)
/// give at least two labels: a range without a decade reaches down to the
/// decade below it, one with a single decade `D` up to at least `2D`.
/// (plotters puts no tick below the range's first decade, so a range such
/// as 0.11..0.19 would otherwise carry none.)
pub fn log_span(lo: f64, hi: f64) -> (f64, f64) {
    let (mut lo, mut hi) = (lo, hi.max(lo * 1.0001));
    if decades_in(lo, hi) == 0 {
        // Just below the decade, so its tick is inside however log10 rounds.
        lo = 10f64.powf(lo.log10().floor()) * (1.0 - 1e-6);
    }
    if decades_in(lo, hi) == 1 {
        let d = 10f64.powf((lo.log10() - 1e-9).ceil());
        hi = hi.max(2.0 * d * (1.0 + 1e-6));
    }
    (lo, hi)
}

/// A log axis's labels: `10ⁿ` at the decades when the range holds two or
/// more, else every tick (`0.1, 0.2, .., 1` or `2×10⁻⁵`) — see [`log_span`].
pub(super) fn log_labels(lo: f64, hi: f64) -> Fmt {
    if decades_in(lo, hi) >= 2 {
        Box::new(|v: &f64| decade_label(*v))
    } else {
        Box::new(|v: &f64| minor_label(*v))
    }
}

/// A tick between decades, `m·10ⁿ` with one significant digit: plain
/// decimals from 10⁻³ to 10⁴ (`0.2`, `3000`), else `2×10⁻⁵`.
pub fn minor_label(v: f64) -> String {
    if !(v.is_finite() && v > 0.0) {
        return String::new();
    }
    let e = (v.log10() + 1e-9).floor();
    let m = (v / 10f64.powf(e)).round();
    if (1e-3..1e4).contains(&v) {
        let s = format!("{:.*}", (-e).max(0.0) as usize, m * 10f64.powf(e));
        return s;
    }
    if m == 1.0 || m == 10.0 {
        return decade_label(10f64.powf(e + if m == 10.0 { 1.0 } else { 0.0 }));
    }
    format!("{m}×{}", decade_label(10f64.powf(e)))
}

/// Margin, label areas and caption of a panel, pixels (see `draw_panel`).
pub(super) const MARGIN: u32 = 12;
pub(super) const X_LABELS: u32 = 40;
pub(super) const Y_LABELS: u32 = 70;
pub(super) const CAPTION: u32 = 30;

/// Widens one range about its centre so a unit has the same length in
/// pixels on both axes of a `w` x `h` plotting area.
pub(super) fn equalise(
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
