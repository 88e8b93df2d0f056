"""Independent reference values for the general controllers and loops
(issue 25, crates/fbilc/src/plant/controller.rs and closed_loop.rs), from
python-control's c2d and feedback and scipy's cont2discrete, written to
crates/fbilc/tests/data/controller_reference.txt (one line per vector:
`name v0 v1 ...`), which crates/fbilc/tests/controllers.rs reads. Run once
by hand (python-control 0.10, scipy >= 1.11):

    python3 tools/controller_reference.py

Every value is realisation independent: impulse responses (Markov
parameters h_0 = D, h_k = C A^(k-1) B) of the discretised controllers and of
the closed loops' paths, so fbilc's state-space forms are not assumed.
"""
from pathlib import Path

import control
import numpy as np
from scipy import signal

TS = 0.02
LEN = 40


def markov(sys, n=LEN):
    """h_0..h_{n-1} of a discrete state space."""
    a, b, c, d = (np.atleast_2d(np.asarray(m, dtype=float)) for m in control.ssdata(sys))
    out = [d[0, 0]]
    x = b.copy()
    for _ in range(1, n):
        out.append((c @ x)[0, 0])
        x = a @ x
    return out


def pid_tf(form, kp, ki, kd, tf):
    s = control.tf("s")
    if form == "parallel":
        return kp + ki / s + kd * s / (tf * s + 1)
    if form == "standard":
        return kp * (1 + 1 / (ki * s) + kd * s / (tf * s + 1))
    if form == "series":
        return kp * (1 + 1 / (ki * s)) * (kd * s + 1) / (tf * s + 1)
    raise ValueError(form)


def double_mass(jl=1.0, jm=1.0, k=100.0, c0=1.0, c1=1.0, c2=1.0):
    """IterativeLearningControl2.jl's benchmark plant (motor position out)."""
    a = [
        [0.0, 1, 0, 0],
        [-k / jm, -(c1 + c0) / jm, k / jm, c1 / jm],
        [0, 0, 0, 1],
        [k / jl, c1 / jl, -k / jl, -(c1 + c2) / jl],
    ]
    return control.ss(a, [[0], [1 / jm], [0], [0]], [[1, 0, 0, 0]], 0)


CONTROLLERS = {
    "parallel": ("parallel", 2.0, 1.5, 0.3, 0.05),
    "standard": ("standard", 1.2, 0.8, 0.1, 0.01),
    "series": ("series", 10.0, 1.0, 1.0, 0.02),
}
# scipy's names: python-control's c2d passes 'zoh' and 'tustin' (bilinear)
# on to cont2discrete; backward_diff is cont2discrete's own.
METHODS = {"zoh": "zoh", "tustin": "tustin", "backward_euler": "backward_diff"}


def c2d(sys, method):
    if method == "backward_diff":
        a, b, c, d = control.ssdata(control.ss(sys))
        ad, bd, cd, dd, _ = signal.cont2discrete((a, b, c, d), TS, method="backward_diff")
        return control.ss(ad, bd, cd, dd, TS)
    return control.c2d(control.ss(sys), TS, method=method)


def main():
    lines = []
    for name, (form, kp, ki, kd, tf) in CONTROLLERS.items():
        c = pid_tf(form, kp, ki, kd, tf)
        for ours, theirs in METHODS.items():
            h = markov(c2d(c, theirs))
            lines.append(f"pid_{name}_{ours} " + " ".join(repr(float(v)) for v in h))
    # A lead-lag transfer function, 5 (s + 2) / (s + 20), Tustin.
    lead = control.tf([5.0, 10.0], [1.0, 20.0])
    lines.append("leadlag_tustin " + " ".join(repr(float(v)) for v in markov(c2d(lead, "tustin"))))
    # The benchmark loop: series PID on the double mass.
    g = double_mass()
    c = pid_tf("series", 10.0, 1.0, 1.0, 0.02)
    # Continuous feedback, ZOH-sampled: the path from the plant input
    # (feedback(G, C)) and from the setpoint (feedback(G C)).
    gu = control.c2d(control.ss(control.feedback(g, c)), TS, method="zoh")
    gr = control.c2d(control.ss(control.feedback(g * c)), TS, method="zoh")
    lines.append("continuous_input " + " ".join(repr(float(v)) for v in markov(gu)))
    lines.append("continuous_reference " + " ".join(repr(float(v)) for v in markov(gr)))
    # Sampled feedback: the ZOH plant under the Tustin controller.
    gd = control.c2d(g, TS, method="zoh")
    cd = control.c2d(control.ss(c), TS, method="tustin")
    su = control.feedback(gd, cd)
    sr = control.feedback(gd * cd)
    lines.append("sampled_input " + " ".join(repr(float(v)) for v in markov(su)))
    lines.append("sampled_reference " + " ".join(repr(float(v)) for v in markov(sr)))
    lines.extend(filtered_fits())
    out = Path(__file__).resolve().parents[1] / "crates/fbilc/tests/data/controller_reference.txt"
    out.write_text("\n".join(lines) + "\n")
    print(f"wrote {out} ({len(lines)} vectors)")


FIT_LEN = 300


def fit_data():
    """The error and input the filtered-PID fit is tested on (any signals)."""
    t = np.arange(FIT_LEN, dtype=float)
    e = np.sin(0.05 * t) + 0.3 * np.cos(0.011 * t) + 0.1 * (np.arange(FIT_LEN) % 7)
    u = 3.0 * np.cos(0.02 * t) + 0.5 * np.sin(0.31 * t)
    return e, u


def filtered_fits():
    """Algorithm 2 over the filtered PIDs with one tf (issue 25, item 5):
    theta = [kp, ki, kd] of kp + ki/s + kd s/(tf s + 1), each basis term
    discretised by c2d, its response to e from rest the regressor's column,
    fitted to u(1..N) by numpy's lstsq. One line per form's tf and method."""
    e, u = fit_data()
    s = control.tf("s")
    lines = []
    for name, (_, _, _, _, tf) in CONTROLLERS.items():
        for ours, theirs in METHODS.items():
            cols = []
            for basis in (control.tf([1.0], [1.0]), 1 / s, s / (tf * s + 1)):
                h = markov(c2d(basis, theirs), FIT_LEN)
                cols.append(np.convolve(h, e)[:FIT_LEN])
            phi = np.column_stack(cols)[1:]
            theta, *_ = np.linalg.lstsq(phi, u[1:], rcond=None)
            lines.append(f"fit_{name}_{ours} " + " ".join(repr(float(v)) for v in theta))
    return lines


if __name__ == "__main__":
    main()
