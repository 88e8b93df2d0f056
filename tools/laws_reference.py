"""Independent reference values for the classic ILC laws (issue 25,
crates/fbilc/src/ilc/laws): plain numpy/scipy implementations of each law's
formula on two loops, written to crates/fbilc/tests/data/laws_reference.txt
(one line per vector: `name v0 v1 ...`), which crates/fbilc/tests/laws.rs
reads. Run once by hand:

    python3 tools/laws_reference.py

The loops are simulated sample by sample here (plant, then the PID (2.5) on
e = y_d - y, u = u_ff + u_fb), so the lifted matrices do not come from
fbilc's state-space form. Conventions as the library's: a(0..N-1), e(0..N),
r the relative degree, the window G_w = G[r:, :N-r+1].
"""
from pathlib import Path

import numpy as np
from scipy import signal

TS = 0.01
N = 80


def plant_tf():
    num, den, _ = signal.cont2discrete(([1.0], [1.0, 2.0, 1.0]), TS, method="zoh")
    return signal.tf2ss(num.ravel(), den)


LOOPS = {
    "second_order": (plant_tf()[:3], (2.0, 1.0, 0.1)),
    "motor": (
        (
            np.array([[0.8187, 0.0, 0.0], [0.4526, 0.9975, 0.0], [0.0023, 0.0100, 1.0]]),
            np.array([[0.0], [0.0197], [0.0211]]),
            np.array([[0.0, 0.0, 1.0]]),
        ),
        (0.2, 0.1, 0.05),
    ),
}


def simulate(sys, gains, u_ff, y_d):
    A, B, C = sys
    kp, ki, kd = gains
    x = np.zeros((A.shape[0], 1))
    s, e_prev = 0.0, 0.0
    y = np.zeros(len(y_d))
    for t in range(len(y_d)):
        y[t] = (C @ x).item()
        e = y_d[t] - y[t]
        s += e
        u_fb = kp * e + ki * TS * s + kd * (e - e_prev) / TS
        e_prev = e
        u = (u_ff[t] if t < len(u_ff) else 0.0) + u_fb
        x = A @ x + B * u
    return y


def lifted(sys, gains):
    cols = []
    for j in range(N):
        u = np.zeros(N)
        u[j] = 1.0
        cols.append(simulate(sys, gains, u, np.zeros(N + 1)))
    return np.array(cols).T  # (N+1) x N


def zero_phase(b, a, x):
    y = signal.lfilter(b, a, x[::-1])
    return signal.lfilter(b, a, y[::-1])


t = np.arange(N + 1)
A_SIG = 0.1 * np.sin(0.05 * t[:N])
E_SIG = 0.01 * np.cos(0.03 * t) + 0.005 * np.sin(0.2 * t)
lines = []


def put(name, v):
    lines.append(name + " " + " ".join(repr(float(x)) for x in np.ravel(v)))


for order, fc in [(2, 5.0), (4, 10.0)]:
    b, a = signal.butter(order, fc, fs=1.0 / TS)
    put(f"butter_{order}_{fc:g}_b", b)
    put(f"butter_{order}_{fc:g}_a", a)

alpha = np.exp(-TS / 0.05)
FIRST = ([0.0, 1.0 - alpha], [1.0, -alpha])
BUTTER = signal.butter(2, 5.0, fs=1.0 / TS)
put("zero_phase_first_order", zero_phase(*FIRST, A_SIG))

for name, (sys, gains) in LOOPS.items():
    G = lifted(sys, gains)
    g0 = G[:, 0]
    r = int(np.argmax(np.abs(g0) > 1e-14 * np.max(np.abs(g0))))
    m = N - r + 1
    Gw = G[r:, :m]
    put(f"{name}_r", [r])
    # heuristic, PD L, first-order Q
    le = 0.8 * E_SIG[1:] + 0.3 * (E_SIG[1:] - E_SIG[:-1])
    put(f"{name}_heuristic_pd", zero_phase(*FIRST, A_SIG + le))
    # heuristic, inverse L (gain 0.7), Butterworth Q
    inv = np.zeros(N)
    inv[:m] = 0.7 * np.linalg.solve(Gw, E_SIG[r:])
    put(f"{name}_heuristic_inverse", zero_phase(*BUTTER, A_SIG + inv))
    # gradient, beta = 0.5
    grad = A_SIG.copy()
    grad[:m] += 0.5 * Gw.T @ E_SIG[r:]
    put(f"{name}_gradient", grad)
    # the heuristic PD law's lifted iteration matrix T = Q (I - L G):
    # its 2-norm and spectral radius
    Qm = np.array([zero_phase(*FIRST, np.eye(N)[:, j]) for j in range(N)]).T
    Lm = np.zeros((N, N + 1))
    for i in range(N):
        Lm[i, i + 1] += 0.8 + 0.3
        Lm[i, i] -= 0.3
    T = Qm @ (np.eye(N) - Lm @ G)
    put(f"{name}_heuristic_pd_norm", [np.linalg.norm(T, 2), max(abs(np.linalg.eigvals(T)))])
    Tg = np.eye(m) - 0.5 * Gw.T @ Gw
    put(f"{name}_gradient_norm", [np.linalg.norm(Tg, 2), max(abs(np.linalg.eigvals(Tg)))])

out = Path(__file__).resolve().parents[1] / "crates/fbilc/tests/data/laws_reference.txt"
out.write_text("\n".join(lines) + "\n")
print(f"wrote {out} ({len(lines)} lines)")
