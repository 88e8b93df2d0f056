"""Straightforward numpy/scipy dense NOILC set-up, for comparison with
`fbilc bench --backend dense` (issue: the dense path must set up at least 5x
faster than this at N = 4000).

    pip install numpy scipy control
    env -u OPENBLAS_CORETYPE -u OPENBLAS_L2_SIZE python3 tools/bench_numpy.py 4000

Same problem as `fbilc bench`: the paper's motor (5.3) under the initial PID,
Q = I, R = 0.1 I, S = 0.01 I. Set-up = Markov parameters, dense Toeplitz G,
G.T @ Q @ G + R + S, cho_factor. Prints the best of 3 runs.
"""
import sys
import time

import numpy as np
from scipy.linalg import cho_factor, toeplitz

n = int(sys.argv[1]) if len(sys.argv) > 1 else 4000
ts = 0.01
A = np.array([[0.8187, 0, 0], [0.4526, 0.9975, 0], [0.0023, 0.0100, 1]])
B = np.array([0.0, 0.0197, 0.0211])
C = np.array([0.0, 0.0, 1.0])
kp, ki, kd = 0.2, 0.1, 0.05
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

best = float("inf")
for _ in range(3):
    t0 = time.perf_counter()
    g = np.empty(n)
    x = bff.copy()
    for i in range(n):
        g[i] = ccl @ x
        x = Acl @ x
    G = np.tril(toeplitz(g))
    Q, R, S = np.eye(n), 0.1 * np.eye(n), 0.01 * np.eye(n)
    M = G.T @ Q @ G + R + S
    cf = cho_factor(M)
    best = min(best, time.perf_counter() - t0)
import threadpoolctl  # noqa: E402  (reports the BLAS actually used)
info = threadpoolctl.threadpool_info()
print(f"numpy/scipy dense setup N={n}: {best:.4f} s (best of 3); BLAS: "
      + ", ".join(f"{i.get('internal_api')} {i.get('version')} threads={i.get('num_threads')} core={i.get('architecture')}" for i in info))
