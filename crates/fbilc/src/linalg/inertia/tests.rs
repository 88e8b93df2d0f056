use super::*;
use faer::{Mat, Side};
use proptest::prelude::*;

/// The dense lifted `G` of `sys`.
fn dense(sys: &LiftedSs) -> Mat<f64> {
    let ns = sys.states();
    let n = sys.n;
    let mut g = vec![sys.d];
    let mut x = sys.b.clone();
    for _ in 1..n {
        g.push(sys.c.iter().zip(&x).map(|(c, x)| c * x).sum());
        x = (0..ns)
            .map(|i| (0..ns).map(|m| sys.a[i * ns + m] * x[m]).sum())
            .collect();
    }
    Mat::from_fn(n, n, |i, j| if i >= j { g[i - j] } else { 0.0 })
}

/// A random stable system with `ns` states, poles of radius up to `rmax`.
fn random_sys(ns: usize, n: usize, seed: u64, rmax: f64) -> LiftedSs {
    let mut st = seed.wrapping_mul(2654435761).wrapping_add(12345);
    let mut rnd = || {
        st = st
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (st >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let mut a: Vec<f64> = (0..ns * ns).map(|_| rnd()).collect();
    // Scale to spectral radius <= rmax via the Frobenius norm bound.
    let f = a.iter().map(|v| v * v).sum::<f64>().sqrt();
    a.iter_mut().for_each(|v| *v *= rmax / f.max(1e-12));
    LiftedSs {
        a,
        b: (0..ns).map(|_| rnd()).collect(),
        c: (0..ns).map(|_| rnd()).collect(),
        d: 0.5 + rnd(),
        n,
    }
}

#[test]
fn the_count_is_the_number_of_eigenvalues_below() {
    let sys = random_sys(3, 60, 7, 0.9);
    let g = dense(&sys);
    let m = g.transpose() * &g;
    let ev = m.self_adjoint_eigenvalues(Side::Lower).unwrap();
    for k in [0, 1, 10, 30, 59] {
        for x in [ev[k] * (1.0 - 1e-6), ev[k] * (1.0 + 1e-6)] {
            let want = ev.iter().filter(|e| **e < x).count();
            let got = sys
                .count_below(Diag::Scalar(1.0), Diag::Scalar(0.0), x)
                .unwrap();
            assert_eq!(got, want, "k = {k}, x = {x}");
        }
    }
}

/// Counted beta and cond(G_d) of the paper's loop tracking `y_d`,
/// asserted equal to the dense eigensolve and SVD to 1e-8 relative.
fn paper_loop_matches_the_dense_path(y_d: &[f64]) -> (Bracket, Bracket) {
    use crate::experiment::paper_experiment;
    use crate::ilc::DenseNoilc;
    use crate::plant::ClosedLoop;
    let exp = paper_experiment();
    let cl = ClosedLoop::new(exp.nominal.clone(), exp.pid).unwrap();
    let dense = DenseNoilc::from_loop(&cl, y_d, exp.weights.clone()).unwrap();
    let sp = crate::ilc::convergence::CountedLoop::from_loop(&cl, y_d)
        .unwrap()
        .spectrum(&exp.weights, TOL);
    let (beta, cond) = (sp.beta.unwrap(), sp.cond.unwrap());
    let (want_beta, want_cond) = (
        dense.beta().unwrap(),
        dense.lifted().condition_number().unwrap(),
    );
    assert!(
        (beta.value() - want_beta).abs() <= 1e-8 * want_beta,
        "{beta:?} vs {want_beta}"
    );
    assert!(
        (cond.value() - want_cond).abs() <= 1e-8 * want_cond,
        "{cond:?} vs {want_cond}"
    );
    (beta, cond)
}

/// The paper's loop at N = 1000, whose extreme eigenvalues are
/// clustered (Lanczos stalls there): beta and cond equal the dense
/// eigensolve and SVD to 1e-8 relative, and beta numpy's value.
#[test]
fn the_papers_clustered_loop_matches_the_dense_path() {
    let exp = crate::experiment::paper_experiment();
    let y_d = exp.reference.sample(exp.nominal.ts()).unwrap();
    let (beta, cond) = paper_loop_matches_the_dense_path(&y_d);
    // Independent numpy value (tools/reference_values.py).
    assert!((beta.value() - 0.9079493161840612).abs() < 1e-9);
    assert!(beta.relative_width() <= 2.0 * TOL && cond.relative_width() <= 4.0 * TOL);
}

/// The same at N = 2000, the longest trial at which issue 15 asks the
/// count to equal the full decomposition: the clusters at both ends of
/// the spectrum tighten as N grows. Only the reference's length matters.
#[test]
fn the_papers_loop_at_n_2000_matches_the_dense_path() {
    paper_loop_matches_the_dense_path(&[0.0; 2001]);
}

/// rho(M^-1 R) for a time-varying diagonal R equals the largest
/// generalised eigenvalue from a dense solve, and beta for a scalar R.
#[test]
fn beta_m_is_the_generalised_eigenvalue() {
    use crate::ilc::NoilcWeights;
    use crate::ilc::Weight;
    let sys = random_sys(3, 120, 42, 0.9);
    let n = sys.n;
    let r: Vec<f64> = (0..n)
        .map(|t| 0.05 + 0.1 * (t as f64 * 0.1).sin().abs())
        .collect();
    let w = NoilcWeights {
        q: Weight::Scalar(1.0),
        r: Weight::Diagonal(r.clone()),
        s: Weight::Scalar(0.01),
    };
    let g = dense(&sys);
    let m = g.transpose() * &g + Mat::from_fn(n, n, |i, j| if i == j { r[i] + 0.01 } else { 0.0 });
    // M^{-1/2} R M^{-1/2} has the eigenvalues of M^-1 R: use R^{1/2} M^-1 R^{1/2}.
    let minv = m.self_adjoint_eigen(Side::Lower).unwrap();
    let (u, ev) = (minv.U(), minv.S());
    let minv = Mat::from_fn(n, n, |i, j| {
        (0..n).map(|k| u[(i, k)] * u[(j, k)] / ev[k]).sum::<f64>()
    });
    let k = Mat::from_fn(n, n, |i, j| r[i].sqrt() * minv[(i, j)] * r[j].sqrt());
    let want = k.self_adjoint_eigenvalues(Side::Lower).unwrap()[n - 1];
    let q = vec![1.0; n];
    let got = sys
        .generalised_largest(&q, &r, &vec![0.01; n], TOL)
        .unwrap();
    assert!(
        (got.value() - want).abs() <= 1e-8 * want,
        "{got:?} vs {want}"
    );
    let scalar = NoilcWeights::paper();
    let sm = sys
        .smallest(Diag::Scalar(1.0), Diag::Scalar(0.11), TOL)
        .unwrap();
    let b = Bracket {
        lo: 0.1 / sm.hi,
        hi: 0.1 / sm.lo,
        sweeps: sm.sweeps,
    };
    let bm = sys
        .generalised_largest(&q, &vec![0.1; n], &vec![0.01; n], TOL)
        .unwrap();
    let _ = (&scalar, &w);
    assert!(
        (bm.value() - b.value()).abs() <= 1e-9 * b.value(),
        "{bm:?} vs {b:?}"
    );
}

#[test]
fn a_zero_diagonal_has_no_inverse() {
    let mut sys = random_sys(2, 10, 1, 0.5);
    sys.d = 0.0;
    assert_eq!(
        sys.inverse().unwrap_err().to_string(),
        "numerical failure: G_d has a zero diagonal: it is singular (no inverse system)"
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]
    /// Equal to the dense decompositions to 1e-8 relative over random
    /// loops (with weights, and a spectrum clustered at the bottom when
    /// rho dominates).
    #[test]
    fn matches_the_dense_decompositions(ns in 1usize..7, n in 2usize..300, seed in 0u64..10_000, rmax in 0.2f64..0.99, rho in prop::sample::select(vec![0.0, 1e-3, 0.11, 10.0])) {
        let sys = random_sys(ns, n, seed, rmax);
        let g = dense(&sys);
        let sv = g.singular_values().unwrap();
        let (smax, smin) = (sv[0], sv[n - 1]);
        prop_assume!(smax / smin < 1e10);
        let (bmax, bmin) = sys.extreme_singular_values(TOL).unwrap();
        prop_assert!((bmax.value() - smax).abs() <= 1e-8 * smax, "{bmax:?} vs {smax}");
        // The SVD's own sigma_min is accurate to about eps cond(G)
        // relative: compare within 1e-8 or that.
        let rel = 1e-8 + 4.0 * f64::EPSILON * smax / smin;
        prop_assert!((bmin.value() - smin).abs() <= rel * smin, "{bmin:?} vs {smin}");
        let m = g.transpose() * &g + Mat::<f64>::identity(n, n) * rho;
        let ev = m.self_adjoint_eigenvalues(Side::Lower).unwrap();
        let lo = sys.smallest(Diag::Scalar(1.0), Diag::Scalar(rho), TOL).unwrap();
        let hi = sys.largest(Diag::Scalar(1.0), Diag::Scalar(rho), TOL).unwrap();
        // Both this count and the dense solver err by O(n eps ||M||)
        // (backward stable): compare within that.
        let slack = 1e-8 * ev[0] + 8.0 * n as f64 * f64::EPSILON * ev[n - 1];
        prop_assert!((lo.value() - ev[0]).abs() <= slack, "{lo:?} vs {} (svd min^2 {:e}, inverse-count min^2 {:e}, max {:e})", ev[0], smin * smin, bmin.value().powi(2), ev[n - 1]);
        prop_assert!((hi.value() - ev[n - 1]).abs() <= 1e-8 * ev[n - 1], "{hi:?} vs {}", ev[n - 1]);
    }
}
