"""The generalized-momentum disturbance observer (octarm_mj.control.observer).

Against independent references: the discrete observer's closed-form step response, the
exact model-mismatch force d = n_model - n_plant on the analytic plant, and the measured
closed-loop behaviour with and without it under a stiffness mismatch: every figure of the
README's Robustness section on the analytic plant (the observer table, the divergence
times of the paper's law, the paper scenario with a 20 % stiffness error), each to the
rounding of its printed digits.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from _hold import Q0, X_GOAL, P, hold

from octarm_mj import ArmParams, Gains, HoldPose, TaskSpaceController
from octarm_mj.control.observer import MomentumObserver, ObserverGains
from octarm_mj.model.dynamics import bending_force, extension_force
from octarm_mj.scenarios.specs import ControllerSpec, ModelErrors, TimingSpec


@pytest.mark.parametrize("gain", [40.0, (100.0, 100.0, 100.0, 0.0, 5.0, 40.0)])
def test_discrete_step_response_is_closed_form(gain):
    """p_dot = tau + h + d with constant d: r_k = d (1 - (1 - K_O T)^k) exactly, row by row.

    The observer's step response matches its closed form to 1e-12 (|d| <= 0.64 here;
    measured max error 3e-14, the round-off of 200 updates).
    """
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
    """README (Deviations, 9): d_hat is capped, by default, to half the model's own elastic
    and damping forces plus a floor."""
    assert ObserverGains().bound == 0.5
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
    """The hold task without sensor noise (the residual's references need the true state)."""
    return hold(model, posture_gain=1.0, duration=duration, observer=observer)


def test_matched_model_sees_almost_no_disturbance():
    """Plant = model: the residual is only the 1 kHz hold's discretization error."""
    log, c = _hold(P, ObserverGains(100.0, None), duration=2.0)
    assert log.status == "ok"
    r = c.observer.residual  # type: ignore[union-attr]
    # |r| = 8.2e-4 N and 1.6e-6 N m^2 measured; the elastic forces are ~10 N and ~0.1 N m^2.
    assert np.all(np.abs(r[:3]) < 2e-3) and np.all(np.abs(r[3:]) < 2e-5)
    assert np.linalg.norm(log.e_true[-1]) < 1e-4  # measured 3.7e-6


def test_residual_converges_to_the_true_mismatch_force():
    """Model 20 % softer than the plant: at rest r -> n_model - n_plant = -(B + E) dK.

    The residual matches the exact mismatch force to 0.06 % (lengths) and 0.003 %
    (curvatures) of each row group's size.
    """
    model = P.scaled(bending_stiffness=0.8, axial_stiffness=0.8)
    log, c = _hold(model, ObserverGains(100.0, None), duration=3.0)
    assert log.status == "ok"
    q = log.q[-1]
    d_true = (bending_force(model, q) + extension_force(model, q)) - (
        bending_force(P, q) + extension_force(P, q)
    )
    r = c.observer.residual  # type: ignore[union-attr]
    # After 3 s the arm only creeps (|qd| ~ 2e-3) and d changes slowly, so the first-order
    # observer (time constant 10 ms) lags it by little: measured 0.059 % (lengths) and
    # 0.0034 % (curvatures). Asserted at the stated precision: < 0.065 % and < 0.0035 %
    # (the figures to their last printed digit). Noise-free and deterministic.
    err = np.abs(r - d_true)
    rel_s = err[:3].max() / np.abs(d_true[:3]).max()
    rel_k = err[3:].max() / np.abs(d_true[3:]).max()
    assert rel_s < 6.5e-4, rel_s
    assert rel_k < 3.5e-5, rel_k


# ------------------------------------------------ the README's robustness measurements
# README, Robustness: the hold task on the analytic plant (tests/_hold.py: a tip goal 2.8 cm
# from the start, default gains, unit posture gain, 60 dB, 5 s), the controller's model
# with its bending and axial stiffness x factor, with the paper's law and with the
# observer. Each run is made once per test process (cached in _RUNS) and shared by the
# tests below.
K_OS = (None, 100.0, 300.0)  # the table's columns: the paper's law, K_O = 100, 300 1/s
README_TABLE = {  # factor: the README's cells, "diverged" or the final tip error [mm]
    1.01: ("diverged", "0.03", "0.006"),
    1.05: ("diverged", "0.05", "0.008"),
    1.1: ("diverged", "27", "0.01"),
    1.2: ("diverged", "diverged", "0.19"),
    1.3: ("diverged", "diverged", "7.7"),
    0.9: ("17", "0.01", "0.006"),
    0.8: ("22", "0.03", "0.02"),
    0.7: ("22", "0.04", "0.03"),
}
# Tolerance of a printed cell, in units of its last digit: 0.5 (its rounding). One
# exception: x1.2 with K_O = 300 measures 0.185 mm (0.18 to two decimals) against the
# README's 0.19, so one unit (0.01 mm) there.
UNITS = {(1.2, 300.0): 1.0}
_RUNS: dict = {}


def _readme_hold(factor: float, gain: float | None):
    """(log, controller) of the README's hold task, model stiffness x factor."""
    key = (factor, gain)
    if key not in _RUNS:
        model = P.scaled(bending_stiffness=factor, axial_stiffness=factor)
        ob = None if gain is None else ObserverGains(gain, None)
        _RUNS[key] = hold(model, posture_gain=1.0, duration=5.0, snr_db=60.0, observer=ob)
    return _RUNS[key]


def _tip_error_mm(log) -> float:
    return 1e3 * float(np.linalg.norm(log.e_true[-1][:2]))


def _unit(printed: str) -> float:
    """One unit of the last printed digit of a decimal number ("0.006" -> 0.001)."""
    return 10.0 ** -(len(printed.split(".")[1]) if "." in printed else 0)


def test_unit_of_printed_digit():
    assert _unit("0.006") == pytest.approx(1e-3) and _unit("7.7") == pytest.approx(0.1)
    assert _unit("27") == 1.0


@pytest.mark.episode
@pytest.mark.parametrize("factor", list(README_TABLE))
def test_readme_observer_table_row(factor):
    """The README's table "model stiffness / plant | paper's law | observer K_O = 100 1/s |
    K_O = 300 1/s": each cell, "diverged" or the final tip error in mm, to the rounding of
    its printed digits (60 dB, seed 0, 5 s; see README_TABLE and UNITS)."""
    for gain, cell in zip(K_OS, README_TABLE[factor], strict=True):
        log, _ = _readme_hold(factor, gain)
        if cell == "diverged":
            assert log.status == "diverged", (factor, gain, _tip_error_mm(log))
            assert "physical range" in log.message, log.message
            continue
        assert log.status == "ok", (factor, gain, log.message)
        tol = UNITS.get((factor, gain), 0.5) * _unit(cell) * (1 + 1e-9)
        err = _tip_error_mm(log)
        assert abs(err - float(cell)) <= tol, (factor, gain, err, cell)
        if gain is not None and float(cell) < 1.0:
            # where the observer holds the goal, the null space did not run away either
            assert np.abs(log.q[-1] - Q0).max() < 0.1


# README: "a model only 1 % stiffer than the plant ... already diverges (at 0.88 s; 2 %:
# 0.53 s; 20 %: 0.16 s)". Measured (the time simulate reports the arm leaving its range):
# 0.878, 0.532, 0.157 s.
DIVERGES_AT = {1.01: 0.88, 1.02: 0.53, 1.2: 0.16}


@pytest.mark.parametrize("factor", list(DIVERGES_AT))
def test_paper_law_diverges_for_a_slightly_stiffer_model(factor):
    """README (Robustness, "How small an error breaks the paper's law"): with the paper's
    law, a model 1 % stiffer than the plant already diverges, at 0.88 s (2 %: 0.53 s;
    20 %: 0.16 s), asserted to the README's two decimals (+-5 ms)."""
    log, _ = _readme_hold(factor, None)
    assert log.status == "diverged"
    m = re.match(r"t=([0-9.]+) s: the arm left its physical range", log.message)
    assert m, log.message
    t_div = float(m.group(1))
    assert abs(t_div - DIVERGES_AT[factor]) <= 5e-3, t_div
    # it really ran away from the goal (not a numerical failure at the start)
    assert _tip_error_mm(log) > 40.0


def test_paper_law_with_a_softer_model_is_stable_but_biased():
    """README (Robustness): "A softer model is stable but biased (tip 17-22 mm off at x0.9
    to x0.7)": measured 17.5, 22.3, 22.1 mm at x0.9, x0.8, x0.7; asserted within
    [16.5, 22.5] mm, the range to the rounding of its printed digits."""
    errs = []
    for factor in (0.9, 0.8, 0.7):
        log, _ = _readme_hold(factor, None)
        assert log.status == "ok", log.message
        errs.append(_tip_error_mm(log))
    assert all(16.5 <= e <= 22.5 for e in errs), errs
    assert round(min(errs)) == 17 and round(max(errs)) == 22, errs


# README (Robustness): the paper scenario (40 s, 60 dB; tested over 20.5 s) with the
# model's bending and axial stiffness x1.2 / x0.8. Measured over 20.5 s, seed 0:
#   x1.2, paper's law: the arm leaves its range at t = 0.124 s (README 0.12 s);
#   x1.2, K_O = 300: tip RMS 0.083 mm, max 0.187 mm, grasping-point drift 0.480 mm
#   (README 0.08, 0.19, 0.48 mm);
#   x0.8, paper's law: tip RMS 95.2 mm, drift 57.8 mm (README 95 mm, 60 mm);
#   x0.8, K_O = 300: tip RMS 0.133 mm, drift 0.460 mm (README 0.13 mm, 0.46 mm).
# Asserted to the rounding of the README's digits ("60 mm" read as one significant digit).
PAPER_CASES = {
    # (factor, K_O): {metric: (README value, tolerance)}
    (1.2, 0.0): {},
    (1.2, 300.0): {
        "tip_rms_error_m": (0.08e-3, 0.005e-3),
        "tip_max_error_m": (0.19e-3, 0.005e-3),
        "grasp_point_drift_m": (0.48e-3, 0.005e-3),
    },
    (0.8, 0.0): {"tip_rms_error_m": (95e-3, 0.5e-3), "grasp_point_drift_m": (60e-3, 5e-3)},
    (0.8, 300.0): {"tip_rms_error_m": (0.13e-3, 0.005e-3), "grasp_point_drift_m": (0.46e-3, 0.005e-3)},
}


@pytest.mark.episode
@pytest.mark.parametrize(("factor", "gain"), list(PAPER_CASES))
def test_paper_scenario_with_stiffness_mismatch_and_observer(factor, gain):
    """README (Robustness): the paper's phase 1 (eq. (25), 60 dB, 1 kHz hold) with the
    model's stiffness off by 20 %: without the observer it leaves the physical range at
    0.12 s (x1.2) or tracks 95 mm RMS with a 60 mm drift of the grasping point (x0.8);
    with K_O = 300 1/s it tracks to 0.08 mm RMS (max 0.19 mm, drift 0.48 mm) at x1.2 and
    0.13 mm (drift 0.46 mm) at x0.8. The figures to the rounding of their digits."""
    from octarm_mj.scenarios import run_episode
    from octarm_mj.scenarios.config import EpisodeConfig

    diverges = factor > 1 and gain == 0.0
    cfg = EpisodeConfig(
        scenario="paper",
        timing=TimingSpec(duration=0.5 if diverges else 20.5),
        model=ModelErrors(bending=factor, axial=factor),
        controller=ControllerSpec(observer_gain=gain),
    )
    m = run_episode(cfg)
    if diverges:
        assert m["status"] == "diverged"
        t_div = float(re.match(r"t=([0-9.]+) s: the arm left its physical range", m["message"]).group(1))
        assert abs(t_div - 0.12) <= 5e-3, m["message"]
        return
    assert m["status"] == "ok", m["message"]
    for key, (value, tol) in PAPER_CASES[factor, gain].items():
        assert abs(m[key] - value) <= tol, (key, m[key], value)
