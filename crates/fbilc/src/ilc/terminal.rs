//! NOILC's terminal effect: the last samples of a learned feedforward,
//! whose effect the trial hardly sees, so the update (3.5) cannot learn
//! them (docs/theory.md, "Not promised" under (3.9)).
//!
//! Sample `k` of `u_ff` moves the outputs `y(k+r..N)` of the trial by the
//! Markov parameters `g_r, .., g_{N-k}`, and the outputs after the trial by
//! the rest. The share of its effect that falls inside the trial is
//! `φ_k = E_k / E_∞`, `E_k = Σ_{i=r}^{N-k} g_i²` (the column norm of `G_d`),
//! `E_∞` the same sum without end. Where `φ_k` is small the error the
//! learner sees hardly depends on `u_ff(k)`: the learned values there are
//! what the penalties `R`, `S` and the trial count leave (the exported
//! `u_ff` of a trial that ends holding its output falls away over its last
//! samples), not a feedforward for the task. [`terminal_region`] finds
//! where `φ` stays below [`TERMINAL_FRACTION`].

/// The share of a sample's effect the trial must see for its learned value
/// to be kept: a tenth.
pub const TERMINAL_FRACTION: f64 = 0.1;

/// Where a learned feedforward stops being learned.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TerminalRegion {
    /// First sample `k` of `u_ff(0..N-1)` from which every share `φ_k` is
    /// below [`TERMINAL_FRACTION`] (`N`: none is).
    pub from: usize,
    /// `φ` at the last learned sample `N - r`.
    pub last_share: f64,
}

/// The terminal region of a trial of `n` samples with relative degree `r`,
/// from the Markov parameters `markov = g_1, g_2, ..` of the loop from
/// `u_ff` to `y`, at least `n` of them; the ones after `g_N` stand for the
/// effect after the trial (`2N` of them give `E_∞` to the loop's decay over
/// one more trial length).
pub fn terminal_region(markov: &[f64], r: usize, n: usize) -> TerminalRegion {
    let r = r.max(1);
    let none = TerminalRegion {
        from: n,
        last_share: 1.0,
    };
    if n < r || markov.len() < n {
        return none;
    }
    let total: f64 = markov[r - 1..].iter().map(|g| g * g).sum();
    if total == 0.0 || !total.is_finite() {
        return none;
    }
    let last = n - r;
    let mut energy = 0.0;
    let mut region = TerminalRegion {
        from: n,
        last_share: 0.0,
    };
    for k in (0..=last).rev() {
        // u_ff(k) reaches y(k + r..N): g_r..g_{N-k}.
        let g = markov[n - k - 1];
        energy += g * g;
        let share = energy / total;
        if k == last {
            region.last_share = share;
        }
        if share < TERMINAL_FRACTION {
            region.from = k;
        } else {
            break;
        }
    }
    region
}

/// `u_ff` held at `u_ff(from - 1)` from sample `from` on (unchanged when
/// `from` is 0 or past its end).
pub fn hold_from(u_ff: &[f64], from: usize) -> Vec<f64> {
    let mut u = u_ff.to_vec();
    if from > 0 && from < u.len() {
        let v = u[from - 1];
        u[from..].iter_mut().for_each(|x| *x = v);
    }
    u
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_region_is_where_the_trial_sees_under_a_tenth_of_the_effect() {
        // g_i = 0.99^(i-1), 400 of them standing for the whole effect:
        let slow: Vec<f64> = (0..400).map(|i| 0.99f64.powi(i)).collect();
        // share(m) = (1 - 0.9801^m) / (1 - 0.9801^400) < 0.1 for m <= 5
        // (m = 5: 0.0955; m = 6: 0.1133).
        let t = terminal_region(&slow, 1, 200);
        assert_eq!(t.from, 200 - 5);
        let s1 = (1.0 - 0.9801) / (1.0 - 0.9801f64.powi(400));
        assert!((t.last_share - s1).abs() < 1e-12);
        // A fast loop (the effect is over within a sample): nothing held.
        let fast: Vec<f64> = (0..400).map(|i| if i == 0 { 1.0 } else { 0.0 }).collect();
        assert_eq!(terminal_region(&fast, 1, 200).from, 200);
        // Relative degree 2 (g_1 = 0): the same outputs, one sample earlier.
        let mut g = slow.clone();
        g.insert(0, 0.0);
        assert_eq!(terminal_region(&g, 2, 201).from, 201 - 6);
        assert_eq!(hold_from(&[1.0, 2.0, 3.0, 0.5], 2), [1.0, 2.0, 2.0, 2.0]);
        assert_eq!(hold_from(&[1.0, 2.0], 0), [1.0, 2.0]);
    }
}
