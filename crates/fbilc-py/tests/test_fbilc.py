"""The Python binding against the CLI's numbers and python-control.

Run by .ci/run in a virtual environment it creates:
    pip install ./crates/fbilc-py pytest control scipy && pytest crates/fbilc-py/tests
"""

import re
from pathlib import Path

import control
import numpy as np
import pytest
from scipy.optimize import brentq

import fbilc

ROOT = Path(__file__).resolve().parents[3]
PAPER = ROOT / "configs" / "paper-nominal.toml"

MOTOR_A = [[0.8187, 0.0, 0.0], [0.4526, 0.9975, 0.0], [0.0023, 0.0100, 1.0]]
MOTOR_B = [0.0, 0.0197, 0.0211]
MOTOR_C = [0.0, 0.0, 1.0]


def motor():
    return fbilc.ss(MOTOR_A, MOTOR_B, MOTOR_C, 0.0, dt=0.01)


def paper_reference():
    t = np.arange(1001) * 0.01
    return 1.25 * t * (10.0 - t)


@pytest.fixture(scope="module")
def summary():
    return fbilc.run_experiment(str(PAPER))


def test_paper_rmse_per_trial_equals_the_cli(summary):
    loop = fbilc.ClosedLoop(motor(), fbilc.Pid(0.2, 0.1, 0.05, 0.01))
    learner = fbilc.Noilc(loop, paper_reference(), Q=1.0, R=0.1, S=0.01, backend="dense")
    # The paper's Algorithm 1 as printed, as configs/paper-nominal.toml pins it.
    res = fbilc.run_ilc(learner, loop, 20, safeguard=False, model="given", noise_gain="constant")
    assert "guard" not in res
    cli = np.array(summary["nominal"]["rmse"])
    assert res["rmse"].shape == (21,)
    np.testing.assert_allclose(res["rmse"], cli, rtol=1e-12, atol=0)
    assert learner.beta() == pytest.approx(summary["nominal"]["beta"], rel=1e-12)
    # beta is counted on either backend (no N x N decomposition).
    fast = fbilc.Noilc(loop, paper_reference(), Q=1.0, R=0.1, S=0.01, backend="riccati")
    assert fast.beta() == pytest.approx(summary["nominal"]["beta"], rel=1e-12)
    lit = fbilc.fit_pid(res["last"].u, res["last"].e, 0.01)
    for g in ("kp", "ki", "kd"):
        assert lit[g] == pytest.approx(summary["learned_pid"]["literal"][g], rel=1e-9)


def test_summary_is_the_documented_contract(summary):
    assert summary["recommended_pid"]["max_pole_radius"] < 1.0
    assert summary["learned_feedforward"]["max_pole_radius"] <= 0.995
    assert summary["tasks"]["varying_yr2"]["learned_2dof"]["rmse_new"] <= 0.01


PLANTS = [
    ([1.0], [1.0, 2.0, 1.0], 0.01),
    ([1.0, 2.0], [1.0, 3.0, 2.0, 0.0], 0.05),
    ([-1.0, 1.0], [1.0, 2.0, 1.0], 0.02),
    ([4.0], [1.0, 0.8, 4.0], 0.05),
]


@pytest.mark.parametrize("num,den,ts", PLANTS)
def test_c2d_markov_poles_margins_equal_python_control(num, den, ts):
    ours = fbilc.c2d(fbilc.tf(num, den), ts)
    ref = control.c2d(control.tf(num, den), ts, method="zoh")
    # Markov parameters (the realisation differs, the impulse response not).
    refss = control.ss(ref)
    a, b, c, d = (np.asarray(m) for m in (refss.A, refss.B, refss.C, refss.D))
    want = [d[0, 0]] + [(c @ np.linalg.matrix_power(a, i - 1) @ b)[0, 0] for i in range(1, 40)]
    np.testing.assert_allclose(ours.markov(40), want, rtol=1e-9, atol=1e-13)
    # A double pole (1/(s+1)^2) is only defined to sqrt(eps) by any solver.
    np.testing.assert_allclose(np.sort_complex(ours.poles()), np.sort_complex(control.poles(ref)),
                               rtol=0, atol=1e-7)
    # Margins of the loop H C with a PI(D), in python-control's order.
    pid = fbilc.Pid(0.5, 0.2, 0.01, ts)
    cn, cd = pid.tf()
    c_z = control.tf(list(cn), [1.0, -1.0, 0.0], ts)
    L = ref * c_z
    gm, pm, sm, wpc, wgc, wms = control.stability_margins(L)
    loop = fbilc.ClosedLoop(ours, pid)
    m = loop.margins()
    # Gain margin and its crossover: python-control to 1e-6.
    if np.isfinite(gm):
        assert m[0] == pytest.approx(gm, rel=1e-6)
        assert m[3] == pytest.approx(wpc, rel=1e-6)
    # Phase margin: python-control's own crossover search is only good to
    # ~1e-4 on some loops (81.4505 vs 81.4383 deg on the third plant), so the
    # reference is an independent root of |L(e^{jwTs})| = 1 (scipy brentq).
    f = lambda w: abs(L(np.exp(1j * w * ts))) - 1.0
    ws = np.logspace(-4, np.log10(np.pi / ts), 4000)
    v = np.array([f(w) for w in ws])
    roots = [brentq(f, ws[i], ws[i + 1], xtol=1e-15) for i in np.nonzero(v[:-1] * v[1:] < 0)[0]]
    pms = [180.0 + np.degrees(np.angle(L(np.exp(1j * w * ts)))) for w in roots]
    k = int(np.argmin(np.abs(pms)))
    assert m[1] == pytest.approx(pms[k], rel=1e-8)
    assert m[4] == pytest.approx(roots[k], rel=1e-8)
    assert m[1] == pytest.approx(pm, rel=1e-3)
    assert m[2] == pytest.approx(sm, rel=1e-3)
    np.testing.assert_allclose(np.sort_complex(loop.poles()),
                               np.sort_complex(control.poles(control.feedback(ref * c_z))),
                               rtol=1e-7, atol=1e-9)


def test_c2d_of_state_space_equals_python_control():
    A = [[0.0, 1.0], [-4.0, -0.8]]
    ours = fbilc.c2d(fbilc.ss(A, [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]]), 0.05)
    ref = control.c2d(control.ss(A, [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]]), 0.05, method="zoh")
    np.testing.assert_allclose(ours.A, ref.A, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(ours.B, ref.B, rtol=1e-12, atol=1e-14)
    assert ours.dt == 0.05


def test_from_control_duck_types_both_kinds():
    g = control.tf([1.0], [1.0, 2.0, 1.0])
    a = fbilc.c2d(fbilc.from_control(g), 0.01)
    b = fbilc.from_control(control.c2d(control.ss(g), 0.01))
    np.testing.assert_allclose(a.markov(30), b.markov(30), rtol=1e-9, atol=1e-14)
    assert fbilc.from_control(control.tf([1.0], [1.0, -0.5], 0.1)).dt == 0.1
    # Several axes: a MimoStateSpace (tests/test_mimo.py).
    two = fbilc.from_control(control.ss(np.eye(2), np.eye(2), np.eye(2), np.zeros((2, 2))))
    assert isinstance(two, fbilc.MimoStateSpace) and (two.ninputs, two.noutputs) == (2, 2)


def test_a_python_callable_rig_matches_the_simulated_plant():
    plant, pid = motor(), fbilc.Pid(0.2, 0.1, 0.05, 0.01)
    loop = fbilc.ClosedLoop(plant, pid)
    y_d = paper_reference()
    A, B, C = np.array(MOTOR_A), np.array(MOTOR_B), np.array(MOTOR_C)
    b0, b1, b2 = pid.tf()[0]

    calls = []

    def rig(u_ff):
        # A drive: the same PID (its difference equation) around the plant.
        calls.append(len(u_ff))
        n = len(u_ff)
        x, y = np.zeros(3), np.zeros(n + 1)
        e1 = e2 = ufb = 0.0
        for t in range(n + 1):
            y[t] = C @ x
            e = y_d[t] - y[t]
            ufb = ufb + b0 * e + b1 * e1 + b2 * e2
            e2, e1 = e1, e
            x = A @ x + B * (u_ff[min(t, n - 1)] + ufb)
        return y

    learner = fbilc.Noilc(loop, y_d, backend="dense")
    sim = fbilc.run_ilc(learner, loop, 20)
    real = fbilc.run_ilc(learner, rig, 20)
    assert calls == [1000] * 21
    np.testing.assert_allclose(real["rmse"], sim["rmse"], rtol=1e-9)
    np.testing.assert_allclose(real["next_u_ff"], sim["next_u_ff"], rtol=1e-9, atol=1e-9)


def test_learned_feedforward_transfers_to_a_longer_reference():
    plant, pid = motor(), fbilc.Pid(0.2, 0.1, 0.05, 0.01)
    loop = fbilc.ClosedLoop(plant, pid)
    res = fbilc.run_ilc(fbilc.Noilc(loop, paper_reference()), loop, 20)
    F = fbilc.fit_feedforward(res["last"], loop)
    assert F.max_pole_radius <= 0.995
    t = np.arange(2001) * 0.01
    new = np.where(t <= 10, 1.25 * t * (10 - t), np.abs(10 * np.sin(0.2 * np.pi * t)))
    alone = loop.simulate(new)
    both = loop.simulate(new, F.apply(new))
    assert both.rmse < 0.01 * alone.rmse


def test_bad_inputs_raise_with_the_library_message():
    with pytest.raises(ValueError, match="invalid D: must be 2 x 2"):
        fbilc.ss(np.eye(2), np.eye(2), np.eye(2), np.zeros((1, 2)), dt=0.1)
    loop = fbilc.ClosedLoop(motor(), fbilc.Pid(0.2, 0.1, 0.05, 0.01))
    y_d = paper_reference()
    y_d[3] = np.nan
    with pytest.raises(ValueError, match="reference y_d: entry 3 is NaN"):
        loop.simulate(y_d)
    with pytest.raises(ValueError, match=re.escape(
            "feedforward u_ff (N values u_ff(0..N-1), or the N + 1 of a trial record): "
            "expected 1000 entries, found 5")):
        loop.simulate(paper_reference(), np.zeros(5))
    with pytest.raises(fbilc.UnstableLoopError):
        bad = fbilc.ClosedLoop(motor(), fbilc.Pid(-5.0, 0.0, 0.0, 0.01))
        fbilc.Noilc(bad, paper_reference())
    with pytest.raises(ValueError, match="sample times differ"):
        fbilc.ClosedLoop(motor(), fbilc.Pid(0.2, 0.1, 0.05, 0.02))
    with pytest.raises(ValueError, match="discretise it"):
        fbilc.ClosedLoop(fbilc.tf([1.0], [1.0, 1.0]), fbilc.Pid(1, 0, 0, 0.01))
    learner = fbilc.Noilc(loop, paper_reference())
    with pytest.raises(ValueError, match="rig output y: expected 1001 entries, found 3"):
        fbilc.run_ilc(learner, lambda u: np.zeros(3), 2)

    def broken(u):
        raise RuntimeError("the drive tripped")

    with pytest.raises(RuntimeError, match="the drive tripped"):
        fbilc.run_ilc(learner, broken, 2)
    with pytest.raises(ValueError, match="backend"):
        fbilc.Noilc(loop, paper_reference(), backend="gpu")
    with pytest.raises(fbilc.FbilcError, match="no-such.toml"):
        fbilc.run_experiment("no-such.toml")


def test_pid_faces():
    pid = fbilc.Pid(0.2, 0.1, 0.05, 0.01)
    num, den = pid.tf()
    np.testing.assert_allclose(num, [0.2 + 0.1 * 0.01 + 5.0, -0.2 - 10.0, 5.0])
    np.testing.assert_allclose(den, [1.0, -1.0])
    assert "u_fb(t)" in pid.difference_equation()


def _first_python_block(path, after=None):
    text = (ROOT / path).read_text()
    if after is not None:
        text = text.split(after, 1)[1]
    return text.split("```python\n", 1)[1].split("```", 1)[0]


def _exec_block(block, name, monkeypatch):
    monkeypatch.chdir(ROOT)
    env = {}
    exec(compile(block, name, "exec"), env)
    return env


def test_the_readme_python_example_runs(monkeypatch):
    env = _exec_block(_first_python_block("README.md", "## From Python"), "README.md", monkeypatch)
    assert env["loop"].stable
    assert env["res"]["rmse"][10] < env["res"]["rmse"][0]
    assert env["summary"]["nominal"]["rmse"][20] == pytest.approx(0.012617527045510037, rel=1e-9)


def test_the_python_guide_example_runs(monkeypatch):
    env = _exec_block(_first_python_block("docs/python.md"), "docs/python.md", monkeypatch)
    assert env["loop"].stable
    assert env["res"]["rmse"][10] < env["res"]["rmse"][0]
    assert env["u_ff_new"].shape == (600,)
    assert env["summary"]["nominal"]["rmse"][20] == pytest.approx(0.012617527045510037, rel=1e-9)
    assert np.all(env["keeps"]["max_abs_u"][1:] <= 2.0 * (1 + 1e-9))


def test_a_limited_drive_and_constrained_learning():
    plant, pid = motor(), fbilc.Pid(0.2, 0.1, 0.05, 0.01)
    loop = fbilc.ClosedLoop(plant, pid, u_min=-3.6, u_max=3.6)
    y_d = paper_reference()
    u_ff = 5.0 * np.sin(np.arange(1000) * 0.02)
    rec = loop.simulate(y_d, u_ff)
    # An independent drive: (2.5) positional, the command clipped, no anti-windup.
    A, B, C = np.array(MOTOR_A), np.array(MOTOR_B), np.array(MOTOR_C)
    x, acc, e1 = np.zeros(3), 0.0, 0.0
    ys, us = [], []
    for t in range(1001):
        y = C @ x
        e = y_d[t] - y
        acc += e
        u = u_ff[min(t, 999)] + 0.2 * e + 0.1 * 0.01 * acc + 0.05 / 0.01 * (e - e1)
        e1 = e
        ua = min(max(u, -3.6), 3.6)
        ys.append(y)
        us.append(ua)
        x = A @ x + B * ua
    np.testing.assert_allclose(rec.u_applied, us, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(rec.y, ys, rtol=1e-12, atol=1e-12)
    assert rec.saturated_fraction > 0.0 and rec.max_abs_u > 3.6
    learner = fbilc.Noilc(loop, y_d, constraints="exact")
    assert learner.constraints == "exact"
    sol = fbilc.run_ilc(learner, loop, 10)
    assert sol["qp_iterations"][0] is None
    assert all(k is not None and k > 0 for k in sol["qp_iterations"][1:])
    assert np.all(sol["max_abs_u"][1:] <= 3.6 * (1 + 1e-9))
    assert np.all(sol["saturated_fraction"][1:] == 0.0)
    with pytest.raises(ValueError, match="invalid u_min: u_min = 1 is not below u_max = 0"):
        fbilc.ClosedLoop(plant, pid, u_min=1.0, u_max=0.0)
    with pytest.raises(ValueError, match="tracking_time: required"):
        fbilc.ClosedLoop(plant, pid, u_min=-1.0, u_max=1.0, anti_windup="back_calculation")
    with pytest.raises(ValueError, match="constraints: \"exact\" keeps the drive's limits, and this loop has none"):
        fbilc.Noilc(fbilc.ClosedLoop(plant, pid), y_d, constraints="exact")


def _same_record(a, b):
    for f in ("y_d", "y", "y_measured", "e", "u_ff", "u_fb", "u", "u_applied", "t"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)


def test_every_record_field_goes_back_where_its_quantity_is_taken():
    plant, pid = motor(), fbilc.Pid(0.2, 0.1, 0.05, 0.01)
    loop = fbilc.ClosedLoop(plant, pid)
    y_d = paper_reference()
    rec = loop.simulate(y_d, 0.3 * np.sin(np.arange(1000) * 0.01))
    n = len(rec) - 1
    assert len(rec.u_ff) == n + 1 and rec.u_ff[n] == rec.u_ff[n - 1]
    # simulate: the record's y_d and its N + 1 feedforward give the record back.
    _same_record(loop.simulate(rec.y_d, rec.u_ff), rec)
    _same_record(loop.simulate(rec.y_d, rec.u_ff[:n]), rec)
    # Noilc: the record's u_ff and e (whole trial), its lifted error, its y_d.
    learner = fbilc.Noilc(loop, rec.y_d)
    nxt = learner.update_trial(rec.u_ff, rec.e)
    np.testing.assert_array_equal(nxt, learner.update_trial(rec.u_ff[:n], rec.e))
    np.testing.assert_array_equal(learner.update(rec.u_ff[: learner.n], rec.lifted_error()),
                                  nxt[: learner.n])
    assert np.isfinite(learner.cost(rec.lifted_error(), nxt[: learner.n], rec.u_ff[: learner.n]))
    # run_ilc: the record's feedforward as u0, its result's next_u_ff and
    # records into simulate again.
    a = fbilc.run_ilc(learner, loop, 2, u0=rec.u_ff)
    b = fbilc.run_ilc(learner, loop, 2, u0=rec.u_ff[:n])
    np.testing.assert_array_equal(a["rmse"], b["rmse"])
    _same_record(loop.simulate(a["last"].y_d, a["last"].u_ff), a["last"])
    assert loop.simulate(y_d, a["next_u_ff"]).rmse < rec.rmse
    # fit_*: u and e of the record, its t for Ts.
    ts = float(rec.t[1] - rec.t[0])
    assert set(fbilc.fit_pid(rec.u, rec.e, ts)) >= {"kp", "ki", "kd"}
    c = fbilc.fit_pid_constrained(plant, a["last"].u, a["last"].e, pid)
    learned = fbilc.ClosedLoop(plant, fbilc.Pid(c["kp"], c["ki"], c["kd"], ts))
    gm, pm, sm, wpc, wgc, _ = learned.margins()
    assert (c["gain_margin"], c["phase_margin_deg"]) == (gm, pm)
    assert c["sensitivity_peak"] == pytest.approx(1.0 / sm, rel=1e-12)
    F = fbilc.fit_feedforward(a["last"], loop)
    u_new = F.apply(rec.y_d)
    assert u_new.shape == (n,)
    assert loop.simulate(rec.y_d, u_new).rmse < rec.rmse


def test_noilc_defaults_are_the_experiment_files(tmp_path):
    # An experiment file without [weights] and Noilc without Q, R, S learn
    # the same: one default, the library's (the paper's 1, 0.1, 0.01).
    cfg = tmp_path / "no-weights.toml"
    cfg.write_text(
        'name = "no-weights"\n'
        '[model]\nkind = "builtin"\nname = "dc_motor_printed_5_3"\n'
        "[pid]\nkp = 0.2\nki = 0.1\nkd = 0.05\n"
        '[reference]\nduration = 10.0\nsegments = [{ start = 0.0, shape = { kind = "parabola", '
        "amplitude = 1.25, period = 10.0 } }]\n"
        "[learning]\ntrials = 4\n"
    )
    cli = fbilc.run_experiment(str(cfg))
    loop = fbilc.ClosedLoop(motor(), fbilc.Pid(0.2, 0.1, 0.05, 0.01))
    ours = fbilc.run_ilc(fbilc.Noilc(loop, paper_reference()), loop, 4)
    np.testing.assert_allclose(ours["rmse"], cli["nominal"]["rmse"], rtol=1e-9)
    paper = fbilc.run_ilc(fbilc.Noilc(loop, paper_reference(), Q=1.0, R=0.1, S=0.01), loop, 4)
    np.testing.assert_array_equal(ours["rmse"], paper["rmse"])


def test_an_input_delay_shifts_the_markov_parameters():
    g = fbilc.c2d(fbilc.tf([1.0], [0.5, 1.0]), 0.01)
    d = fbilc.c2d(fbilc.tf([1.0], [0.5, 1.0], input_delay=0.05), 0.01)
    assert fbilc.tf([1.0], [0.5, 1.0], input_delay=0.05).input_delay == 0.05
    np.testing.assert_allclose(d.markov(30)[5:], g.markov(25), rtol=1e-12, atol=1e-15)
    assert np.all(d.markov(30)[:6] == 0.0)
    zd = fbilc.tf([0.0, 1.0], [1.0, -0.5], dt=0.1, delay_samples=2)
    np.testing.assert_allclose(zd.markov(6), [0, 0, 0, 1.0, 0.5, 0.25], atol=1e-15)
    with pytest.raises(ValueError, match=re.escape(
            "input_delay: 0.055 s is not a whole number (<= 10000) of samples of Ts = 0.01 s")):
        fbilc.c2d(fbilc.tf([1.0], [0.5, 1.0], input_delay=0.055), 0.01)
    with pytest.raises(ValueError, match="input_delay: a discrete model's delay is delay_samples"):
        fbilc.tf([1.0], [1.0, -0.5], dt=0.1, input_delay=0.2)
    with pytest.raises(ValueError, match="input_delay: must be finite and >= 0 seconds, got -1"):
        fbilc.tf([1.0], [0.5, 1.0], input_delay=-1.0)
    with pytest.raises(ValueError, match="delay_samples: a whole number of samples >= 0, got -1"):
        fbilc.tf([1.0], [1.0, -0.5], dt=0.1, delay_samples=-1)
    with pytest.raises(ValueError, match="delay_samples: a whole number of samples >= 0, got 1.5"):
        fbilc.ss([[0.5]], [[1.0]], [[1.0]], dt=0.1, delay_samples=1.5)


def test_a_delayed_plants_feedforward_has_no_ringing_pole_and_helps_a_new_task():
    # The heater of configs/examples/delay.toml: 5 samples of delay.
    plant = fbilc.c2d(fbilc.tf([1.0], [0.5, 1.0], input_delay=0.05), 0.01)
    loop = fbilc.ClosedLoop(plant, fbilc.Pid(0.5, 1.0, 0.0, 0.01))
    t = np.arange(601) * 0.01
    y_d = np.clip(t / 2.0, 0.0, 1.0)
    res = fbilc.run_ilc(fbilc.Noilc(loop, y_d, R=0.01, S=0.0), loop, 15)
    F = fbilc.fit_feedforward(res["last"], loop)
    assert F.min_damping >= 0.2 - 1e-9, F.poles()
    assert all(abs(p) <= 0.995 + 1e-12 for p in F.poles())
    assert F.two_dof_rmse < F.pid_rmse
    # A new task: a slower ramp to another level and back.
    t2 = np.arange(1001) * 0.01
    new = np.interp(t2, [0.0, 3.0, 6.0, 10.0], [0.0, 1.5, 1.5, 0.5])
    u = F.apply(new)
    assert np.max(np.abs(u)) < 5.0 * np.max(np.abs(new))
    assert loop.simulate(new, u).rmse < loop.simulate(new).rmse
    with pytest.raises(ValueError, match='data: expected "auto", "measured" or "reference", got "y"'):
        fbilc.fit_feedforward(res["last"], loop, data="y")


def test_the_guard_names_an_unmodelled_delay_and_corrects_the_plant():
    """The issue-26 loop: the model 1/(s^2 + 2 s + 1), the rig behind 0.2 s of
    delay nobody modelled; the guard (on by default) warns, names the delay,
    corrects the plant from the trials and ends at its best trial."""
    model = fbilc.c2d(fbilc.tf([1.0], [1.0, 2.0, 1.0]), 0.01)
    delayed = fbilc.c2d(fbilc.tf([1.0], [1.0, 2.0, 1.0], input_delay=0.2), 0.01)
    pid = fbilc.Pid(2.0, 1.0, 0.1, 0.01)
    x = np.minimum(np.arange(501) * 0.01 / 3.0, 1.0)
    y_d = x ** 3 * (10 - 15 * x + 6 * x ** 2)
    learner = fbilc.Noilc(fbilc.ClosedLoop(model, pid), y_d, Q=1.0, R=0.01, S=0.0)
    res = fbilc.run_ilc(learner, fbilc.ClosedLoop(delayed, pid), 20)
    g = res["guard"]
    assert g["model_mismatch"][0] is None and g["model_mismatch"][1] > 0.2
    assert "delay" in g["warnings"][0], g["warnings"]
    assert g["identified_model"]["fit"] > 0.999
    assert res["rmse"][-1] <= 1.1 * res["rmse"].min()
    plain = fbilc.run_ilc(learner, fbilc.ClosedLoop(delayed, pid), 20, safeguard=False, model="given", noise_gain="constant")
    assert res["rmse"][-1] < plain["rmse"][-1]
    with pytest.raises(ValueError, match="model: "):
        fbilc.run_ilc(learner, fbilc.ClosedLoop(delayed, pid), 2, model="identified")


def test_identify_plant_from_an_excitation_against_scipy():
    """model = "identified" from Python: fbilc's excitation through a plant
    simulated by scipy (open loop, 3 samples of delay) gives back the plant:
    the delay, an order-2 realisation and its impulse response to 1e-6."""
    from scipy import signal

    num, den, _ = signal.cont2discrete(([1.0], [1.0, 2.0, 1.0]), 0.01, method="zoh")
    num = np.concatenate([np.zeros(3), num.ravel()])  # z^-3
    n = 300
    us, ys = [], []
    for seed in (0, 1):
        u = fbilc.excitation(n + 1, 0.2, seed)
        assert np.all(np.abs(u) == 0.2)
        _, y = signal.dlsim((num, np.concatenate([den, np.zeros(3)]), 0.01), u)
        us.append(u)
        ys.append(y.ravel())
    assert not np.array_equal(us[0], us[1])
    id_ = fbilc.identify_plant(us, ys, 0.01)
    assert (id_["delay_samples"], id_["order"]) == (3, 2)
    p = id_["plant"]
    A, B, C = p.A, p.B, p.C
    h, x = [], B
    for _ in range(n):
        h.append((C @ x).item())
        x = A @ x
    _, truth = signal.dimpulse((num, np.concatenate([den, np.zeros(3)]), 0.01), n=n + 1)
    truth = np.ravel(truth)[1:]
    assert np.max(np.abs(np.array(h) - truth)) <= 1e-6 * np.max(np.abs(truth))
    with pytest.raises(ValueError, match="excitation amplitude: must be finite and above 0"):
        fbilc.excitation(4, -1.0)


def _double_mass(jl=1.0):
    k, c = 100.0, 1.0
    a = [[0.0, 1, 0, 0], [-k, -2 * c, k, c], [0, 0, 0, 1], [k / jl, c / jl, -k / jl, -2 * c / jl]]
    return a, [[0.0], [1.0], [0.0], [0.0]], [[1.0, 0.0, 0.0, 0.0]]


def _markov(sys, n):
    a, b, c, d = (np.atleast_2d(m) for m in control.ssdata(sys))
    out, x = [d[0, 0]], b
    for _ in range(1, n):
        out.append((c @ x)[0, 0])
        x = a @ x
    return np.array(out)


@pytest.mark.parametrize("form,method", [("parallel", "zoh"), ("series", "tustin"), ("standard", "tustin")])
def test_controllers_discretise_as_python_control(form, method):
    ts, (kp, ki, kd, tf) = 0.02, (2.0, 0.8, 0.3, 0.05)
    s = control.tf("s")
    ref = {
        "parallel": kp + ki / s + kd * s / (tf * s + 1),
        "standard": kp * (1 + 1 / (ki * s) + kd * s / (tf * s + 1)),
        "series": kp * (1 + 1 / (ki * s)) * (kd * s + 1) / (tf * s + 1),
    }[form]
    ours = fbilc.Controller.pid_filtered(kp, ki, kd, tf, ts, form=form, discretisation=method)
    want = _markov(control.c2d(control.ss(ref), ts, method=method), 30)
    np.testing.assert_allclose(ours.impulse(30), want, rtol=0, atol=1e-12 * np.abs(want).max())
    lead = fbilc.Controller.tf([4.0, 8.0], [0.05, 1.0], ts)
    want = _markov(control.c2d(control.ss(control.tf([4.0, 8.0], [0.05, 1.0])), ts, "tustin"), 30)
    np.testing.assert_allclose(lead.impulse(30), want, rtol=0, atol=1e-12 * np.abs(want).max())


@pytest.mark.parametrize("injection", ["input", "reference"])
def test_a_continuous_loop_is_python_controls_c2d_of_feedback(injection):
    ts = 0.02
    a, b, c = _double_mass()
    g = control.ss(a, b, c, 0)
    k = control.tf([10.0, 20.0, 10.0], [0.02, 1.0, 0.0])
    loop = fbilc.ClosedLoop(
        fbilc.ss(a, b, c, [[0.0]]),
        fbilc.Controller.pid_filtered(10.0, 1.0, 1.0, 0.02, ts, form="series"),
        feedback="continuous",
        injection=injection,
    )
    path = control.feedback(g, k) if injection == "input" else control.feedback(g * k)
    want = _markov(control.c2d(control.ss(path), ts, method="zoh"), 60)
    n = 59
    a_imp = np.zeros(n)
    a_imp[0] = 1.0
    rec = loop.simulate(np.zeros(n + 1), a_imp)
    np.testing.assert_allclose(rec.y, want, rtol=0, atol=1e-10 * np.abs(want).max())
    with pytest.raises(ValueError, match="feedback"):
        fbilc.ClosedLoop(fbilc.ss(a, b, c, [[0.0]]), fbilc.Pid(1.0, 0.0, 0.0, ts), feedback="continuous")


def test_the_laws_learn_from_python_as_the_cli():
    ts = 0.01
    plant = fbilc.c2d(fbilc.tf([1.0], [1.0, 2.0, 1.0]), ts)
    loop = fbilc.ClosedLoop(plant, fbilc.Pid(2.0, 1.0, 0.1, ts))
    t = np.arange(201) * ts
    y_d = np.clip(t - 0.5, 0.0, 1.0)
    h = fbilc.Heuristic(loop, y_d, l_filter={"kind": "inverse", "gain": 0.8})
    c = h.convergence()
    assert abs(c["lifted_norm"] - 0.2) < 1e-6 and c["monotone"]
    res = fbilc.run_ilc(h, loop, 10)
    assert res["rmse"][-1] < 1e-2 * res["rmse"][0]
    assert res["plant_runs"] == 11
    g = fbilc.run_ilc(fbilc.Gradient(loop, y_d, step=0.5), loop, 5)
    m = fbilc.run_ilc(fbilc.ModelFree(loop, y_d, alpha=0.1, step=0.5), loop, 5)
    np.testing.assert_allclose(m["rmse"], g["rmse"], rtol=1e-9)
    # Every trial, and two rollouts per update (one after each trial).
    assert (g["plant_runs"], m["plant_runs"]) == (6, 18)
    np.testing.assert_allclose(g["error_norm"], g["rmse"] * np.sqrt(201), rtol=1e-12)
    with pytest.raises(ValueError, match="step: required"):
        fbilc._fbilc._Law(loop, y_d, "gradient")


def test_a_filtered_pid_is_fitted_with_its_own_filter_against_numpy():
    # Algorithm 2 over the filtered PIDs with the loop's tf: numpy's least
    # squares on python-control's Tustin c2d of kp + ki/s + kd s/(tf s + 1).
    ts, tf = 0.02, 0.02
    a, b, c = _double_mass()
    loop = fbilc.ClosedLoop(
        fbilc.c2d(fbilc.ss(a, b, c, [[0.0]]), ts),
        fbilc.Controller.pid_filtered(10.0, 1.0, 1.0, tf, ts, form="series"),
    )
    n = 250
    t = np.arange(n + 1)
    y_d = np.clip(t / n * 2.0, 0.0, 1.0)
    rec = loop.simulate(y_d, 20.0 * np.sin(0.07 * t[:n]))
    got = fbilc.fit_pid_loop(loop, rec.u, rec.e)
    assert got["controller"] == "pid_filtered (parallel, tf 0.02, tustin)"
    s = control.tf("s")
    cols = []
    for basis in (control.tf([1.0], [1.0]), 1 / s, s / (tf * s + 1)):
        d = control.c2d(control.ss(basis), ts, method="tustin")
        cols.append(np.convolve(_markov(d, n + 1), rec.e)[: n + 1])
    phi = np.column_stack(cols)[1:]
    theta = np.linalg.lstsq(phi, np.asarray(rec.u)[1:], rcond=None)[0]
    np.testing.assert_allclose([got["kp"], got["ki"], got["kd"]], theta, rtol=1e-8)
    con = fbilc.fit_pid_loop(loop, rec.u, rec.e, constrained=True, gain_margin_min=2.0)
    assert con["max_pole_radius"] <= 0.995
    other = fbilc.ClosedLoop(fbilc.c2d(fbilc.ss(a, b, c, [[0.0]]), ts),
                             fbilc.Controller.tf([5.0, 10.0], [1.0, 20.0], ts))
    with pytest.raises(ValueError, match="only the feedforward is learned"):
        fbilc.fit_pid_loop(other, rec.u, rec.e)
