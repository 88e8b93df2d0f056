"""Writes configs/examples/ilc2-benchmark.csv: the reference of
IterativeLearningControl2.jl's benchmark (its test/runtests.jl),
r(t) = funnysin(t) = sign(sin t) ((|sin t| + 0.01)^0.2 - 0.01^0.2) on
t = 0:Ts:3 pi with Ts = 0.02 s (472 samples, the last at 9.42 s). numpy only:

    python3 tools/ilc2_benchmark.py
"""
from pathlib import Path

import numpy as np

TS = 0.02


def funnysin(x):
    s = np.sin(x)
    return np.sign(s) * ((np.abs(s) + 0.01) ** 0.2 - 0.01 ** 0.2)


def main():
    t = np.arange(0, int(np.floor(3 * np.pi / TS)) + 1) * TS
    out = Path(__file__).resolve().parents[1] / "configs/examples/ilc2-benchmark.csv"
    rows = ["t,y_d"] + [f"{float(ti)!r},{float(yi)!r}" for ti, yi in zip(t.round(10), funnysin(t))]
    out.write_text("\n".join(rows) + "\n")
    print(f"wrote {out} ({len(t)} samples)")


if __name__ == "__main__":
    main()
