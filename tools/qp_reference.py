"""Independent reference for fbilc's constrained NOILC update (issue 13).

The update after trial 0 of the paper's loop (printed (5.3), PID 0.2/0.1/0.05,
Q = I, R = 0.1 I, S = 0.01 I, y_d = 1.25 t (10 - t), Ts = 0.01) under actuator
limits, formulated the way fbilc does NOT: dense lifted matrices (Toeplitz of
the pulse responses of a plain numpy time-domain loop; python-control's
feedback() of this near-marginal loop loses ~1e-6, too much for a 1e-6
check), the feedforward u_ff as the variable, the limits as 2N (+ 2N) dense
inequalities on G_u u_ff + d_u. Solved by cvxpy with
OSQP (eps 1e-10, polished) and with Clarabel; the two must agree to 1e-7
before anything is written.

Writes crates/fbilc/tests/data/qp_<case>.txt: one value of the solution
u_ff(0..N-1) per line, pinned by crates/fbilc/tests/constrained_qp.rs.
Not needed to build, run or test fbilc. Rerun with
    pip install numpy scipy cvxpy && python3 tools/qp_reference.py
"""
import os
import numpy as np
import scipy.linalg as sla
import cvxpy as cp

ts = 0.01
Ap = np.array([[0.8187, 0, 0], [0.4526, 0.9975, 0], [0.0023, 0.0100, 1]])
Bp = np.array([[0.0], [0.0197], [0.0211]])
Cp = np.array([[0, 0, 1.0]])


def simulate(y_d, u_ff, kp=0.2, ki=0.1, kd=0.05):
    """The loop of Fig. 1 in the time domain: y = C x, e = y_d - y, the PID
    (2.5) u_fb = Kp e + Ki Ts sum e + Kd/Ts (e - e_prev), u = u_ff + u_fb,
    x <- A x + B u. Returns (y, u) over t = 0..N."""
    x = np.zeros(3)
    acc, e_prev = 0.0, 0.0
    ys, us = [], []
    for t in range(len(y_d)):
        y = Cp[0] @ x
        e = y_d[t] - y
        acc += e
        u = u_ff[min(t, len(u_ff) - 1)] + kp * e + ki * ts * acc + kd / ts * (e - e_prev)
        e_prev = e
        ys.append(y)
        us.append(u)
        x = Ap @ x + Bp[:, 0] * u
    return np.array(ys), np.array(us)


def problem(duration):
    n = int(round(duration / ts))
    t = np.arange(n + 1) * ts
    y_d = 1.25 * t * (duration - t) * (10.0 / duration) ** 2
    # The loop is linear: columns of G_d, G_u are responses to unit pulses
    # of u_ff with y_d = 0 (Toeplitz, so one pulse at t = 0 gives all).
    pulse = np.zeros(n)
    pulse[0] = 1.0
    y1, u1 = simulate(np.zeros(n + 1), pulse)
    G_d = sla.toeplitz(y1[1:n + 1], np.zeros(n))     # y(1..N) from u_ff(0..N-1)
    G_u = sla.toeplitz(u1[:n], np.zeros(n))          # u(0..N-1) from u_ff(0..N-1)
    y0, u0 = simulate(y_d, np.zeros(n))
    d_u = u0[:n]
    e0 = (y_d - y0)[1:]
    return n, G_d, G_u, d_u, e0


def solve(n, G_d, G_u, d_u, e0, u_min, u_max, rate_max, solver):
    z = cp.Variable(n)
    u = G_u @ z + d_u
    cost = cp.sum_squares(e0 - G_d @ z) + 0.1 * cp.sum_squares(z) + 0.01 * cp.sum_squares(z)
    cons = [u <= u_max, u >= u_min]
    if rate_max is not None:
        du = cp.hstack([u[0:1], u[1:] - u[:-1]])
        cons += [du <= rate_max * ts, du >= -rate_max * ts]
    prob = cp.Problem(cp.Minimize(cost), cons)
    if solver == "OSQP":
        prob.solve(solver=cp.OSQP, eps_abs=1e-10, eps_rel=1e-10, max_iter=2_000_000, polish=True)
    else:
        prob.solve(solver=cp.CLARABEL, tol_gap_abs=1e-12, tol_gap_rel=1e-12, tol_feas=1e-12)
    assert prob.status == "optimal", prob.status
    return z.value


CASES = {
    # name: (duration s, u_min, u_max, rate_max per s)
    "box_n1000": (10.0, -3.6, 3.6, None),
    "rate_n1000": (10.0, -1.0, 3.6, 20.0),
    "box_n2000": (20.0, -1.5, 1.8, None),
}

if __name__ == "__main__":
    out = os.path.join(os.path.dirname(__file__), "..", "crates", "fbilc", "tests", "data")
    os.makedirs(out, exist_ok=True)
    for name, (duration, lo, hi, rate) in CASES.items():
        n, G_d, G_u, d_u, e0 = problem(duration)
        a = solve(n, G_d, G_u, d_u, e0, lo, hi, rate, "OSQP")
        b = solve(n, G_d, G_u, d_u, e0, lo, hi, rate, "CLARABEL")
        rel = np.linalg.norm(a - b) / np.linalg.norm(b)
        u = G_u @ b + d_u
        print(f"{name}: N = {n}, OSQP vs Clarabel {rel:.2e}, max|u| {np.abs(u).max():.6f}, "
              f"active {np.sum(np.isclose(u, hi, atol=1e-7) | np.isclose(u, lo, atol=1e-7))}")
        assert rel < 1e-7, rel
        with open(os.path.join(out, f"qp_{name}.txt"), "w") as f:
            f.write(f"# tools/qp_reference.py case {name}: u_ff(0..N-1), N = {n}, "
                    f"u in [{lo}, {hi}], rate_max {rate}\n")
            for v in b:
                f.write(f"{float(v)!r}\n")
