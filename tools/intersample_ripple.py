"""What a learned feedforward F does between the samples (docs/transfer.md).

A discrete simulation sees the plant only at the samples, where inverting a
sampling zero near -1 looks perfect. This script runs F open loop on the
continuous plant of configs/examples/state-space-python-control.toml with a
zero-order hold, 50 points per sample, and prints for each summary.json
given: the largest |u|, the largest sampled tracking error, and the largest
ripple (the continuous output's distance from the straight line through
its own samples).

    python tools/intersample_ripple.py OLD/summary.json NEW/summary.json
"""

import json
import sys

import numpy as np
from scipy.linalg import expm

A = np.array([[0.0, 1.0], [-4.0, -0.8]])
B = np.array([[0.0], [1.0]])
C = np.array([[1.0, 0.0]])
TS = 0.05
Y_D = [0.0, 0.0, 0.01, 0.03, 0.06, 0.1, 0.15, 0.21, 0.27, 0.33, 0.38, 0.42, 0.45, 0.47, 0.49,
       0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.49, 0.47, 0.45, 0.42, 0.38, 0.33,
       0.27, 0.21, 0.15, 0.1, 0.06, 0.03, 0.01, 0.0, 0.0]
SUB = 50


def apply_f(a, b, taps_from, x):
    """fbilc's filter: x held at its ends, started from its steady state."""
    n = len(x) - 1
    dc = x[0] * sum(b) / (1.0 + sum(a))
    u = []
    for t in range(n):
        v = sum(bj * x[min(max(t + taps_from + j, 0), n)] for j, bj in enumerate(b))
        for i, ai in enumerate(a):
            k = t - 1 - i
            v -= ai * (u[k] if k >= 0 else dc)
        u.append(v)
    return np.array(u)


def ripple(u):
    h = TS / SUB
    m = np.zeros((3, 3))
    m[:2, :2], m[:2, 2:] = A * h, B * h
    e = expm(m)
    ad, bd = e[:2, :2], e[:2, 2:]
    x = np.zeros((2, 1))
    fine = [(C @ x).item()]
    for uk in u:
        for _ in range(SUB):
            x = ad @ x + bd * uk
            fine.append((C @ x).item())
    fine = np.array(fine)
    samples = fine[::SUB]
    t = np.arange(len(fine)) / SUB
    line = np.interp(t, np.arange(len(samples)), samples)
    sampled_error = np.max(np.abs(samples - np.array(Y_D[: len(samples)])))
    return np.max(np.abs(u)), sampled_error, np.max(np.abs(fine - line))


for path in sys.argv[1:]:
    ff = json.load(open(path))["learned_feedforward"]
    c = ff["coefficients"]
    u = apply_f(c["a"], c["b"], c["taps_from"], Y_D)
    umax, err, rip = ripple(u)
    print(f"{path}: {ff['structure']} poles {ff['poles']}: max |u| = {umax:.3f}, "
          f"max sampled |e| = {err:.2e}, max intersample ripple = {rip:.2e}")
