"""The generalized-momentum disturbance observer (octarm_mj.observer).

Against independent references: the discrete observer's closed-form step response, the
exact model-mismatch force d = n_model - n_plant on the analytic plant, and the measured
closed-loop behaviour with and without it under a stiffness mismatch.
"""

from __future__ import annotations

import numpy as np
import pytest
from _hold import Q0, X_GOAL, P, hold

from octarm_mj import ArmParams, Gains, HoldPose, TaskSpaceController
from octarm_mj.dynamics import bending_force, extension_force
from octarm_mj.observer import MomentumObserver, ObserverGains


@pytest.mark.parametrize("gain", [40.0, (100.0, 100.0, 100.0, 0.0, 5.0, 40.0)])
def test_discrete_step_response_is_closed_form(gain):
    """p_dot = tau + h + d with constant d: r_k = d (1 - (1 - K_O T)^k) exactly, row by row."""
    rng = np.random.default_rng(0)
    d = rng.normal(size=6)
    ko, T = np.broadcast_to(np.asarray(gain), (6,)), 1e-3
    ob = MomentumObserver(ObserverGains(gain, None))
    p = rng.normal(size=6)
    for k in range(200):
        tau, h = rng.normal(size=6), rng.normal(size=6)
        r = ob.update(k * T, p, h, np.zeros(6))
        np.testing.assert_allclose(r, d * (1 - (1 - ko * T) ** k), atol=1e-12)
        ob.applied(tau)
        p = p + T * (tau + h + d)  # the exact momentum change over the period


def test_bound_caps_the_estimate_but_not_the_residual():
    ob = MomentumObserver(ObserverGains(500.0, 0.5))
    scale = np.array([1.0, 2.0, 0.0, 0.1, 0.0, 0.0])
    p = np.zeros(6)
    d = np.array([100.0, -100.0, 1.0, 1.0, -1.0, 0.001])
    for k in range(50):
        est = ob.update(k * 1e-3, p, np.zeros(6), scale)
        ob.applied(np.zeros(6))
        p = p + 1e-3 * d
    lim = 0.5 * scale + np.array([2.0, 2.0, 2.0, 0.02, 0.02, 0.02])
    np.testing.assert_allclose(ob.residual, d, rtol=1e-6)  # the residual itself is not capped
    np.testing.assert_allclose(est, np.clip(d, -lim, lim), rtol=1e-6)
    assert ob.n_capped > 0


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"gain": -1.0}, "gain"),
        ({"gain": float("nan")}, "gain"),
        ({"gain": (1.0, 2.0)}, "gain"),
        ({"gain": (1.0,) * 5 + (-1.0,)}, "gain"),
        ({"bound": -0.1}, "bound"),
    ],
)
def test_bad_settings_name_themselves(kwargs, needle):
    with pytest.raises(ValueError, match=needle):
        ObserverGains(**kwargs)


def test_unstable_period_and_time_reversal_are_refused():
    ob = MomentumObserver(ObserverGains(300.0, None))
    ob.update(0.0, np.zeros(6), np.zeros(6), np.zeros(6))
    with pytest.raises(ValueError, match="unstable"):
        ob.update(0.01, np.zeros(6), np.zeros(6), np.zeros(6))  # K_O T = 3
    ob2 = MomentumObserver(ObserverGains(30.0, None))
    ob2.update(1.0, np.zeros(6), np.zeros(6), np.zeros(6))
    with pytest.raises(ValueError, match="backwards"):
        ob2.update(0.5, np.zeros(6), np.zeros(6), np.zeros(6))
    with pytest.raises(ValueError, match="lookahead"):
        TaskSpaceController(P, Gains(), HoldPose(X_GOAL), observer=ObserverGains(), lookahead=5e-4)
    with pytest.raises(ValueError, match="ObserverGains"):
        TaskSpaceController(P, Gains(), HoldPose(X_GOAL), observer=30.0)  # type: ignore[arg-type]
    off = TaskSpaceController(P, Gains(), HoldPose(X_GOAL), observer=ObserverGains((0.0,) * 6))
    assert off.observer is None


def _hold(model: ArmParams, observer: ObserverGains | None, duration: float = 3.0):
    return hold(model, posture_gain=1.0, duration=duration, observer=observer)


def test_matched_model_sees_almost_no_disturbance():
    """Plant = model: the residual is only the 1 kHz hold's discretization error."""
    log, c = _hold(P, ObserverGains(100.0, None), duration=2.0)
    assert log.status == "ok"
    r = c.observer.residual  # type: ignore[union-attr]
    # |r| ~ 3e-4 N and 6e-7 N m^2 measured; the elastic forces are ~10 N and ~0.1 N m^2.
    assert np.all(np.abs(r[:3]) < 2e-3) and np.all(np.abs(r[3:]) < 2e-5)
    assert np.linalg.norm(log.e_true[-1]) < 1e-4


def test_residual_converges_to_the_true_mismatch_force():
    """Model 20 % softer than the plant: at rest r -> n_model - n_plant = -(B + E) dK."""
    model = P.scaled(bending_stiffness=0.8, axial_stiffness=0.8)
    log, c = _hold(model, ObserverGains(100.0, None), duration=3.0)
    assert log.status == "ok"
    q = log.q[-1]
    d_true = (bending_force(model, q) + extension_force(model, q)) - (
        bending_force(P, q) + extension_force(P, q)
    )
    r = c.observer.residual  # type: ignore[union-attr]
    # After 3 s the arm only creeps (|qd| ~ 1e-3) and d changes slowly, so the first-order
    # observer (time constant 10 ms) lags it by little: measured 0.06 % (lengths) and
    # 0.003 % (curvatures) of each row group's size; asserted 0.3 %.
    err = np.abs(r - d_true)
    assert err[:3].max() < 3e-3 * np.abs(d_true[:3]).max()
    assert err[3:].max() < 3e-3 * np.abs(d_true[3:]).max()


@pytest.mark.parametrize("factor", [1.2, 0.8])
def test_observer_removes_the_stiffness_mismatch(factor):
    """The paper's law: a model 20 % too stiff diverges (the null space of eq. (11) has
    no stiffness to hold the negative spring it leaves), one 20 % too soft misses the goal
    by ~2 cm. With a 300 1/s observer both hold the goal to < 1 mm (measured 0.19 mm
    and 0.02 mm)."""
    model = P.scaled(bending_stiffness=factor, axial_stiffness=factor)
    plain, _ = _hold(model, None)
    if factor > 1:
        assert plain.status == "diverged"
    else:
        assert plain.status == "ok" and np.linalg.norm(plain.e_true[-1][:2]) > 0.01
    log, _ = _hold(model, ObserverGains(300.0, None))
    assert log.status == "ok"
    assert np.linalg.norm(log.e_true[-1][:2]) < 1e-3
    assert np.abs(log.q[-1] - Q0).max() < 0.1  # the null space did not run away


@pytest.mark.parametrize("factor", [1.2, 0.8])
def test_paper_scenario_with_stiffness_mismatch_and_observer(factor):
    """The paper's phase 1 (eq. (25), 60 dB, 1 kHz hold) with the model's stiffness off
    by 20 %: without the observer it diverges at 0.12 s (x1.2) or tracks 9.5 cm RMS
    (x0.8); with K_O = 300 1/s it tracks to 0.08 / 0.13 mm RMS (measured over 5-20 s)."""
    from octarm_mj.config import EpisodeConfig, run_episode

    cfg = EpisodeConfig(
        scenario="paper",
        duration=20.5,
        model_bending_scale=factor,
        model_axial_scale=factor,
        observer_gain=300.0,
    )
    m = run_episode(cfg)
    assert m["status"] == "ok", m["message"]
    assert m["tip_rms_error_m"] < 5e-4
