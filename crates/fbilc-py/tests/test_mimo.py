"""Several axes from Python (issue 28): a MIMO state space from arrays and
from python-control, its ZOH against scipy, the lifted model against the
simulation, MIMO NOILC on both backends against a plain numpy block-lifted
NOILC, and Algorithm 2 per axis against numpy's least squares."""

import control
import numpy as np
import pytest
from scipy import signal

import fbilc

TS = 0.05
A = np.array([[0, 1, 0, 0], [-2, -0.1, 2, 0], [0, 0, 0, 1], [4, 0, -4, -0.2]], float)
B = np.array([[0, 0], [1, 0], [0, 0], [0, 2]], float)
C = np.array([[1, 0, 0, 0], [0, 0, 1, 0]], float)
PIDS = [(20.0, 5.0, 2.0), (10.0, 2.0, 1.0)]
N = 80


def plant():
    return fbilc.c2d(fbilc.ss(A, B, C, 0.0), TS)


def reference():
    t = np.arange(N + 1) / N
    s = t * t * (3 - 2 * t)
    return np.column_stack([0.5 * s, -0.3 * s])


def numpy_loop(ad, bd, cd, y_d, u_ff):
    """The decentralised PID (2.5) loop sample by sample."""
    x = np.zeros(ad.shape[0])
    acc = np.zeros(2)
    prev = np.zeros(2)
    es = []
    for t in range(y_d.shape[0]):
        e = y_d[t] - cd @ x
        acc += e
        u = u_ff[min(t, u_ff.shape[0] - 1)] + np.array(
            [kp * e[i] + ki * TS * acc[i] + kd * (e[i] - prev[i]) / TS for i, (kp, ki, kd) in enumerate(PIDS)])
        prev = e
        es.append(e)
        x = ad @ x + bd @ u
    return np.array(es)


def test_a_mimo_state_space_is_scipys_zoh_and_python_controls():
    p = plant()
    assert (p.ninputs, p.noutputs, p.nstates) == (2, 2, 4)
    ad, bd, *_ = signal.cont2discrete((A, B, C, np.zeros((2, 2))), TS, method="zoh")
    np.testing.assert_allclose(p.A, ad, atol=1e-12)
    np.testing.assert_allclose(p.B, bd, atol=1e-12)
    q = fbilc.c2d(fbilc.from_control(control.ss(A, B, C, np.zeros((2, 2)))), TS)
    np.testing.assert_allclose(q.B, bd, atol=1e-12)
    # A python-control transfer matrix is realised minimally: same response.
    num = [[[1, 0.2, 4], [4]], [[4], [2, 0.2, 4]]]
    den = [[[1, 0.3, 6.02, 0.8, 0]] * 2] * 2
    g = fbilc.c2d(fbilc.from_control(control.tf(num, den)), TS)
    assert g.nstates == 4
    u = np.column_stack([np.sin(0.3 * np.arange(50)), np.cos(0.2 * np.arange(50))])
    np.testing.assert_allclose(g.simulate(u), p.simulate(u), atol=1e-9)


def test_mimo_noilc_on_both_backends_equals_numpy():
    p = plant()
    lp = fbilc.DecentralisedLoop(p, PIDS)
    assert max(abs(z) for z in lp.poles()) < 1
    g = lp.lifted(N)
    assert g.shape == (2 * N, 2 * N)
    y_d = reference()
    u = np.column_stack([np.sin(0.1 * np.arange(N)), np.cos(0.3 * np.arange(N))])
    # The lifted model is the simulation (zero reference, feedforward only).
    y = lp.simulate(np.zeros((N + 1, 2)), u)["y"]
    np.testing.assert_allclose(g @ u.ravel(), y[1:].ravel(), atol=1e-12)
    q, r, s = [1.0, 2.0], [1e-3, 2e-3], [0.0, 1e-4]
    m = g.T @ (np.tile(q, N)[:, None] * g) + np.diag(np.tile(r, N) + np.tile(s, N))
    ad, bd, cd = p.A, p.B, p.C
    want, uu = [], np.zeros(2 * N)
    for k in range(6):
        e = numpy_loop(ad, bd, cd, y_d, uu.reshape(N, 2))
        want.append(np.sqrt(np.sum(e * e) / e.size))
        uu = uu + np.linalg.solve(m, g.T @ (np.tile(q, N) * e[1:].ravel()) - np.tile(s, N) * uu)
    for backend in ("dense", "riccati"):
        learner = fbilc.MimoNoilc(lp, N, q, r, s, backend=backend)
        assert learner.backend == backend
        np.testing.assert_allclose(fbilc.run_mimo_ilc(lp, learner, y_d, 5), want, rtol=1e-9)


def block_diag(blocks):
    n, c, _ = blocks.shape
    out = np.zeros((n * c, n * c))
    for t in range(n):
        out[t * c:(t + 1) * c, t * c:(t + 1) * c] = blocks[t]
    return out


def test_matrix_and_per_sample_weights_equal_numpys_block_lifted_noilc():
    """q a (N, 2, 2) array (zero over a settling window, then coupled), r one
    coupled matrix, s a number: both backends equal numpy's NOILC with the
    block-diagonal lifted weights."""
    p = plant()
    lp = fbilc.DecentralisedLoop(p, PIDS)
    g = lp.lifted(N)
    y_d = reference()
    t = np.arange(N)
    wq = np.where(t < 10, 0.0, 1.0 + 0.5 * np.sin(0.2 * t))
    q = wq[:, None, None] * np.array([[1.0, 0.3], [0.3, 2.0]])
    r = np.array([[1e-3, 4e-4], [4e-4, 2e-3]])
    s = 1e-5
    qb = block_diag(q)
    rb = block_diag(np.repeat(r[None], N, axis=0))
    sb = s * np.eye(2 * N)
    m = g.T @ qb @ g + rb + sb
    want, uu = [], np.zeros(2 * N)
    for k in range(6):
        e = numpy_loop(p.A, p.B, p.C, y_d, uu.reshape(N, 2))
        want.append(np.sqrt(np.sum(e * e) / e.size))
        uu = uu + np.linalg.solve(m, g.T @ qb @ e[1:].ravel() - sb @ uu)
    for backend in ("dense", "riccati"):
        learner = fbilc.MimoNoilc(lp, N, q, r, s, backend=backend)
        np.testing.assert_allclose(fbilc.run_mimo_ilc(lp, learner, y_d, 5), want, rtol=1e-9)
    with pytest.raises(ValueError, match="not symmetric"):
        fbilc.MimoNoilc(lp, N, [[1, 0.2], [0.1, 1]], r, s)
    with pytest.raises(ValueError, match="N = 80, 3 were given"):
        fbilc.MimoNoilc(lp, N, q[:3], r, s)
    with pytest.raises(ValueError, match="shape"):
        fbilc.MimoNoilc(lp, N, np.ones((2, 3)), r, s)


def test_algorithm_2_per_axis_is_numpys_least_squares():
    p = plant()
    lp = fbilc.DecentralisedLoop(p, PIDS)
    rec = lp.simulate(reference(), np.zeros((N, 2)))
    gains, radius = fbilc.fit_decentralised(p, rec["u"], rec["e"])
    for i in range(2):
        e = rec["e"][:, i]
        phi = np.column_stack([e, TS * np.cumsum(e), np.diff(e, prepend=0.0) / TS])[1:]
        theta = np.linalg.lstsq(phi, rec["u"][1:, i], rcond=None)[0]
        np.testing.assert_allclose(gains[i], theta, rtol=1e-9, atol=1e-9)
    assert radius > 0
    with pytest.raises(ValueError, match="one PID per axis"):
        fbilc.DecentralisedLoop(p, PIDS[:1])
    with pytest.raises(ValueError, match="backend"):
        fbilc.MimoNoilc(lp, N, [1, 1], [1, 1], [0, 0], backend="fast")


def test_a_full_controller_from_python_control_runs_the_pid_loop():
    """The PIDs as one python-control MIMO system (the PID (2.5) as
    kp + ki Ts z / (z - 1) + kd / Ts (z - 1) / z per axis, appended) give the
    PID loop's trial to 1e-9; a coupled controller changes it."""
    z = control.tf([1.0, 0.0], [1.0], TS)
    pids = [kp + ki * TS * z / (z - 1) + kd / TS * (z - 1) / z for kp, ki, kd in PIDS]
    k = control.append(*[control.ss(c) for c in pids])
    y_d = reference()
    u_ff = np.zeros((N, 2))
    want = fbilc.DecentralisedLoop(plant(), PIDS).simulate(y_d, u_ff)
    got = fbilc.DecentralisedLoop(plant(), fbilc.from_control(k)).simulate(y_d, u_ff)
    for key in ("y", "e", "u"):
        assert np.max(np.abs(got[key] - want[key])) < 1e-9 * max(1.0, np.max(np.abs(want[key])))
    coupled = k + np.array([[0.0, -5.0], [2.0, 0.0]])
    other = fbilc.DecentralisedLoop(plant(), fbilc.from_control(coupled)).simulate(y_d, u_ff)
    assert np.max(np.abs(other["y"] - want["y"])) > 1e-3
    with pytest.raises(ValueError, match="expected one \\(kp, ki, kd\\) per axis"):
        fbilc.DecentralisedLoop(plant(), "pid")
