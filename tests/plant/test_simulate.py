"""Tests of octarm_mj.plant.analytic: awgn sensor noise, the RK4 / ZOH / continuous simulation
loop, divergence handling, determinism and SimLog.save."""

from __future__ import annotations

import math

import numpy as np
import pytest

from octarm_mj.control.controller import Gains, TaskSpaceController
from octarm_mj.control.subtasks import WeightedSubtask
from octarm_mj.control.trajectory import HoldPose, PaperPath
from octarm_mj.model.kinematics import pose
from octarm_mj.model.params import ArmParams
from octarm_mj.plant.analytic import SimLog, rk4_step, simulate
from octarm_mj.plant.common import awgn

P = ArmParams()
# A regular in-range posture reaching the paper's x_d(0) with the tip (rounded
# octarm_mj.paper.nominal_posture) and a start off it (tip error ~1 cm, 0.04 rad).
Q_REF = np.array([0.2772, 0.2428, 0.2422, 0.9421, -0.1067, -0.9712])
Q0 = Q_REF + np.array([0.0, 0.0, 0.0, 0.1, -0.1, 0.15])
ARRAY_FIELDS = [k for k, v in SimLog.__annotations__.items() if v == "np.ndarray"]


def make_ctrl(gains: Gains | None = None, traj=None, sub="weighted") -> TaskSpaceController:
    traj = traj if traj is not None else PaperPath()
    subtask = WeightedSubtask(traj, 3.0, Q_REF, gain=1.0) if sub == "weighted" else None
    return TaskSpaceController(P, gains or Gains.critically_damped(150.0), traj, subtask)


# =========================================================================== awgn
@pytest.mark.parametrize("snr", [10.0, 30.0, 60.0])
def test_awgn_noise_power_per_group(snr):
    rng = np.random.default_rng(501)
    n = 50_000
    # two signals with very different power (like lengths ~0.3 m and curvatures ~1e-3)
    x = np.r_[0.3 + 0.05 * rng.standard_normal(n), 1e-3 * rng.standard_normal(n)]
    y = awgn(x, snr, np.random.default_rng(7), groups=2)
    assert y.shape == x.shape
    noise = (y - x).reshape(2, n)
    sig = x.reshape(2, n)
    target = 10.0 ** (-snr / 10.0)
    for i in range(2):
        ratio = np.mean(noise[i] ** 2) / np.mean(sig[i] ** 2)
        # mean of n squared Gaussians: relative std sqrt(2/n) = 0.63 %; 5 sigma = 3.2 %
        assert ratio == pytest.approx(target, rel=0.035)
        # zero mean: |mean| < 5 sigma / sqrt(n)
        assert abs(noise[i].mean()) < 5 * math.sqrt(target * np.mean(sig[i] ** 2) / n)
    # one group on the same signal: the large part sets the noise of both halves
    y1 = awgn(x, snr, np.random.default_rng(7), groups=1)
    n1 = (y1 - x).reshape(2, n)
    p_all = np.mean(x**2)
    for i in range(2):
        assert np.mean(n1[i] ** 2) / p_all == pytest.approx(target, rel=0.035)


def test_awgn_repeated_calls_on_a_state_vector():
    """As the simulator uses it: q (6,) with groups=2, many calls (fresh noise each call)."""
    rng = np.random.default_rng(502)
    q = Q_REF.copy()
    snr = 40.0
    calls = 4000
    noise = np.array([awgn(q, snr, rng, groups=2) - q for _ in range(calls)])  # (calls, 6)
    target = 10.0 ** (-snr / 10.0)
    for sl in (slice(0, 3), slice(3, 6)):
        ratio = np.mean(noise[:, sl] ** 2) / np.mean(q[sl] ** 2)
        # 3 * 4000 squared Gaussians: relative std sqrt(2/12000) = 1.3 %; 5 sigma = 6.5 %
        assert ratio == pytest.approx(target, rel=0.065)
    # fresh, independent draws: successive calls are uncorrelated (|r| < 5/sqrt(calls))
    r = np.corrcoef(noise[:-1, 0], noise[1:, 0])[0, 1]
    assert abs(r) < 5 / math.sqrt(calls)


def test_awgn_deterministic_and_none():
    x = np.array([0.3, 0.2, 0.25, 1.0, -2.0, 3.0])
    a = awgn(x, 30.0, np.random.default_rng(3), groups=2)
    b = awgn(x, 30.0, np.random.default_rng(3), groups=2)
    c = awgn(x, 30.0, np.random.default_rng(4), groups=2)
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    for snr in (None, math.inf):
        rng = np.random.default_rng(3)
        y = awgn(x, snr, rng)
        assert np.array_equal(y, x) and y is not x
        y[0] = 99.0  # a copy
        assert x[0] == 0.3
        # no random draw consumed
        assert rng.standard_normal() == np.random.default_rng(3).standard_normal()
    z = awgn(np.zeros(6), 20.0, np.random.default_rng(0), groups=2)  # zero power: no noise
    assert np.array_equal(z, np.zeros(6))


@pytest.mark.parametrize("snr", [0.0, -10.0, math.nan])
def test_awgn_rejects_non_positive_snr(snr):
    with pytest.raises(ValueError, match="snr_db"):
        awgn(np.ones(6), snr, np.random.default_rng(0))


def test_awgn_rejects_minus_infinity():
    with pytest.raises(ValueError, match="snr_db"):
        awgn(np.ones(6), -math.inf, np.random.default_rng(0))


def test_awgn_groups_must_divide():
    with pytest.raises(ValueError):
        awgn(np.ones(6), 20.0, np.random.default_rng(0), groups=4)


@pytest.mark.parametrize("groups", [0, -1, -2])
def test_awgn_rejects_non_positive_groups(groups):
    with pytest.raises(ValueError, match="groups"):
        awgn(np.ones(6), 20.0, np.random.default_rng(0), groups=groups)


# =========================================================================== simulate basics
def test_log_contents_no_noise():
    dt = 1e-3
    seen = []
    ctrl = make_ctrl()
    log = simulate(P, ctrl, Q0, duration=0.05, dt=dt, on_step=lambda t, q, qd, c: seen.append(t))
    assert log.status == "ok" and log.message == ""
    n = 51
    assert np.allclose(log.t, np.arange(n) * dt, rtol=0, atol=1e-15)
    for k in ARRAY_FIELDS:
        arr = getattr(log, k)
        assert arr.shape[0] == n, k
        if arr.dtype != bool:
            assert np.all(np.isfinite(arr)), k
    assert np.allclose(seen, log.t, atol=1e-15)  # hook once per control step
    assert np.array_equal(log.q[0], Q0) and np.array_equal(log.qd[0], np.zeros(6))
    assert np.array_equal(log.q_meas, log.q) and np.array_equal(log.qd_meas, log.qd)
    assert np.array_equal(log.e, log.e_true)  # the controller sees the true state
    assert np.all(log.u == 3.0) and not log.singular.any()
    for k in (0, 25, 50):
        assert np.allclose(log.x_tip[k], pose(log.q[k], 3.0), atol=1e-14)
        assert np.allclose(log.x_mid[k], pose(log.q[k], 2.5), atol=1e-14)
        assert np.allclose(log.x_d[k], PaperPath()(log.t[k])[0], atol=1e-15)
    assert ctrl.n_calls == n  # ZOH: one controller call per control step
    assert log.wall_s > 0


def test_zoh_step_is_rk4_with_held_torque():
    ctrl = make_ctrl()
    log = simulate(P, ctrl, Q0, duration=0.003, dt=1e-3, substeps=2)
    for k in range(3):
        q, qd = log.q[k], log.qd[k]
        for _ in range(2):
            q, qd = rk4_step(P, q, qd, log.tau[k], 0.5e-3)
        assert np.array_equal(q, log.q[k + 1]) and np.array_equal(qd, log.qd[k + 1])


def test_zoh_and_continuous_agree_to_first_order_in_dt():
    """Both modes run; the ZOH bias on e is O(dt) (halving dt halves the difference)."""
    hold = HoldPose(tuple(pose(Q_REF)))
    diffs = []
    for dt in (2e-3, 1e-3):
        logs = []
        for cont in (False, True):
            ctrl = make_ctrl(traj=hold, sub=None)
            log = simulate(P, ctrl, Q0, duration=0.3, dt=dt, continuous=cont)
            assert log.status == "ok", log.message
            assert len(log.t) == int(round(0.3 / dt)) + 1
            # converging: critically damped from rest, |e(t)| = |e0| (1 + w t) exp(-w t)
            # = 0.12 |e0| at w t = sqrt(150) 0.3 = 3.7 (ZOH at 2 ms measured 0.19 |e0|)
            assert np.abs(log.e[-1]).max() < 0.25 * np.abs(log.e[0]).max()
            logs.append(log)
        # continuous mode: 4 law evaluations per RK4 step + the logged one
        assert ctrl.n_calls == 5 * (len(log.t) - 1) + 1
        diffs.append(np.abs(logs[0].e - logs[1].e).max())
    # measured 3.1e-3 and 1.6e-3 (ratio 1.93); first order -> ratio 2 +- 15 %
    assert 1.7 < diffs[0] / diffs[1] < 2.3
    assert diffs[1] < 0.1 * np.abs(log.e[0]).max()


def test_task_point_switch_in_hook():
    def hook(t, q, qd, c):
        if t >= 0.02 - 1e-12 and c.u != 2.5:
            c.set_task_point(2.5)
            c.trajectory = HoldPose(tuple(pose(q, 2.5)))

    log = simulate(P, make_ctrl(sub=None), Q0, duration=0.04, dt=1e-3, on_step=hook)
    assert log.status == "ok"
    assert np.all(log.u[:20] == 3.0) and np.all(log.u[20:] == 2.5)
    assert np.allclose(log.x[25], pose(log.q[25], 2.5), atol=1e-14)
    assert np.allclose(log.e_true[25], log.x_d[25] - pose(log.q[25], 2.5), atol=1e-14)


# =========================================================================== noise, determinism
def _noisy(seed, snr=60.0):
    return simulate(P, make_ctrl(), Q0, duration=0.1, dt=1e-3, snr_db=snr, seed=seed)


def test_same_seed_identical_logs():
    a, b, c = _noisy(11), _noisy(11), _noisy(12)
    assert a.status == b.status == c.status == "ok"
    for k in ARRAY_FIELDS:
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    assert not np.array_equal(a.q_meas, c.q_meas)
    assert not np.array_equal(a.q, c.q)  # the noise acts on the plant through the control
    assert np.array_equal(a.q[0], c.q[0])  # same start


def test_simulated_sensor_noise_has_awgn_power_per_signal():
    """Four signals (lengths, curvatures, their rates), each at the requested SNR."""
    snr = 40.0
    log = simulate(P, make_ctrl(), Q0, duration=0.5, dt=1e-3, snr_db=snr, seed=5)
    assert log.status == "ok", log.message
    target = 10.0 ** (-snr / 10.0)
    for true, meas in ((log.q, log.q_meas), (log.qd, log.qd_meas)):
        for sl in (slice(0, 3), slice(3, 6)):
            power = np.mean(true[:, sl] ** 2, axis=1)  # per step, as awgn 'measured'
            ok = power > 0  # qd(0) = 0: no noise on a zero signal
            z = (meas[ok, sl] - true[ok, sl]) / np.sqrt(power[ok] * target)[:, None]
            # z ~ N(0, 1): mean of ~1500 squares has relative std sqrt(2/1500) = 3.7 %;
            # 5 sigma = 18 %
            assert np.mean(z**2) == pytest.approx(1.0, rel=0.18)
    assert np.array_equal(log.qd_meas[0], np.zeros(6))
    # e (controller's view) differs from e_true (true state) under noise
    assert not np.array_equal(log.e, log.e_true)


# =========================================================================== divergence
def test_diverging_run_stops_with_status():
    """Kp = 1e6 (w = 1000 rad/s) held over dt = 10 ms is violently unstable."""
    ctrl = make_ctrl(Gains.critically_damped(1e6), HoldPose(tuple(pose(Q_REF))), sub=None)
    log = simulate(P, ctrl, Q0, duration=2.0, dt=1e-2)
    assert log.status == "diverged"
    assert "physical range" in log.message and log.message.startswith("t=")
    assert len(log.t) < 201
    for k in ARRAY_FIELDS:
        arr = getattr(log, k)
        assert arr.shape[0] == len(log.t), k
        if arr.dtype != bool:
            assert np.all(np.isfinite(arr)), k


def test_diverging_run_paper_gains_coarse_dt():
    """The paper's Kv = 0 under a 20 ms hold: the ZOH delay destabilizes the undamped loop."""
    ctrl = make_ctrl(Gains.paper(), HoldPose(tuple(pose(Q_REF))), sub=None)
    log = simulate(P, ctrl, Q0, duration=20.0, dt=2e-2)
    assert log.status == "diverged", "expected the undamped ZOH loop to diverge"
    assert log.message
    assert 1 <= len(log.t) < 1001
    assert np.all(np.isfinite(log.q)) and np.all(np.isfinite(log.tau))


def test_controller_error_mid_run_is_divergence():
    class BadAfter:
        def __call__(self, t):
            x, v, a = PaperPath()(t)
            return (x * np.nan, v, a) if t > 0.0102 else (x, v, a)

    for cont in (False, True):
        ctrl = make_ctrl(traj=BadAfter(), sub=None)
        log = simulate(P, ctrl, Q0, duration=0.05, dt=1e-3, continuous=cont)
        assert log.status == "diverged"
        assert "non-finite torque" in log.message
        # ZOH: the call at step 11 fails -> rows 0..10; continuous: the RK4 stage of step 10
        # at t = 0.0105 > 0.0102 fails -> rows 0..10 (row 10 logged before the step)
        assert len(log.t) == 11
        assert np.all(np.isfinite(log.tau)) and np.all(np.isfinite(log.e))


# =========================================================================== validation
@pytest.mark.parametrize(
    "kw,pattern",
    [
        (dict(duration=0.0), "duration"),
        (dict(duration=-1.0), "duration"),
        (dict(duration=math.nan), "duration"),
        (dict(duration=math.inf), "duration"),
        (dict(duration="1"), "duration"),
        (dict(duration=None), "duration"),
        (dict(dt=0.0), "dt"),
        (dict(dt=-1e-3), "dt"),
        (dict(dt=math.nan), "dt"),
        (dict(substeps=0), "substeps"),
        (dict(substeps=-2), "substeps"),
        (dict(substeps=1.5), "substeps"),
        (dict(substeps="2"), "substeps"),
        (dict(snr_db=0.0), "snr_db"),
        (dict(snr_db=-20.0), "snr_db"),
        (dict(snr_db=math.nan), "snr_db"),
        (dict(snr_db=-math.inf), "snr_db"),
        (dict(plant="octarm"), "plant"),
        (dict(q0=np.r_[Q0[:5], np.nan]), "q0"),
        (dict(q0=Q0[:5]), "q0"),
        (dict(q0=np.r_[-0.1, Q0[1:]]), "q0"),
        (dict(qd0=np.zeros(5)), "qd0"),
        (dict(qd0=np.r_[np.zeros(5), np.inf]), "qd0"),
    ],
)
def test_simulate_rejects_bad_arguments(kw, pattern):
    args = dict(plant=P, controller=make_ctrl(sub=None), q0=Q0, duration=0.01)
    args.update(kw)
    with pytest.raises(ValueError, match=pattern):
        simulate(args.pop("plant"), args.pop("controller"), args.pop("q0"), **args)


# =========================================================================== save
def test_simlog_save_roundtrip(tmp_path):
    log = _noisy(21)
    log.extra["note"] = "not saved"
    path = tmp_path / "run.npz"
    log.save(str(path))
    assert path.exists()
    with np.load(path) as data:
        assert set(ARRAY_FIELDS) | {"status", "message"} == set(data.files)
        for k in ARRAY_FIELDS:
            assert np.array_equal(data[k], getattr(log, k)), k
        assert str(data["status"]) == "ok" and str(data["message"]) == ""


def test_simlog_save_diverged(tmp_path):
    ctrl = make_ctrl(Gains.critically_damped(1e6), HoldPose(tuple(pose(Q_REF))), sub=None)
    log = simulate(P, ctrl, Q0, duration=0.1, dt=1e-2)
    assert log.status == "diverged"
    log.save(str(tmp_path / "bad.npz"))
    with np.load(tmp_path / "bad.npz") as data:
        assert str(data["status"]) == "diverged"
        assert str(data["message"]) == log.message
        assert data["q"].shape == log.q.shape
