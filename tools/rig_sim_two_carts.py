#!/usr/bin/env python3
"""One trial of configs/examples/two-carts.toml's actual plant, for the rig.

An independent simulation (scipy's ZOH, the PIDs (2.5) written out) of the
plant the learner does not know: cart 1 20 % heavier and the spring 25 %
stiffer than the model, optionally with `--gain` times the input gain, under
the PIDs acting on the measured outputs (seeded Gaussian sensor noise
`--noise-std` per output). It reads the rig's next feedforward and writes a
trial log `t,y_x1,y_x2` for `fbilc learn`, and prints the true RMSE.

    fbilc init --config configs/examples/two-carts.toml --state st
    for k in $(seq 0 64); do
      python3 tools/rig_sim_two_carts.py trial_$k.csv st/next_u_ff.csv $k \\
          --reference configs/examples/two-carts-reference.csv
      fbilc learn --state st --trial trial_$k.csv
    done

Needs numpy and scipy; fbilc itself never does.
"""

import argparse

import numpy as np
from scipy.signal import cont2discrete

A = np.array([[0, 1, 0, 0],
              [-2.0833333333333335, -0.08333333333333333, 2.0833333333333335, 0],
              [0, 0, 0, 1],
              [5, 0, -5, -0.2]])
B = np.array([[0, 0], [0.8333333333333334, 0], [0, 0], [0, 2]])
C = np.array([[1, 0, 0, 0], [0, 0, 1, 0.0]])
TS = 0.01
KP, KI, KD = [20.0, 10.0], [5.0, 2.0], [4.0, 2.0]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("log")
    ap.add_argument("feedforward")
    ap.add_argument("trial", type=int)
    ap.add_argument("--reference", default="configs/examples/two-carts-reference.csv")
    ap.add_argument("--gain", type=float, default=1.0)
    ap.add_argument("--noise-std", type=float, nargs=2, default=[2e-3, 4e-3])
    ap.add_argument("--seed", type=int, default=1000)
    a = ap.parse_args()
    ad, bd, *_ = cont2discrete((A, a.gain * B, C, np.zeros((2, 2))), TS, method="zoh")
    ref = np.loadtxt(a.reference, delimiter=",", skiprows=1)
    t, yd = ref[:, 0], ref[:, 1:]
    lines = [l for l in open(a.feedforward) if not l.startswith("#")]
    uff = np.loadtxt(lines[1:], delimiter=",")[:, 1:]
    rng = np.random.default_rng(a.seed + a.trial)
    sig = np.array(a.noise_std)
    x, s, pe = np.zeros(4), np.zeros(2), np.zeros(2)
    ym_all, y_all = [], []
    for i in range(len(t)):
        y = C @ x
        ym = y + sig * rng.standard_normal(2)
        e = yd[i] - ym
        s += e
        ufb = np.array([KP[j] * e[j] + KI[j] * TS * s[j] + KD[j] / TS * (e[j] - pe[j])
                        for j in range(2)])
        pe = e
        u = ufb + uff[min(i, len(uff) - 1)]
        ym_all.append(ym)
        y_all.append(y)
        x = ad @ x + bd @ u
    ym_all, y_all = np.array(ym_all), np.array(y_all)
    with open(a.log, "w") as f:
        f.write("t,y_x1,y_x2\n")
        for i in range(len(t)):
            f.write(f"{t[i]:.2f},{float(ym_all[i, 0])!r},{float(ym_all[i, 1])!r}\n")
    print(np.sqrt(np.mean((yd - y_all) ** 2)))


if __name__ == "__main__":
    main()
