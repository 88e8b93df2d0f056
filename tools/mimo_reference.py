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
    out = Path(__file__).resolve().parents[1] / "crates/fbilc/tests/data/mimo_reference.txt"
    out.write_text("\n".join(lines) + "\n")
    print(f"wrote {out} ({len(lines)} vectors)")


if __name__ == "__main__":
    main()
