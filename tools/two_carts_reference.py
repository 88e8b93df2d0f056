"""The reference of configs/examples/two-carts.toml: two carts on a spring
moved in opposite directions by smooth (quintic, rest-to-rest) moves, one
column per output (header t,x1,x2), 10 s at Ts = 0.01 s. Run by hand:

    python3 tools/two_carts_reference.py
"""
from pathlib import Path

TS = 0.01
N = 1000


def quintic(t, t0, t1, a, b):
    """A rest-to-rest move from a at t0 to b at t1 (zero velocity and
    acceleration at both ends)."""
    if t <= t0:
        return a
    if t >= t1:
        return b
    s = (t - t0) / (t1 - t0)
    return a + (b - a) * s ** 3 * (10 - 15 * s + 6 * s * s)


def main():
    rows = ["t,x1,x2"]
    for k in range(N + 1):
        t = k * TS
        x1 = quintic(t, 0.5, 3.0, 0.0, 0.5) if t < 5.0 else quintic(t, 6.0, 8.5, 0.5, 0.0)
        x2 = quintic(t, 1.0, 3.5, 0.0, -0.3) if t < 5.5 else quintic(t, 5.5, 8.0, -0.3, 0.2)
        rows.append(f"{t:.2f},{x1:.12g},{x2:.12g}")
    out = Path(__file__).resolve().parents[1] / "configs/examples/two-carts-reference.csv"
    out.write_text("\n".join(rows) + "\n")
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
