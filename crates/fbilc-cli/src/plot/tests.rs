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

/// The reduction keeps every pixel column's extremes of every series: a
/// one-sample peak survives, and each column's min and max are the kept
/// samples' min and max.
#[test]
fn the_envelope_keeps_every_columns_extremes() {
    let len = 1_000_000;
    let a = |i: usize| Some((i as f64 * 1e-3).sin() + if i == 123_457 { 5.0 } else { 0.0 });
    let b = |i: usize| {
        if i < 900_000 {
            Some((i as f64 * 7e-4).cos())
        } else {
            None
        }
    };
    let keep = envelope(len, COLUMNS, &[&a, &b]);
    assert!(keep.len() <= COLUMNS * 6, "{}", keep.len());
    assert!(keep.windows(2).all(|w| w[0] < w[1]));
    assert!(keep.contains(&123_457));
    for c in 0..COLUMNS {
        let (lo, hi) = (c * len / COLUMNS, (c + 1) * len / COLUMNS);
        for s in [&a as &dyn Fn(usize) -> Option<f64>, &b] {
            let all: Vec<f64> = (lo..hi).filter_map(s).collect();
            let kept: Vec<f64> = keep
                .iter()
                .filter(|&&i| (lo..hi).contains(&i))
                .filter_map(|&i| s(i))
                .collect();
            let ext = |v: &[f64]| {
                (
                    v.iter().copied().fold(f64::INFINITY, f64::min),
                    v.iter().copied().fold(f64::NEG_INFINITY, f64::max),
                )
            };
            assert_eq!(ext(&all), ext(&kept), "column {c}");
        }
    }
    assert_eq!(envelope(10, COLUMNS, &[&a]), (0..10).collect::<Vec<_>>());
}

/// The labels plotters draws on a log axis over `lo..hi` (its own tick
/// positions, our formatter), ten ticks asked for as in `draw_panel`.
fn log_axis_labels(lo: f64, hi: f64) -> Vec<String> {
    use plotters::coord::combinators::{IntoLogRange, LogCoord};
    use plotters::coord::ranged1d::Ranged;
    let coord: LogCoord<f64> = (lo..hi).log_scale().into();
    let fmt = axes::log_labels(lo, hi);
    coord
        .key_points(10usize)
        .iter()
        .map(fmt)
        .filter(|s| !s.is_empty())
        .collect()
}

#[test]
fn every_log_axis_carries_two_labelled_ticks() {
    // Data from 10⁻⁸ to 10⁶, spans from 1 % to ten decades, at awkward
    // offsets (a range inside one decade, one just across a decade, ...).
    let mut checked = 0;
    for e in -80..60 {
        let lo = 10f64.powf(e as f64 / 10.0) * 1.1;
        for span in [1.01, 1.3, 1.7, 2.5, 4.0, 9.0, 11.0, 30.0, 150.0, 1e4, 1e10] {
            let (a, b) = axes::log_span(lo / 1.5, lo * span * 1.5);
            assert!(a <= lo / 1.5 && b >= lo * span * 1.5, "{lo} x {span}");
            let labels = log_axis_labels(a, b);
            let distinct: std::collections::BTreeSet<_> = labels.iter().collect();
            assert!(distinct.len() >= 2, "{lo}..{}: {labels:?}", lo * span);
            checked += 1;
        }
    }
    assert_eq!(checked, 140 * 11);
    // The case of the report: RMSE between 0.09 and 0.23 reads 10⁻², 10⁻¹, 1
    // or the tenths; never only `10⁻¹`.
    let (a, b) = axes::log_span(0.06, 0.35);
    assert_eq!(log_axis_labels(a, b), ["0.1", "0.2", "0.3"]);
    let (a, b) = axes::log_span(0.11 / 1.5, 0.12 * 1.5);
    assert_eq!(log_axis_labels(a, b), ["0.1", "0.2"]);
}

#[test]
fn minor_labels() {
    assert_eq!(axes::minor_label(0.2), "0.2");
    assert_eq!(axes::minor_label(3000.0), "3000");
    assert_eq!(axes::minor_label(2e-5), "2×10⁻⁵");
    assert_eq!(axes::minor_label(1e-5), "10⁻⁵");
    assert_eq!(axes::minor_label(7e6), "7×10⁶");
    assert_eq!(axes::minor_label(1.0), "1");
}
