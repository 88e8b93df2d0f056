"""Independent reference values for fbilc's transfer-function input.

Run once by hand (python-control and scipy), and paste the printed values
into crates/fbilc/src/model.rs (tests `tf_markov_matches_python_control`).
For each plant: python-control's `tf` -> `c2d(..., 'zoh')` (continuous) or
`tf(num, den, dt)` (discrete), then `tf2ss`, and the Markov parameters
h_i = C A^(i-1) B, i = 1..12 (the impulse response, realisation-free), plus
the ZOH of the state space with an input delay where asked.
"""
import control
import numpy as np

TS = 0.01
PLANTS = [
    # (name, num, den, continuous?)
    ("second_order_1_over_s2_2s_1", [1.0], [1.0, 2.0, 1.0], True),
    ("third_order_lead", [2.0, 1.0], [1.0, 3.0, 3.5, 1.2], True),
    ("motor_like_integrator", [5.0], [0.5, 1.0, 0.0], True),
    ("discrete_relative_degree_2", [0.4], [1.0, -1.5, 0.7], False),
]

for name, num, den, cont in PLANTS:
    g = control.tf(num, den) if cont else control.tf(num, den, TS)
    gd = control.c2d(g, TS, "zoh") if cont else g
    ss = control.tf2ss(gd)
    a, b, c = np.asarray(ss.A), np.asarray(ss.B), np.asarray(ss.C)
    h = []
    x = b
    for _ in range(12):
        h.append((c @ x).item())
        x = a @ x
    print(name, "[" + ", ".join(repr(v) for v in h) + "]")
