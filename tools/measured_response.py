"""Writes configs/examples/measured-response.csv: the frequency response
f_hz, re, im, radius of the plant a user would measure on the rig of
configs/examples/measured-response.toml (1.3 / (s^2 + 2 s + 1) behind a 30 ms
delay, ZOH-sampled at Ts = 0.01 s), at 60 log-spaced frequencies from 0.05 Hz
to 20 Hz, with an error radius of 5 % of the response plus 1e-4 (a sine-sweep
estimate's confidence disk). Independent of fbilc: scipy only.

    python3 tools/measured_response.py
"""

from pathlib import Path

import numpy as np
from scipy import signal

TS = 0.01
DELAY = 3  # samples
num, den, _ = signal.cont2discrete(([1.3], [1.0, 2.0, 1.0]), TS, method="zoh")
f = np.logspace(np.log10(0.05), np.log10(20.0), 60)
w = 2 * np.pi * f * TS
_, h = signal.freqz(num.ravel(), den, worN=w)
h = h * np.exp(-1j * w * DELAY)
radius = 0.05 * np.abs(h) + 1e-4
out = Path(__file__).resolve().parents[1] / "configs/examples/measured-response.csv"
with out.open("w") as fh:
    fh.write("f_hz,re,im,radius\n")
    for row in zip(f, h.real, h.imag, radius):
        fh.write(",".join(f"{v:.12g}" for v in row) + "\n")
print(f"wrote {out}")
