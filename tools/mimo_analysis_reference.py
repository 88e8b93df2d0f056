"""Independent reference values for the analysis of a decentralised MIMO
loop (issue 28, item 6; crates/fbilc/src/ilc/mimo/analysis.rs), by
python-control 0.10 on the plants of tools/mimo_reference.py:

- the closed loop's poles (python-control `feedback` of the ZOH plant and
  the diagonal PID), as the spectral radius;
- each axis's loop-at-a-time gain L_i = C_i [feedback(G, C_~i)]_ii (the
  other loops closed by python-control), its gain and phase margins from
  the crossings of L_i on a uniform 400001-point grid up to pi / Ts
  (linearly interpolated), and its balanced disk margin (`disk_margins`,
  skew 0, on the same 4000-point grid fbilc uses). python-control's
  `stability_margins` is not used for the margins: on these non-minimal
  12- and 18-state realisations its polynomial root finding reports
  crossings the loop does not have (gain margin 1.04 where |L| never comes
  near 1 at a phase crossover; negative phase margins for a stable loop);
- singular values of G, S_o = (I + G C)^-1 and T_o at three frequencies
  (numpy `svd` of python-control's frequency responses);
- two carts under a full (coupled) controller K = diag(PIDs) + [[0, -5],
  [2, 0]]: the poles' radius and, per input i, L_i = [L_u (I + E_~i
  L_u)^-1]_ii with L_u = K G (python-control `feedback(K G, E_~i)`, the
  other inputs closed), its margins as above.

Written to crates/fbilc/tests/data/mimo_analysis_reference.txt (`name v0
v1 ...`), read by crates/fbilc/tests/mimo.rs. Run once by hand:

    python3 tools/mimo_analysis_reference.py
"""
from pathlib import Path

import control
import numpy as np

from mimo_reference import PIDS, PLANTS, TS, line

OMEGA = [0.5, 3.0, 20.0]


def pid(kp, ki, kd):
    z = control.tf([1.0, 0.0], [1.0], TS)
    return kp + ki * TS * z / (z - 1) + kd / TS * (z - 1) / z


def diag(entries):
    """A block-diagonal state space of SISO transfer functions (appended,
    no MIMO tf conversion needed)."""
    return control.append(*[control.ss(e) for e in entries])


def grid(points=4000):
    hi = np.pi / TS
    lo = hi * 1e-4
    return lo * (hi / lo) ** (np.arange(points) / (points - 1))


def grid_margins(li):
    """Gain margin (the phase crossover nearest |L| = 1 in log) and phase
    margin (the gain crossover of smallest |PM|) on a fine uniform grid."""
    w = np.linspace(1e-4, np.pi / TS, 400001)
    big = np.asarray(li(np.exp(1j * w * TS))).ravel()
    gm, pm = None, None
    for j in np.where(np.diff(np.sign(big.imag)) != 0)[0]:
        f = big[j].imag / (big[j].imag - big[j + 1].imag)
        v = big[j] + f * (big[j + 1] - big[j])
        if v.real < 0:
            g = 1.0 / abs(v)
            if gm is None or abs(np.log(g)) < abs(np.log(gm)):
                gm = g
    mag = np.abs(big)
    for j in np.where(np.diff(np.sign(mag - 1.0)) != 0)[0]:
        f = (mag[j] - 1.0) / (mag[j] - mag[j + 1])
        v = big[j] + f * (big[j + 1] - big[j])
        p = 180.0 + np.degrees(np.angle(v))
        p = p - 360.0 if p > 180.0 else p
        if pm is None or abs(p) < abs(pm):
            pm = p
    return gm, pm


CROSS = [[0.0, -5.0], [2.0, 0.0]]


def full_controller():
    a, b, c, d = PLANTS["two_carts"]
    g = control.c2d(control.ss(a, b, c, d), TS, "zoh")
    k = diag([pid(*p) for p in PIDS["two_carts"]]) + np.array(CROSS)
    out = [line("two_carts_full_rho", [max(abs(control.poles(control.feedback(g * k, np.eye(2)))))])]
    for i in range(2):
        e = np.eye(2)
        e[i, i] = 0.0
        li = control.feedback(k * g, e)[i, i]
        gm, pm = grid_margins(li)
        dm, dgm, dpm = control.disk_margins(li, grid(), skew=0.0)
        out.append(line(f"two_carts_full_axis{i}_margins", [gm, pm, dm, dpm]))
        out.append(line(f"two_carts_full_axis{i}_l", [v for w in OMEGA for v in
                        (complex(li(np.exp(1j * w * TS))).real, complex(li(np.exp(1j * w * TS))).imag)]))
    return out


def main():
    lines = []
    for name, (a, b, c, d) in PLANTS.items():
        g = control.c2d(control.ss(a, b, c, d), TS, "zoh")
        k = b.shape[1]
        cs = [pid(*p) for p in PIDS[name]]
        cl = control.feedback(g * diag(cs), np.eye(k))
        lines.append(line(f"{name}_rho", [max(abs(control.poles(cl)))]))
        for i in range(k):
            others = [cs[j] if j != i else control.tf([0.0], [1.0], TS) for j in range(k)]
            t = control.feedback(g, diag(others))
            li = control.ss(cs[i]) * t[i, i]
            gm, pm = grid_margins(li)
            dm, dgm, dpm = control.disk_margins(li, grid(), skew=0.0)
            lines.append(line(f"{name}_axis{i}_margins", [gm, pm, dm, dpm]))
            lines.append(line(f"{name}_axis{i}_l", [v for w in OMEGA for v in
                               (complex(li(np.exp(1j * w * TS))).real, complex(li(np.exp(1j * w * TS))).imag)]))
        sv = []
        for w in OMEGA:
            z = np.exp(1j * w * TS)
            gw = np.array(g(z)).reshape(k, k)
            cw = np.diag([complex(ci(z)) for ci in cs])
            s = np.linalg.inv(np.eye(k) + gw @ cw)
            for m in (gw, s, np.eye(k) - s):
                sv.extend(np.linalg.svd(m, compute_uv=False))
        lines.append(line(f"{name}_sv", sv))
    lines.extend(full_controller())
    out = Path(__file__).resolve().parents[1] / "crates/fbilc/tests/data/mimo_analysis_reference.txt"
    out.write_text("\n".join(lines) + "\n")
    print(f"wrote {out} ({len(lines)} vectors)")


if __name__ == "__main__":
    main()
