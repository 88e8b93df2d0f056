"""The numpy/scipy peers of `fbilc bench --suite` (docs/performance.md).

    pip install numpy scipy threadpoolctl
    python3 tools/bench_numpy.py 4000            # a table
    python3 tools/bench_numpy.py 4000 --json     # for `fbilc bench --suite --peer FILE`

Same problem as `fbilc bench`: the paper's motor (5.3) under the initial PID,
Q = I, R = 0.1 I, S = 0.01 I, a parabola over N samples. Two set-ups:

- `setup_naive`: what the README once compared against, `G.T @ Q @ G` with a
  dense `Q = I` (an extra N^3 product);
- `setup_strong`: the strongest straightforward version, `G.T @ G` for the
  scalar Q, the diagonal added in place, `cho_factor`.

And the whole job a user runs, done the strongest straightforward way
(`whole_strong`): set-up, beta = r / eigvalsh(M)[0], cond(G) from
`svd(G, compute_uv=False)`, 20 trials (each simulated by the lifted model,
y = G u + y_free, and updated by `cho_solve`), and the literal PID fit (3.17)
by `lstsq`. Every figure is the best of 3 runs.
"""
import json
import sys
import time

import numpy as np
from scipy.linalg import cho_factor, cho_solve, toeplitz

n = int(sys.argv[1]) if len(sys.argv) > 1 and not sys.argv[1].startswith("-") else 4000
as_json = "--json" in sys.argv
ts = 0.01
A = np.array([[0.8187, 0, 0], [0.4526, 0.9975, 0], [0.0023, 0.0100, 1]])
B = np.array([0.0, 0.0197, 0.0211])
C = np.array([0.0, 0.0, 1.0])
kp, ki, kd = 0.2, 0.1, 0.05
q, r, s = 1.0, 0.1, 0.01
# Augmented closed loop with PID states [sum e, e(t-1)], as in fbilc.
dc = kp + ki * ts + kd / ts
Acl = np.zeros((5, 5))
Acl[:3, :3] = A - np.outer(B, C) * dc
Acl[:3, 3] = B * ki * ts
Acl[:3, 4] = B * (-kd / ts)
Acl[3, :3] = -C
Acl[3, 3] = 1.0
Acl[4, :3] = -C
bff = np.concatenate([B, [0.0, 0.0]])
ccl = np.concatenate([C, [0.0, 0.0]])


def markov(b):
    g = np.empty(n)
    x = b.copy()
    for i in range(n):
        g[i] = ccl @ x  # g_i = c A^i b: y(t + 1) from u(t - i)
        x = Acl @ x
    return g


def best(f):
    out = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        f()
        out = min(out, time.perf_counter() - t0)
    return out


def setup_naive():
    G = np.tril(toeplitz(markov(bff)))
    Q, R, S = np.eye(n), r * np.eye(n), s * np.eye(n)
    M = G.T @ Q @ G + R + S
    return cho_factor(M)


def setup_strong():
    G = np.tril(toeplitz(markov(bff)))
    M = G.T @ G
    M *= q
    M[np.diag_indices(n)] += r + s
    return G, M, cho_factor(M, overwrite_a=False)


# The reference's free response (y_d enters through b_r): a lifted product of
# the same cost as the exact one; it times the work, its values are not used.
t = np.arange(n + 1) * ts
T = n * ts
y_d = 1.25 * 100.0 / (T * T) * t * (T - t)
b_r = np.concatenate([B * dc, [1.0, 1.0]])
g_r = markov(b_r)
Gr = np.tril(toeplitz(g_r))


def whole_strong():
    G, M, cf = setup_strong()
    beta = r / np.linalg.eigvalsh(M)[0]
    sv = np.linalg.svd(G, compute_uv=False)
    cond = sv[0] / sv[-1]
    y_free = Gr @ y_d[:-1]
    u = np.zeros(n)
    for _ in range(21):
        y = G @ u + y_free
        e = y_d[1:] - y
        u = u + cho_solve(cf, q * (G.T @ e) - s * u)
    # Literal fit (3.17): u_ff = Kp e + Ki Ts sum e + Kd (e - e_prev) / Ts.
    X = np.column_stack([e, ts * np.cumsum(e), np.diff(np.concatenate([[0.0], e])) / ts])
    gains = np.linalg.lstsq(X, u, rcond=None)[0]
    return beta, cond, gains


res = {
    "n": n,
    "setup_naive_s": best(setup_naive),
    "setup_strong_s": best(setup_strong),
    "whole_strong_s": best(whole_strong),
}
beta, cond, _ = whole_strong()
res["beta"] = float(beta)
res["cond_gd"] = float(cond)
try:
    import threadpoolctl

    res["blas"] = [
        f"{i.get('internal_api')} {i.get('version')} threads={i.get('num_threads')} core={i.get('architecture')}"
        for i in threadpoolctl.threadpool_info()
    ]
except ImportError:
    res["blas"] = ["unknown (pip install threadpoolctl)"]
res["numpy"] = np.__version__
if as_json:
    print(json.dumps(res, indent=2))
else:
    for k, v in res.items():
        print(f"{k:>16}: {v}")
