"""Independent reference values for the MIMO state space (issue 28,
crates/fbilc/src/plant/mimo.rs): scipy's cont2discrete (ZOH) of two coupled
plants, two carts on a spring (2 inputs, 2 outputs) and three carts on two
springs (3 inputs, 3 outputs), and their Markov blocks, written to
crates/fbilc/tests/data/mimo_reference.txt (one line per vector:
`name v0 v1 ...`, matrices row-major), which crates/fbilc/tests/mimo.rs
reads. Run once by hand (scipy >= 1.11, numpy):

    python3 tools/mimo_reference.py
"""
from pathlib import Path

import numpy as np
from scipy import signal

TS = 0.05
MARKOV = 6


def carts(masses, springs, damping=0.1):
    """A chain of carts on springs, each cart pushed by its own force and
    its position measured: states [x1, v1, x2, v2, ...]."""
    k = len(masses)
    a = np.zeros((2 * k, 2 * k))
    for i, m in enumerate(masses):
        a[2 * i, 2 * i + 1] = 1.0
        a[2 * i + 1, 2 * i + 1] = -damping / m
        for j, s in ((i - 1, springs[i - 1] if i > 0 else 0.0), (i + 1, springs[i] if i < k - 1 else 0.0)):
            if 0 <= j < k:
                a[2 * i + 1, 2 * i] -= s / m
                a[2 * i + 1, 2 * j] += s / m
    b = np.zeros((2 * k, k))
    c = np.zeros((k, 2 * k))
    for i, m in enumerate(masses):
        b[2 * i + 1, i] = 1.0 / m
        c[i, 2 * i] = 1.0
    return a, b, c, np.zeros((k, k))


PLANTS = {
    "two_carts": carts([1.0, 0.5], [2.0]),
    "three_carts": carts([1.0, 0.5, 0.8], [2.0, 3.0]),
}


def line(name, values):
    return name + " " + " ".join(repr(float(v)) for v in np.ravel(values))


def main():
    lines = []
    for name, (a, b, c, d) in PLANTS.items():
        lines.append(line(f"{name}_a", a))
        lines.append(line(f"{name}_b", b))
        ad, bd, cd, dd, _ = signal.cont2discrete((a, b, c, d), TS, method="zoh")
        lines.append(line(f"{name}_ad", ad))
        lines.append(line(f"{name}_bd", bd))
        x = bd.copy()
        for i in range(1, MARKOV):
            lines.append(line(f"{name}_h{i}", cd @ x))
            x = ad @ x
    lines.extend(noilc_lines())
    out = Path(__file__).resolve().parents[1] / "crates/fbilc/tests/data/mimo_reference.txt"
    out.write_text("\n".join(lines) + "\n")
    print(f"wrote {out} ({len(lines)} vectors)")


# Decentralised PID (2.5) per axis and the NOILC runs (issue 28, item 4).
PIDS = {
    "two_carts": [(20.0, 5.0, 2.0), (10.0, 2.0, 1.0)],
    "three_carts": [(20.0, 5.0, 2.0), (10.0, 2.0, 1.0), (15.0, 3.0, 1.5)],
}
WEIGHTS = {
    "two_carts": ([1.0, 2.0], [1e-3, 2e-3], [0.0, 1e-4]),
    "three_carts": ([1.0, 2.0, 0.5], [1e-3, 2e-3, 1e-3], [0.0, 1e-4, 0.0]),
}
N = 100
TRIALS = 5


def reference(k):
    """y_d(0..N) per output: an S-curve to a different height per axis."""
    t = np.arange(N + 1) / N
    s = t * t * (3.0 - 2.0 * t)
    return np.column_stack([(0.5 + 0.3 * i) * s for i in range(k)])


def trial(ad, bd, cd, pids, y_d, u_ff):
    """One trial from rest, sample by sample, with each axis's PID (2.5):
    u_i = u_ff,i + kp e + ki Ts sum_{j<=t} e + kd (e - e_prev) / Ts."""
    n_s, k = ad.shape[0], len(pids)
    x = np.zeros(n_s)
    acc = np.zeros(k)
    prev = np.zeros(k)
    ys = []
    us = []
    for t in range(N + 1):
        y = cd @ x
        e = y_d[t] - y
        acc += e
        u = u_ff[min(t, N - 1)] + np.array(
            [kp * e[i] + ki * TS * acc[i] + kd * (e[i] - prev[i]) / TS for i, (kp, ki, kd) in enumerate(pids)]
        )
        prev = e
        ys.append(y)
        us.append(u)
        x = ad @ x + bd @ u
    trial.inputs = np.array(us)
    return np.array(ys)


def tv_weights(k):
    """Per-sample coupled weights (issue 28, item 4): Q_t, R_t, S_t for the
    lifted samples t = 0..N-1 (y(t + 1) and u(t)). Q_t is zero for t < 10 (a
    settling window) and couples the outputs; R_t and S_t couple the inputs.
    Each is symmetric positive semidefinite (diagonally dominant)."""
    q, r, s = (np.array(w) for w in WEIGHTS_TV_BASE[k])
    off = 1.0 - np.eye(k)
    qs, rs, ss = [], [], []
    for t in range(N):
        wq = 0.0 if t < 10 else 1.0 + 0.5 * np.sin(0.2 * t)
        qs.append(wq * (np.diag(q) + 0.3 * q.min() / (k - 1) * off))
        rs.append((1.0 + 0.3 * np.cos(0.1 * t)) * (np.diag(r) + 0.4 * r.min() / (k - 1) * off))
        ss.append((t / N) * (np.diag(s) + 0.5 * s.min() / (k - 1) * off))
    return np.array(qs), np.array(rs), np.array(ss)


WEIGHTS_TV_BASE = {
    2: ([1.0, 2.0], [1e-3, 2e-3], [1e-4, 2e-4]),
    3: ([1.0, 2.0, 0.5], [1e-3, 2e-3, 1e-3], [1e-4, 1e-4, 2e-4]),
}


def block_diag(blocks):
    n, k, _ = blocks.shape
    out = np.zeros((n * k, n * k))
    for t in range(n):
        out[t * k:(t + 1) * k, t * k:(t + 1) * k] = blocks[t]
    return out


def noilc_lines():
    lines = []
    for name, (a, b, c, d) in PLANTS.items():
        k = b.shape[1]
        ad, bd, cd, _, _ = signal.cont2discrete((a, b, c, d), TS, method="zoh")
        pids = PIDS[name]
        zero = np.zeros((N + 1, k))
        # The lifted model by impulses: column (j, input i) is y(1..N) for a
        # unit u_ff,i(j), time-major.
        g = np.zeros((k * N, k * N))
        for j in range(N):
            for i in range(k):
                u = np.zeros((N, k))
                u[j, i] = 1.0
                g[:, j * k + i] = trial(ad, bd, cd, pids, zero, u)[1:].ravel()
        q, r, s = (np.tile(np.array(w), N) for w in WEIGHTS[name])
        m = g.T @ (q[:, None] * g) + np.diag(r + s)
        y_d = reference(k)
        u = np.zeros(k * N)
        rmse = []
        for trial_k in range(TRIALS + 1):
            y = trial(ad, bd, cd, pids, y_d, u.reshape(N, k))
            e = y_d - y
            rmse.append(np.sqrt(np.sum(e * e) / (k * (N + 1))))
            u = u + np.linalg.solve(m, g.T @ (q * e[1:].ravel()) - s * u)
        lines.append(line(f"{name}_noilc_rmse", rmse))
        # Algorithm 2 per axis on the last trial (the one the last RMSE is
        # of): u_i(1..N) on [e_i, Ts sum e_i, (e_i(t) - e_i(t-1)) / Ts].
        u_last = trial.inputs
        for i in range(k):
            ei = e[:, i]
            phi = np.column_stack([ei, TS * np.cumsum(ei), np.diff(ei, prepend=0.0) / TS])[1:]
            theta = np.linalg.lstsq(phi, u_last[1:, i], rcond=None)[0]
            lines.append(line(f"{name}_fit_axis{i}", theta))
        lines.append(line(f"{name}_g_col7", g[:, 7]))
        # Per-sample coupled weights: Q, R, S block-diagonal in time.
        qt, rt, st = tv_weights(k)
        for tag, w in (("q", qt), ("r", rt), ("s", st)):
            lines.append(line(f"{name}_tv_{tag}", w))
        qb, rb, sb = block_diag(qt), block_diag(rt), block_diag(st)
        m_tv = g.T @ qb @ g + rb + sb
        u = np.zeros(k * N)
        rmse = []
        for trial_k in range(TRIALS + 1):
            y = trial(ad, bd, cd, pids, y_d, u.reshape(N, k))
            e = y_d - y
            rmse.append(np.sqrt(np.sum(e * e) / (k * (N + 1))))
            u = u + np.linalg.solve(m_tv, g.T @ qb @ e[1:].ravel() - sb @ u)
        lines.append(line(f"{name}_noilc_rmse_tv", rmse))
    return lines


if __name__ == "__main__":
    main()
