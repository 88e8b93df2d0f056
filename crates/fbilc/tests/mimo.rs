//! The MIMO state space (issue 28, first part) against scipy
//! (`tools/mimo_reference.py`): the ZOH of two coupled plants (two carts, 2 x 2;
//! three carts, 3 x 3) and their Markov blocks to 1e-12; the lifted
//! block-Toeplitz model (time-major) equals the simulation to 1e-12; dense
//! MIMO NOILC under a decentralised PID and Algorithm 2 per axis equal a
//! plain numpy implementation; bad shapes are named.

use fbilc::ilc::mimo::{BlockWeight, MimoWeights};
use fbilc::plant::mimo::MimoSs;

/// The vector `name` of a reference file (`name v0 v1 ...` per line).
fn vector(text: &str, name: &str) -> Vec<f64> {
    let line = text
        .lines()
        .find(|l| l.split_whitespace().next() == Some(name))
        .unwrap_or_else(|| panic!("no reference {name}"));
    line.split_whitespace()
        .skip(1)
        .map(|v| v.parse().unwrap())
        .collect()
}

/// `y_d(0..N)` of two axes: S-curves to 0.5 and -0.3.
fn opposite_moves(n: usize) -> Vec<Vec<f64>> {
    (0..=n)
        .map(|t| {
            let x = t as f64 / n as f64;
            let s = x * x * (3.0 - 2.0 * x);
            vec![0.5 * s, -0.3 * s]
        })
        .collect()
}

fn reference(name: &str) -> Vec<f64> {
    vector(include_str!("data/mimo_reference.txt"), name)
}

fn rows(v: &[f64], cols: usize) -> Vec<Vec<f64>> {
    v.chunks(cols).map(<[f64]>::to_vec).collect()
}

/// The continuous plant `name` with `k` carts.
fn plant(name: &str, k: usize) -> MimoSs {
    let n = 2 * k;
    let a = rows(&reference(&format!("{name}_a")), n);
    let b = rows(&reference(&format!("{name}_b")), k);
    let c: Vec<Vec<f64>> = (0..k)
        .map(|i| (0..n).map(|j| if j == 2 * i { 1.0 } else { 0.0 }).collect())
        .collect();
    MimoSs::new(&a, &b, &c, &vec![vec![0.0; k]; k], None).unwrap()
}

fn close(ours: impl Iterator<Item = f64>, theirs: &[f64], tol: f64, what: &str) {
    let ours: Vec<f64> = ours.collect();
    assert_eq!(ours.len(), theirs.len(), "{what}");
    let scale = theirs.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    for (k, (a, b)) in ours.iter().zip(theirs).enumerate() {
        assert!((a - b).abs() <= tol * scale, "{what}[{k}]: {a} vs {b}");
    }
}

fn row_major(m: &faer::Mat<f64>) -> impl Iterator<Item = f64> + '_ {
    (0..m.nrows()).flat_map(move |i| (0..m.ncols()).map(move |j| m[(i, j)]))
}

#[test]
fn zoh_and_markov_blocks_match_scipy() {
    for (name, k) in [("two_carts", 2), ("three_carts", 3)] {
        let d = plant(name, k).c2d_zoh(0.05).unwrap();
        assert_eq!((d.order(), d.inputs(), d.outputs()), (2 * k, k, k));
        close(
            row_major(d.a()),
            &reference(&format!("{name}_ad")),
            1e-12,
            name,
        );
        close(
            row_major(d.b()),
            &reference(&format!("{name}_bd")),
            1e-12,
            name,
        );
        let h = d.markov(6).unwrap();
        for (i, hi) in h.iter().enumerate().skip(1) {
            close(
                row_major(hi),
                &reference(&format!("{name}_h{i}")),
                1e-12,
                name,
            );
        }
    }
}

#[test]
fn the_lifted_model_is_the_simulation() {
    for (name, k) in [("two_carts", 2), ("three_carts", 3)] {
        let d = plant(name, k).c2d_zoh(0.05).unwrap();
        let n = 60;
        let u: Vec<Vec<f64>> = (0..n)
            .map(|t| {
                (0..k)
                    .map(|i| ((t * (i + 2)) as f64 * 0.13).sin())
                    .collect()
            })
            .collect();
        let y = d.simulate(&u).unwrap();
        let g = d.lifted(n, usize::MAX).unwrap();
        assert_eq!((g.nrows(), g.ncols()), (k * n, k * n));
        let uv: Vec<f64> = u.iter().flatten().copied().collect();
        let gy: Vec<f64> = (0..g.nrows())
            .map(|r| (0..g.ncols()).map(|c| g[(r, c)] * uv[c]).sum())
            .collect();
        // Time-major y(1..N) from u(0..N-1): the simulation one sample longer
        // (its last input does not reach y(N), D being zero).
        let mut u_next = u.clone();
        u_next.push(vec![0.0; k]);
        let want: Vec<f64> = d.simulate(&u_next).unwrap()[1..]
            .iter()
            .flatten()
            .copied()
            .collect();
        close(gy.into_iter(), &want, 1e-12, name);
        assert_eq!(y.len(), n);
    }
}

#[test]
fn bad_shapes_and_uses_are_named() {
    let a = vec![vec![0.0, 1.0], vec![-1.0, -0.5]];
    let b = vec![vec![0.0, 0.0], vec![1.0, 1.0]];
    let c = vec![vec![1.0, 0.0]];
    let e = MimoSs::new(&a, &b, &c, &[vec![0.0]], None).unwrap_err();
    assert_eq!(
        e.to_string(),
        "invalid D: must be 1 x 2, got 1 rows of lengths [1]"
    );
    let e = MimoSs::new(&a, &[vec![0.0], vec![1.0, 2.0]], &c, &[vec![0.0]], None).unwrap_err();
    assert!(e.to_string().starts_with("invalid B: must be 2 x 1"), "{e}");
    let s = MimoSs::new(&a, &b, &c, &[vec![0.0, 0.0]], None).unwrap();
    assert!(s
        .markov(3)
        .unwrap_err()
        .to_string()
        .contains("needs a discrete system"));
    let d = s.c2d_zoh(0.1).unwrap();
    assert!(d
        .c2d_zoh(0.1)
        .unwrap_err()
        .to_string()
        .contains("already discrete"));
    assert!(d
        .lifted(1000, 1000)
        .unwrap_err()
        .to_string()
        .contains("over the 1000 entries"));
    let e = d.simulate(&[vec![1.0]]).unwrap_err();
    assert!(e.to_string().contains("expected 2"), "{e}");
}

/// Dense MIMO NOILC (3.5) under a decentralised PID (2.5) per axis equals a
/// plain numpy block-lifted NOILC (`tools/mimo_reference.py`: its own
/// sample-by-sample PID loop, its lifted model built from impulses) on both
/// coupled plants: a column of the lifted model to 1e-12 and the RMSE of
/// every trial to 1e-9.
#[test]
fn mimo_noilc_matches_numpy_on_two_coupled_plants() {
    use fbilc::ilc::mimo::riccati::MimoRiccati;
    use fbilc::ilc::mimo::{run_mimo_noilc, DecentralisedLoop, MimoLearner, MimoNoilc};
    use fbilc::plant::PidGains;
    let cases = [
        (
            "two_carts",
            2,
            vec![(20.0, 5.0, 2.0), (10.0, 2.0, 1.0)],
            (vec![1.0, 2.0], vec![1e-3, 2e-3], vec![0.0, 1e-4]),
        ),
        (
            "three_carts",
            3,
            vec![(20.0, 5.0, 2.0), (10.0, 2.0, 1.0), (15.0, 3.0, 1.5)],
            (
                vec![1.0, 2.0, 0.5],
                vec![1e-3, 2e-3, 1e-3],
                vec![0.0, 1e-4, 0.0],
            ),
        ),
    ];
    let n = 100;
    for (name, k, pids, (q, r, s)) in cases {
        let d = plant(name, k).c2d_zoh(0.05).unwrap();
        let gains: Vec<PidGains> = pids
            .iter()
            .map(|&(a, b, c)| PidGains::new(a, b, c))
            .collect();
        let lp = DecentralisedLoop::new(&d, &gains).unwrap();
        assert!(lp.max_pole_radius().unwrap() < 1.0, "{name}");
        let g = lp.lifted(n, usize::MAX).unwrap();
        close(
            (0..g.nrows()).map(|i| g[(i, 7)]),
            &reference(&format!("{name}_g_col7")),
            1e-12,
            name,
        );
        let y_d: Vec<Vec<f64>> = (0..=n)
            .map(|t| {
                let x = t as f64 / n as f64;
                let s = x * x * (3.0 - 2.0 * x);
                (0..k).map(|i| (0.5 + 0.3 * i as f64) * s).collect()
            })
            .collect();
        let per_axis = MimoWeights::per_axis(&q, &r, &s);
        let learner = MimoNoilc::new(g.clone(), k, &per_axis).unwrap();
        let rmse = run_mimo_noilc(&lp, &learner, &y_d, 5).unwrap();
        close(
            rmse.into_iter(),
            &reference(&format!("{name}_noilc_rmse")),
            1e-9,
            name,
        );
        // The Riccati backend: the same trials, and the same update.
        let ric = MimoRiccati::new(&lp, n, &per_axis).unwrap();
        let rmse = run_mimo_noilc(&lp, &ric, &y_d, 5).unwrap();
        close(
            rmse.into_iter(),
            &reference(&format!("{name}_noilc_rmse")),
            1e-9,
            &format!("{name} riccati"),
        );
        let u0: Vec<f64> = (0..k * n).map(|i| (i as f64 * 0.37).cos()).collect();
        let e0: Vec<f64> = (0..k * n).map(|i| (i as f64 * 0.11).sin()).collect();
        let dense_step = learner.update(&u0, &e0).unwrap();
        close(
            ric.update(&u0, &e0).unwrap().into_iter(),
            &dense_step,
            1e-9,
            &format!("{name} riccati update"),
        );
        // Algorithm 2 per axis on the last trial equals numpy's lstsq per axis.
        let mut u = vec![0.0; k * n];
        let mut last = None;
        for trial in 0..=5 {
            let rows: Vec<Vec<f64>> = u.chunks(k).map(<[f64]>::to_vec).collect();
            let rec = lp.simulate(&y_d, &rows).unwrap();
            if trial < 5 {
                let window: Vec<f64> = rec.e[1..].iter().flatten().copied().collect();
                u = learner.update(&u, &window).unwrap();
            }
            last = Some(rec);
        }
        let fit = fbilc::fit::decentralised::fit_decentralised(&d, &last.unwrap()).unwrap();
        for (i, axis) in fit.axes.iter().enumerate() {
            close(
                axis.gains.to_array().into_iter(),
                &reference(&format!("{name}_fit_axis{i}")),
                1e-9,
                &format!("{name} axis {i}"),
            );
        }
        assert!(fit.max_pole_radius.is_finite());
        // Per-sample coupled weights (Q_t zero over a settling window): both
        // backends equal numpy's block-diagonal lifted NOILC, and each other.
        let tv = tv_weights(name, k, n);
        let dense = MimoNoilc::new(g, k, &tv).unwrap();
        let ric = MimoRiccati::new(&lp, n, &tv).unwrap();
        for (what, l) in [
            ("dense", &dense as &dyn MimoLearner),
            ("riccati", &ric as &dyn MimoLearner),
        ] {
            close(
                run_mimo_noilc(&lp, l, &y_d, 5).unwrap().into_iter(),
                &reference(&format!("{name}_noilc_rmse_tv")),
                1e-9,
                &format!("{name} per-sample weights, {what}"),
            );
        }
        let step = dense.update(&u0, &e0).unwrap();
        close(
            ric.update(&u0, &e0).unwrap().into_iter(),
            &step,
            1e-9,
            &format!("{name} per-sample riccati update"),
        );
    }
}

/// The per-sample weights of `tools/mimo_reference.py` (`tv_weights`).
fn tv_weights(name: &str, k: usize, n: usize) -> MimoWeights {
    let blocks = |tag: &str| {
        let flat = reference(&format!("{name}_tv_{tag}"));
        assert_eq!(flat.len(), n * k * k);
        let per: Vec<Vec<Vec<f64>>> = flat.chunks(k * k).map(|b| rows(b, k)).collect();
        BlockWeight::per_sample("tv", &per).unwrap()
    };
    MimoWeights {
        q: blocks("q"),
        r: blocks("r"),
        s: blocks("s"),
    }
}

#[test]
fn mimo_loops_and_weights_refuse_what_they_cannot_be() {
    use fbilc::ilc::mimo::riccati::MimoRiccati;
    use fbilc::ilc::mimo::{DecentralisedLoop, MimoNoilc};
    use fbilc::plant::PidGains;
    let d = plant("two_carts", 2).c2d_zoh(0.05).unwrap();
    let e = DecentralisedLoop::new(&d, &[PidGains::new(1.0, 0.0, 0.0)]).unwrap_err();
    assert!(e.to_string().contains("one PID per axis"), "{e}");
    let e = DecentralisedLoop::new(&plant("two_carts", 2), &[PidGains::new(1.0, 0.0, 0.0); 2])
        .unwrap_err();
    assert!(e.to_string().contains("must be discrete"), "{e}");
    let lp = DecentralisedLoop::new(&d, &[PidGains::new(20.0, 5.0, 2.0); 2]).unwrap();
    let g = lp.lifted(10, usize::MAX).unwrap();
    let axes = MimoWeights::per_axis;
    let e = MimoNoilc::new(g.clone(), 2, &axes(&[1.0], &[1.0, 1.0], &[0.0, 0.0])).unwrap_err();
    assert!(e.to_string().contains("one weight per output"), "{e}");
    let e =
        MimoNoilc::new(g.clone(), 2, &axes(&[1.0, 1.0], &[1.0, -1.0], &[0.0, 0.0])).unwrap_err();
    assert!(e.to_string().contains("r[1] = -1 is negative"), "{e}");
    let e = MimoRiccati::new(&lp, 10, &axes(&[1.0, 1.0], &[1.0, 0.0], &[0.0, 0.0])).unwrap_err();
    assert_eq!(
        e.to_string(),
        "weight R + S is not positive on every input for the Riccati backend: r[1] + s[1] = 0"
    );
    // Matrices: symmetric, positive semidefinite, one per lifted sample.
    let with_q = |q: BlockWeight| MimoWeights {
        q,
        ..axes(&[1.0, 1.0], &[1.0, 1.0], &[0.0, 0.0])
    };
    let skew = BlockWeight::matrix("Q", &[vec![1.0, 0.2], vec![0.3, 1.0]]).unwrap();
    let e = MimoNoilc::new(g.clone(), 2, &with_q(skew)).unwrap_err();
    assert_eq!(
        e.to_string(),
        "weight Q is not symmetric: entry (1, 0) = 0.3 but (0, 1) = 0.2"
    );
    let indefinite = vec![vec![1.0, 2.0], vec![2.0, 1.0]];
    let mut blocks = vec![vec![vec![1.0, 0.0], vec![0.0, 1.0]]; 10];
    blocks[4] = indefinite.clone();
    let e = MimoRiccati::new(
        &lp,
        10,
        &with_q(BlockWeight::per_sample("Q", &blocks).unwrap()),
    )
    .unwrap_err();
    assert_eq!(
        e.to_string(),
        "weight Q is not positive semidefinite: sample 4: its smallest eigenvalue is -1e0"
    );
    let e = MimoNoilc::new(
        g,
        2,
        &with_q(BlockWeight::per_sample("Q", &blocks[..9]).unwrap()),
    )
    .unwrap_err();
    assert_eq!(
        e.to_string(),
        "weight Q is not one matrix per lifted sample (N): N = 10, 9 were given"
    );
    let e = BlockWeight::per_sample("Q", &[vec![vec![1.0]], vec![vec![1.0, 0.0]]]).unwrap_err();
    assert_eq!(
        e.to_string(),
        "weight Q is not a square matrix: the matrix of sample 1: row 0 has 2 entries, expected 1"
    );
    // A coupled R + S that is singular on one sample.
    let mut r = vec![vec![vec![1.0, 0.5], vec![0.5, 1.0]]; 10];
    r[7] = vec![vec![1.0, 1.0], vec![1.0, 1.0]];
    let w = MimoWeights {
        r: BlockWeight::per_sample("R", &r).unwrap(),
        ..axes(&[1.0, 1.0], &[1.0, 1.0], &[0.0, 0.0])
    };
    let e = MimoRiccati::new(&lp, 10, &w).unwrap_err();
    assert_eq!(
        e.to_string(),
        "weight R + S is not positive definite for the Riccati backend: sample 7: R_t + S_t is \
         singular or indefinite"
    );
}

fn analysis_reference(name: &str) -> Vec<f64> {
    vector(include_str!("data/mimo_analysis_reference.txt"), name)
}

/// Poles, loop-at-a-time gains, margins and disk margins and singular
/// values of the decentralised loops against python-control
/// (`tools/mimo_analysis_reference.py`: its `feedback` closes the other
/// loops, its `stability_margins` and `disk_margins` give the margins).
#[test]
fn mimo_analysis_matches_python_control() {
    use fbilc::ilc::mimo::DecentralisedLoop;
    use fbilc::plant::PidGains;
    let cases = [
        ("two_carts", vec![(20.0, 5.0, 2.0), (10.0, 2.0, 1.0)]),
        (
            "three_carts",
            vec![(20.0, 5.0, 2.0), (10.0, 2.0, 1.0), (15.0, 3.0, 1.5)],
        ),
    ];
    for (name, pids) in cases {
        let k = pids.len();
        let d = plant(name, k).c2d_zoh(0.05).unwrap();
        let gains: Vec<PidGains> = pids
            .iter()
            .map(|&(a, b, c)| PidGains::new(a, b, c))
            .collect();
        let lp = DecentralisedLoop::new(&d, &gains).unwrap();
        let rho = lp.poles().unwrap()[0].norm();
        close(
            [rho].into_iter(),
            &analysis_reference(&format!("{name}_rho")),
            1e-9,
            name,
        );
        let margins = lp.axis_margins().unwrap();
        for (i, m) in margins.iter().enumerate() {
            let l: Vec<f64> = [0.5, 3.0, 20.0]
                .iter()
                .flat_map(|&w| {
                    let v = lp.loop_at_a_time(i, w).unwrap();
                    [v.re, v.im]
                })
                .collect();
            close(
                l.into_iter(),
                &analysis_reference(&format!("{name}_axis{i}_l")),
                1e-9,
                &format!("{name} L_{i}"),
            );
            let want = analysis_reference(&format!("{name}_axis{i}_margins"));
            // The disk margin and its phase on the same grid.
            assert!(
                (m.disk_alpha - want[2]).abs() < 1e-9,
                "{name} {i}: {m:?} vs {want:?}"
            );
            assert!((m.disk_phase_deg - want[3]).abs() < 1e-7, "{name} {i}");
            // Gain and phase margins against a 400001-point grid.
            let gm = m.margins.gain_margin.unwrap();
            let pm = m.margins.phase_margin_deg.unwrap();
            assert!(
                (gm - want[0]).abs() < 1e-8 * want[0],
                "{name} {i}: gm {gm} vs {}",
                want[0]
            );
            assert!(
                (pm - want[1]).abs() < 1e-6,
                "{name} {i}: pm {pm} vs {}",
                want[1]
            );
            assert!(m.disk_gain[0] < 1.0 && m.disk_gain[1] > 1.0 && m.disk_gain[1] < gm);
        }
        let sv = lp.singular_values(&[0.5, 3.0, 20.0]).unwrap();
        let ours: Vec<f64> = (0..3)
            .flat_map(|f| {
                [&sv.plant[f], &sv.sensitivity[f], &sv.complementary[f]]
                    .into_iter()
                    .flat_map(|v| v.iter().copied())
                    .collect::<Vec<_>>()
            })
            .collect();
        let want = analysis_reference(&format!("{name}_sv"));
        for (a, b) in ours.iter().zip(&want) {
            assert!(
                (a - b).abs() < 1e-9 * b.abs().max(1.0),
                "{name} sv {a} vs {b}"
            );
        }
        assert_eq!(ours.len(), want.len());
    }
}

/// A full (coupled) MIMO controller, `K = diag(PIDs) + [[0, -5], [2, 0]]`
/// on the two carts, against python-control (`tools/mimo_analysis_reference.py`):
/// the poles' radius, each input's loop-at-a-time `L_i` with the other
/// inputs closed at three frequencies (1e-9), its gain and phase margins
/// against a 400001-point grid and its disk margin.
#[test]
fn a_full_mimo_controller_matches_python_control() {
    use fbilc::ilc::mimo::controller::MimoController;
    use fbilc::ilc::mimo::DecentralisedLoop;
    let ts = 0.05;
    // The PID (2.5) as `((kp + ki Ts + kd / Ts) z^2 - (kp + 2 kd / Ts) z + kd / Ts) / (z^2 - z)`.
    let pid =
        |kp: f64, ki: f64, kd: f64| vec![kp + ki * ts + kd / ts, -(kp + 2.0 * kd / ts), kd / ts];
    let zden = vec![1.0, -1.0, 0.0];
    let num = vec![
        vec![pid(20.0, 5.0, 2.0), vec![-5.0]],
        vec![vec![2.0], pid(10.0, 2.0, 1.0)],
    ];
    let den = vec![vec![zden.clone(), vec![1.0]], vec![vec![1.0], zden]];
    let k = MimoSs::from_proper_tf_matrix(&num, &den, Some(ts)).unwrap();
    let d = plant("two_carts", 2).c2d_zoh(ts).unwrap();
    let lp = DecentralisedLoop::with_controller(&d, MimoController::Full(Box::new(k))).unwrap();
    close(
        [lp.poles().unwrap()[0].norm()].into_iter(),
        &analysis_reference("two_carts_full_rho"),
        1e-9,
        "full rho",
    );
    for (i, m) in lp.axis_margins().unwrap().iter().enumerate() {
        let l: Vec<f64> = [0.5, 3.0, 20.0]
            .iter()
            .flat_map(|&w| {
                let v = lp.loop_at_a_time(i, w).unwrap();
                [v.re, v.im]
            })
            .collect();
        close(
            l.into_iter(),
            &analysis_reference(&format!("two_carts_full_axis{i}_l")),
            1e-9,
            &format!("full L_{i}"),
        );
        let want = analysis_reference(&format!("two_carts_full_axis{i}_margins"));
        let (gm, pm) = (
            m.margins.gain_margin.unwrap(),
            m.margins.phase_margin_deg.unwrap(),
        );
        assert!(
            (gm - want[0]).abs() < 1e-8 * want[0],
            "{i}: gm {gm} vs {}",
            want[0]
        );
        assert!((pm - want[1]).abs() < 1e-6, "{i}: pm {pm} vs {}", want[1]);
        assert!(
            (m.disk_alpha - want[2]).abs() < 1e-9,
            "{i}: {m:?} vs {want:?}"
        );
    }
}

/// Tustin of a MIMO state space: a diagonal continuous controller
/// discretised as one MIMO system has each axis's response of the one-axis
/// Tustin controller ([`fbilc::plant::Controller`], checked against
/// python-control in `tests/controllers.rs`), and a step's feedthrough
/// `D + C B_d / 2`.
#[test]
fn mimo_tustin_is_the_one_axis_tustin_per_entry() {
    use fbilc::plant::{Controller, Discretisation, Domain};
    let ts = 0.02;
    let entries = [
        (vec![2.0, 10.0, 2.0], vec![0.02, 1.0, 0.0]),
        (vec![1.0, 3.0], vec![1.0, 4.0]),
    ];
    let num: Vec<Vec<Vec<f64>>> = vec![
        vec![entries[0].0.clone(), vec![0.0]],
        vec![vec![0.0], entries[1].0.clone()],
    ];
    let den: Vec<Vec<Vec<f64>>> = vec![
        vec![entries[0].1.clone(), vec![1.0]],
        vec![vec![1.0], entries[1].1.clone()],
    ];
    let k = MimoSs::from_proper_tf_matrix(&num, &den, None)
        .unwrap()
        .c2d_tustin(ts)
        .unwrap();
    for (i, (nu, de)) in entries.iter().enumerate() {
        let one =
            Controller::transfer_function(nu, de, Domain::Continuous(Discretisation::Tustin), ts)
                .unwrap();
        for w in [0.3, 5.0, 60.0] {
            let a = k.frequency_response(w).unwrap()[(i, i)];
            let b = one.response(w, ts);
            assert!(
                (a - b).norm() < 1e-9 * b.norm().max(1.0),
                "{i} at {w}: {a} vs {b}"
            );
        }
    }
    assert!(MimoSs::from_proper_tf_matrix(&num, &den, Some(ts))
        .unwrap()
        .c2d_tustin(ts)
        .unwrap_err()
        .to_string()
        .contains("already discrete"));
}

/// Constrained MIMO NOILC equals a dense reference QP in the feedforward
/// (Clarabel on the lifted `G` and the lifted map `G_u` from feedforward to
/// total input, both built from impulses: a different formulation from the
/// stage-wise one) to 1e-6, keeps the limits on the predicted trial, and is
/// the unconstrained update when the limits are loose. A drive with wide
/// limits is the linear loop.
#[test]
fn constrained_mimo_noilc_equals_a_dense_qp_and_keeps_the_limits() {
    use fbilc::ilc::mimo::constrained::{InputLimits, MimoConstrained};
    use fbilc::ilc::mimo::{DecentralisedLoop, MimoLearner};
    use fbilc::plant::PidGains;
    let d = plant("two_carts", 2).c2d_zoh(0.05).unwrap();
    let lp = DecentralisedLoop::new(
        &d,
        &[PidGains::new(20.0, 5.0, 2.0), PidGains::new(10.0, 2.0, 1.0)],
    )
    .unwrap();
    let n = 40;
    let y_d = opposite_moves(n);
    let per_axis = MimoWeights::per_axis(&[1.0, 2.0], &[1e-3, 2e-3], &[0.0, 1e-4]);
    let (free, free_rows, u_k, e) = constrained_against_a_dense_qp(&lp, &y_d, &per_axis, None);
    // Rate limits at half the free update's largest step, per input.
    constrained_against_a_dense_qp(&lp, &y_d, &per_axis, Some(0.5));
    // Per-sample coupled weights (Q_t zero over the first 10 samples).
    let tv = {
        let full = tv_weights("two_carts", 2, 100);
        let cut = |w: &BlockWeight| {
            let blocks: Vec<Vec<Vec<f64>>> = (0..n).map(|t| rows(w.block(t), 2)).collect();
            BlockWeight::per_sample("tv", &blocks).unwrap()
        };
        MimoWeights {
            q: cut(&full.q),
            r: cut(&full.r),
            s: cut(&full.s),
        }
    };
    constrained_against_a_dense_qp(&lp, &y_d, &tv, None);
    // Loose limits: the unconstrained update itself.
    let loose = InputLimits::boxed(vec![-1e6; 2], vec![1e6; 2]);
    let l2 = MimoConstrained::new(&lp, &y_d, &per_axis, loose.clone()).unwrap();
    assert_eq!(l2.update(&u_k, &e).unwrap(), free);
    // A drive with wide limits is the linear loop.
    let lim = lp.simulate_limited(&y_d, &free_rows, &loose).unwrap();
    let lin_rec = lp.simulate(&y_d, &free_rows).unwrap();
    close(
        lim.y.iter().flatten().copied(),
        &lin_rec.y.iter().flatten().copied().collect::<Vec<_>>(),
        1e-12,
        "limited",
    );
    // A drive with a box and rate limits equals the loop written out here:
    // the PIDs (2.5) on the error, then u_a(t) = clamp(u(t), max(u_min,
    // u_a(t-1) - rate Ts), min(u_max, u_a(t-1) + rate Ts)), u_a(-1) = 0.
    let ts = 0.05;
    // The box at 80 % of the linear trial's peak input, the rate at half
    // its largest step.
    let lin_u = &lin_rec.u;
    let peak = |i: usize| lin_u.iter().map(|v| v[i].abs()).fold(0.0, f64::max);
    let jump = |i: usize| {
        (1..lin_u.len())
            .map(|t| (lin_u[t][i] - lin_u[t - 1][i]).abs())
            .fold(lin_u[0][i].abs(), f64::max)
    };
    let limited = InputLimits {
        u_min: vec![-0.8 * peak(0), -0.8 * peak(1)],
        u_max: vec![0.8 * peak(0), 0.8 * peak(1)],
        rate_max: Some(vec![0.5 * jump(0) / ts, 0.5 * jump(1) / ts]),
    };
    let ours = lp.simulate_limited(&y_d, &free_rows, &limited).unwrap();
    let (a, b, c) = (d.a(), d.b(), d.c());
    let pids = [(20.0, 5.0, 2.0), (10.0, 2.0, 1.0)];
    let (mut x, mut sum, mut prev_e, mut prev_u) = ([0.0; 4], [0.0; 2], [0.0; 2], [0.0; 2]);
    let mut limited_samples = 0;
    for (t, r) in y_d.iter().enumerate() {
        let y: Vec<f64> = (0..2)
            .map(|o| (0..4).map(|j| c[(o, j)] * x[j]).sum())
            .collect();
        let mut u = [0.0; 2];
        for i in 0..2 {
            let e = r[i] - y[i];
            sum[i] += e;
            let (kp, ki, kd) = pids[i];
            let cmd =
                free_rows[t.min(n - 1)][i] + kp * e + ki * ts * sum[i] + kd * (e - prev_e[i]) / ts;
            let step = limited.rate_max.as_ref().unwrap()[i] * ts;
            let lo = limited.u_min[i].max(prev_u[i] - step);
            let hi = limited.u_max[i].min(prev_u[i] + step);
            u[i] = cmd.clamp(lo, hi);
            limited_samples += usize::from(u[i] != cmd);
            prev_e[i] = e;
        }
        assert!(
            (ours.u[t][0] - u[0]).abs() < 1e-9 && (ours.u[t][1] - u[1]).abs() < 1e-9,
            "t = {t}"
        );
        prev_u = u;
        x = std::array::from_fn(|i| {
            (0..4).map(|j| a[(i, j)] * x[j]).sum::<f64>()
                + (0..2).map(|j| b[(i, j)] * u[j]).sum::<f64>()
        });
    }
    assert!(limited_samples > 5, "{limited_samples}");
    // A rate that cannot leave rest for the box, and a negative one.
    let from_rest = InputLimits {
        u_min: vec![1.0, -1.0],
        u_max: vec![2.0, 1.0],
        rate_max: Some(vec![10.0, 10.0]),
    };
    let e = from_rest.check_start(2, ts).unwrap_err();
    assert_eq!(
        e.to_string(),
        "invalid limits: input 0: invalid rate_max: from rest (u = 0) one sample moves the input \
         by at most rate_max * Ts = 0.5, which does not reach the box [1, 2]"
    );
    let e = InputLimits {
        rate_max: Some(vec![1.0, -1.0]),
        ..limited.clone()
    }
    .check(2)
    .unwrap_err();
    assert_eq!(
        e.to_string(),
        "invalid limits: input 1: invalid rate_max: -1 must be a positive finite number (per second)"
    );
    let e = InputLimits::boxed(vec![1.0, 0.0], vec![0.5, 1.0])
        .check(2)
        .unwrap_err();
    assert_eq!(
        e.to_string(),
        "invalid limits: input 0: u_min = 1 must be below u_max = 0.5"
    );
}

/// One constrained update against the dense reference QP (the test above):
/// the unconstrained update, the limits at 70 % of its predicted peaks, and
/// the update that keeps them, with the predicted trial checked.
fn constrained_against_a_dense_qp(
    lp: &fbilc::ilc::mimo::DecentralisedLoop,
    y_d: &[Vec<f64>],
    weights: &MimoWeights,
    rate_fraction: Option<f64>,
) -> (Vec<f64>, Vec<Vec<f64>>, Vec<f64>, Vec<f64>) {
    use clarabel::algebra::CscMatrix;
    use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT};
    use fbilc::ilc::mimo::constrained::{InputLimits, MimoConstrained};
    use fbilc::ilc::mimo::riccati::MimoRiccati;
    use fbilc::ilc::mimo::MimoLearner;
    let (n, m) = (y_d.len() - 1, lp.axes());
    let zero = vec![vec![0.0; m]; n];
    let rec = lp.simulate(y_d, &zero).unwrap();
    let e: Vec<f64> = rec.e[1..].iter().flatten().copied().collect();
    let u_k = vec![0.0; m * n];
    // The unconstrained update's predicted peak input per axis.
    let free = MimoRiccati::new(lp, n, weights)
        .unwrap()
        .update(&u_k, &e)
        .unwrap();
    let rows: Vec<Vec<f64>> = free.chunks(m).map(<[f64]>::to_vec).collect();
    let u_free = lp.simulate(y_d, &rows).unwrap().u;
    let peak: Vec<f64> = (0..m)
        .map(|i| u_free[..n].iter().map(|v| v[i].abs()).fold(0.0, f64::max))
        .collect();
    // With a rate limit: a fraction of the free update's largest step.
    let ts = lp.plant().ts().unwrap();
    let steps: Vec<f64> = (0..m)
        .map(|i| {
            (0..n)
                .map(|t| (u_free[t][i] - if t > 0 { u_free[t - 1][i] } else { 0.0 }).abs())
                .fold(0.0, f64::max)
        })
        .collect();
    let limits = InputLimits {
        u_min: peak.iter().map(|p| -0.7 * p).collect(),
        u_max: peak.iter().map(|p| 0.7 * p).collect(),
        rate_max: rate_fraction.map(|f| steps.iter().map(|s| f * s / ts).collect()),
    };
    let step = |i: usize| limits.axis(i).max_step(ts);
    let learner = MimoConstrained::new(lp, y_d, weights, limits.clone()).unwrap();
    let ours = learner.update(&u_k, &e).unwrap();
    // The dense reference: G, G_u and d_u from impulses.
    let g = lp.lifted(n, usize::MAX).unwrap();
    let dim = m * n;
    let flat = |t: &fbilc::ilc::mimo::MimoTrial| -> Vec<f64> {
        t.u[..n].iter().flatten().copied().collect()
    };
    let d_u = flat(&rec);
    let zero_ref = vec![vec![0.0; m]; n + 1];
    let gu: Vec<Vec<f64>> = (0..m * n)
        .map(|c| {
            let mut u = vec![vec![0.0; m]; n];
            u[c / m][c % m] = 1.0;
            flat(&lp.simulate(&zero_ref, &u).unwrap())
        })
        .collect(); // gu[c][row]
                    // The lifted block-diagonal weights, entry by entry.
    let lifted = |w: &BlockWeight, i: usize, j: usize| {
        let c = w.channels();
        if i / c == j / c {
            w.block(i / c)[(i % c) * c + j % c]
        } else {
            0.0
        }
    };
    let qg: Vec<f64> = (0..dim * dim)
        .map(|k| lifted(&weights.q, k / dim, k % dim))
        .collect();
    // Q G, column by column.
    let qgm = faer::Mat::from_fn(dim, dim, |i, j| {
        (0..dim).map(|k| qg[i * dim + k] * g[(k, j)]).sum::<f64>()
    });
    let mut pt = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..dim {
        for j in i..dim {
            let mut v: f64 = (0..dim).map(|k| g[(k, i)] * qgm[(k, j)]).sum();
            v += lifted(&weights.r, i, j) + lifted(&weights.s, i, j);
            if v != 0.0 {
                pt.0.push(i);
                pt.1.push(j);
                pt.2.push(v);
            }
        }
    }
    let lin: Vec<f64> = (0..dim)
        .map(|i| {
            -(0..dim)
                .map(|k| qgm[(k, i)] * e[k] + lifted(&weights.r, i, k) * u_k[k])
                .sum::<f64>()
        })
        .collect();
    let mut at = (Vec::new(), Vec::new(), Vec::new());
    let mut b = Vec::new();
    for row in 0..dim {
        for (c, col) in gu.iter().enumerate() {
            if col[row] != 0.0 {
                at.0.push(2 * row);
                at.1.push(c);
                at.2.push(col[row]);
                at.0.push(2 * row + 1);
                at.1.push(c);
                at.2.push(-col[row]);
            }
        }
        b.push(limits.u_max[row % m] - d_u[row]);
        b.push(-(limits.u_min[row % m] - d_u[row]));
    }
    // |u(t) - u(t-1)| <= rate_max Ts on the total input, u(-1) = 0.
    let mut rows_a = 2 * dim;
    if rate_fraction.is_some() {
        for row in 0..dim {
            let back = |col: &Vec<f64>| if row >= m { col[row - m] } else { 0.0 };
            for (c, col) in gu.iter().enumerate() {
                let v = col[row] - back(col);
                if v != 0.0 {
                    at.0.push(rows_a);
                    at.1.push(c);
                    at.2.push(v);
                    at.0.push(rows_a + 1);
                    at.1.push(c);
                    at.2.push(-v);
                }
            }
            let dd = d_u[row] - back(&d_u);
            b.push(step(row % m) - dd);
            b.push(step(row % m) + dd);
            rows_a += 2;
        }
    }
    let p = CscMatrix::new_from_triplets(dim, dim, pt.0, pt.1, pt.2);
    let a = CscMatrix::new_from_triplets(rows_a, dim, at.0, at.1, at.2);
    let settings = DefaultSettings {
        verbose: false,
        tol_gap_abs: 1e-12,
        tol_gap_rel: 1e-12,
        tol_feas: 1e-12,
        ..DefaultSettings::default()
    };
    let mut solver =
        DefaultSolver::new(&p, &lin, &a, &b, &[NonnegativeConeT(rows_a)], settings).unwrap();
    solver.solve();
    let want = solver.solution.x.clone();
    let scale = want.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    for (k, (a, b)) in ours.iter().zip(&want).enumerate() {
        assert!((a - b).abs() <= 1e-6 * scale, "u_ff[{k}]: {a} vs {b}");
    }
    // The predicted trial keeps the limits; some are active (the rate
    // limit's, when there is one).
    let (pred, _) = learner.predict(&ours);
    let moved = |k: usize| (pred[k] - if k >= m { pred[k - m] } else { 0.0 }).abs();
    let active = (0..pred.len())
        .filter(|&k| match rate_fraction {
            None => (pred[k].abs() - limits.u_max[k % m]).abs() < 1e-6 * limits.u_max[k % m],
            Some(_) => (moved(k) - step(k % m)).abs() < 1e-6 * step(k % m),
        })
        .count();
    assert!(active > 0);
    for (k, v) in pred.iter().enumerate() {
        assert!(
            *v <= limits.u_max[k % m] * (1.0 + 1e-8) && *v >= limits.u_min[k % m] * (1.0 + 1e-8)
        );
        assert!(
            moved(k) <= step(k % m) * (1.0 + 1e-8),
            "sample {k}: moves by {}",
            moved(k)
        );
    }
    (free, rows, u_k, e)
}

/// On a plant with three times the model's input gain, plain MIMO NOILC
/// (r small: almost the model's inverse) overshoots by a factor two every
/// trial and diverges; the safeguard returns to the best trial with the step
/// halved, where the learner contracts, and the error falls.
#[test]
fn the_safeguard_keeps_mimo_learning_from_getting_worse_on_a_wrong_plant() {
    use fbilc::experiment::mimo::{MimoBackend, MimoExperiment};
    use fbilc::fit::decentralised::AxisLimits;
    use fbilc::ilc::mimo::controller::MimoController;
    use fbilc::plant::PidGains;
    let model = plant("two_carts", 2);
    let scaled: Vec<Vec<f64>> = (0..4)
        .map(|i| (0..2).map(|j| 3.0 * model.b()[(i, j)]).collect())
        .collect();
    let rows = |m: &faer::Mat<f64>| -> Vec<Vec<f64>> {
        (0..m.nrows())
            .map(|i| (0..m.ncols()).map(|j| m[(i, j)]).collect())
            .collect()
    };
    let actual = MimoSs::new(
        &rows(model.a()),
        &scaled,
        &rows(model.c()),
        &[vec![0.0; 2], vec![0.0; 2]],
        None,
    )
    .unwrap();
    let n = 60;
    let reference = opposite_moves(n);
    let run = |safeguard: bool| {
        MimoExperiment {
            model: model.c2d_zoh(0.05).unwrap(),
            actual: Some(actual.c2d_zoh(0.05).unwrap()),
            controller: MimoController::pids(&[
                PidGains::new(2.0, 0.5, 0.2),
                PidGains::new(1.0, 0.2, 0.1),
            ]),
            reference: reference.clone(),
            trials: 10,
            backend: MimoBackend::Riccati,
            weights: MimoWeights::per_axis(&[1.0, 1.0], &[1e-8, 1e-8], &[0.0, 0.0]),
            fit_limits: AxisLimits::default(),
            tasks: Vec::new(),
            max_dense_entries: usize::MAX,
            limits: None,
            constrained: false,
            safeguard,
        }
        .run()
        .unwrap()
    };
    let plain = run(false);
    let r: Vec<f64> = plain.trials.iter().map(|t| t.rmse).collect();
    assert!(r[10] > 10.0 * r[0], "plain NOILC diverges here: {r:?}");
    let guarded = run(true);
    let g: Vec<f64> = guarded.trials.iter().map(|t| t.rmse).collect();
    let best = g.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(best < 0.1 * g[0], "{g:?}");
    assert!(!guarded.safeguard_notes.is_empty());
    assert!(
        guarded.safeguard_notes[0].contains("the step halved to 0.5"),
        "{:?}",
        guarded.safeguard_notes
    );
    // After the first return no trial is ever far above the best so far.
    assert_eq!(
        guarded.best_trial,
        Some(
            g.iter()
                .enumerate()
                .fold(0, |b, (k, v)| if *v < g[b] { k } else { b })
        )
    );
}

/// The safeguard's noise term (`fbilc::ilc::mimo::safeguard`): the noise
/// estimate per output is the sensor's sigma on a smooth error (15 %), and
/// at the noise floor of an exact model the allowance `(6 / p) sqrt(sum
/// sigma^4 / M)` halves the returns to a lucky best trial that the 10 % rule
/// alone makes again and again (halving the step each time), and the last
/// feedforward tracks better. (Seeded noise, 40 trials: 27 returns without
/// the term, 11 with; the noise-free RMSE of the last feedforward 1.45e-3
/// and 9.5e-4.) The returns left are not all noise: a learner that takes up
/// each trial's noise doubles the noise in the next trial's error, which
/// the SISO guard's noise averaging (not built for several axes) removes. Noise enters as a sensor's does: the PIDs act on the
/// measured output (`y_d - n` as their reference), the learner sees the
/// measured error.
#[test]
fn the_safeguard_allows_for_the_sensor_noise() {
    use fbilc::ilc::mimo::safeguard::{output_noise, MimoSafeguard, Verdict};
    use fbilc::ilc::mimo::{DecentralisedLoop, MimoNoilc};
    use fbilc::plant::PidGains;
    use rand_chacha::rand_core::SeedableRng;
    use rand_distr::{Distribution, Normal};
    let d = plant("two_carts", 2).c2d_zoh(0.05).unwrap();
    let lp = DecentralisedLoop::new(
        &d,
        &[PidGains::new(20.0, 5.0, 2.0), PidGains::new(10.0, 2.0, 1.0)],
    )
    .unwrap();
    let (n, m, sigma) = (200, 2, [2e-3, 4e-3]);
    let y_d = opposite_moves(n);
    let g = lp.lifted(n, usize::MAX).unwrap();
    let learner = MimoNoilc::new(
        g,
        m,
        &MimoWeights::per_axis(&[1.0; 2], &[1e-4; 2], &[0.0; 2]),
    )
    .unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let normal = [
        Normal::new(0.0, sigma[0]).unwrap(),
        Normal::new(0.0, sigma[1]).unwrap(),
    ];
    let draws: Vec<Vec<Vec<f64>>> = (0..40)
        .map(|_| {
            (0..=n)
                .map(|_| vec![normal[0].sample(&mut rng), normal[1].sample(&mut rng)])
                .collect()
        })
        .collect();
    // The estimate on the first trial (a smooth error plus the noise).
    let measured = |u: &[f64], noise: &[Vec<f64>]| {
        let r: Vec<Vec<f64>> = y_d
            .iter()
            .zip(noise)
            .map(|(a, b)| vec![a[0] - b[0], a[1] - b[1]])
            .collect();
        let rows: Vec<Vec<f64>> = u.chunks(m).map(<[f64]>::to_vec).collect();
        let e = lp.simulate(&r, &rows).unwrap().e;
        // The measured error y_d - (y + n) is the loop's error on y_d - n.
        let ss: f64 = e.iter().flatten().map(|v| v * v).sum();
        ((ss / (2.0 * (n + 1) as f64)).sqrt(), e)
    };
    let (_, e0) = measured(&vec![0.0; m * n], &draws[0]);
    let est = output_noise(&e0);
    for i in 0..2 {
        assert!(
            (est[i] / sigma[i] - 1.0).abs() < 0.15,
            "{est:?} vs {sigma:?}"
        );
    }
    // 40 trials with the noise term and without it (no trial error given:
    // no noise estimate, the 10 % rule alone).
    let run = |with_noise: bool| {
        let mut guard = MimoSafeguard::default();
        let mut u = vec![0.0; m * n];
        for (k, noise) in draws.iter().enumerate() {
            let (rmse, e) = measured(&u, noise);
            let window: Vec<f64> = e[1..].iter().flatten().copied().collect();
            let none: Vec<Vec<f64>> = Vec::new();
            let trial_e = if with_noise { &e } else { &none };
            let verdict = guard.judge(k, rmse, &u, &window, trial_e);
            if let Verdict::Reverted { note, .. } = &verdict {
                if with_noise {
                    assert!(note.contains("what the sensor noise explains"), "{note}");
                }
            }
            u = guard.next(&learner, &verdict, &u, &window).unwrap();
        }
        let rows: Vec<Vec<f64>> = u.chunks(m).map(<[f64]>::to_vec).collect();
        let clean = lp.simulate(&y_d, &rows).unwrap().e;
        let ss: f64 = clean.iter().flatten().map(|v| v * v).sum();
        let clean_rmse = (ss / (2.0 * (n + 1) as f64)).sqrt();
        (guard.reverts, guard.gamma, clean_rmse)
    };
    // What the last feedforward tracks without noise: the noise term lets
    // the learner keep a larger step, and it ends nearer the reference.
    let (plain, plain_gamma, plain_clean) = run(false);
    let (noisy, noisy_gamma, noisy_clean) = run(true);
    assert!(plain >= 10, "the 10 % rule alone returned {plain} times");
    assert!(
        noisy * 2 <= plain,
        "{noisy} returns with the noise term, {plain} without"
    );
    assert!(noisy_clean < plain_clean, "{noisy_clean} vs {plain_clean}");
    assert!(noisy_gamma > plain_gamma);
}
