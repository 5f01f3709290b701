"""Online stiffness identification (octarm_mj.control.adaptation).

Against independent references: the plant's true stiffness (the estimate must converge
to it), the paper's law on the same task (which diverges or misses), and the settings'
validation.
"""

from __future__ import annotations

import numpy as np
import pytest
from _hold import Q0, X_GOAL, P, hold

from octarm_mj import ArmParams, Gains, HoldPose, TaskSpaceController
from octarm_mj.control.adaptation import AdaptationGains, StiffnessAdaptation


def _hold(model: ArmParams, adaptation: AdaptationGains | None, duration: float = 5.0):
    return hold(model, posture_gain=10.0, duration=duration, snr_db=60.0, adaptation=adaptation)


@pytest.mark.episode
@pytest.mark.parametrize("factor", [1.2, 0.8])
def test_estimate_converges_to_the_plant(factor):
    """Model stiffness x factor: the bending estimates converge to 1/factor (the plant
    relative to the model), the goal is held, and the paper's law on the same task fails.

    Backs the README (Robustness, "What it identifies"): on the analytic plant the bending
    estimates converge to within 0.05 % of the plant's.
    """
    model = P.scaled(bending_stiffness=factor, axial_stiffness=factor)
    log, c = _hold(model, AdaptationGains())
    assert log.status == "ok", log.message
    rho = c.adaptation.rho  # type: ignore[union-attr]
    # All three sections are bent (k = 1, 1, 0.5 1/m): their bending is excited. Measured
    # max |rho factor - 1| = 0.047 % (x0.8, section 1; 0.012 % at x1.2) after 5 s at 60 dB,
    # seed 0; asserted at the README's 0.05 % (a thin margin: the run is deterministic).
    np.testing.assert_allclose(rho[0], 1.0 / factor, rtol=5e-4)
    # The lengths stay near rest (axial barely excited): the estimate stays in bounds.
    assert np.all((rho[1] >= 0.5) & (rho[1] <= 1.5))
    e = np.linalg.norm(log.e_true[:, :2], axis=1)
    assert e[-1] < 2e-3  # measured 0.30 / 0.98 mm at 60 dB (0.84 mm with an exact model)
    plain, _ = _hold(model, None)
    # The paper's law: x1.2 diverges, x0.8 ends 8.4 mm off.
    assert plain.status == "diverged" or np.linalg.norm(plain.e_true[-1][:2]) > 5e-3


def test_readme_defaults():
    """README (Robustness, "The remedy adopted"): gamma = 15 1/s, rho_hat in [0.5, 1.5],
    the conservative start rho_hat(0) = 0.8; and the estimate starts there."""
    g = AdaptationGains()
    assert (g.rate, g.lo, g.hi, g.prior) == (15.0, 0.5, 1.5, 0.8)
    np.testing.assert_array_equal(StiffnessAdaptation(P.arrays, g).rho, np.full((2, 3), 0.8))


def test_freeze_keeps_only_the_chosen_parameters():
    ad = StiffnessAdaptation(P.arrays, AdaptationGains(rate=50.0))
    ad.freeze(keep=((0, 2),))
    rho0 = ad.rho.copy()
    q = Q0.copy()
    rng = np.random.default_rng(0)
    for k in range(100):
        obs = np.concatenate([np.zeros(6), rng.normal(size=6), np.zeros(6)])
        ad.update(k * 1e-3, q, obs)
        ad.applied(np.zeros(6))
    changed = ad.rho != rho0
    assert changed[0, 2] and changed.sum() == 1


def test_estimate_stays_in_its_bounds():
    g = AdaptationGains(rate=1000.0, lo=0.7, hi=1.3, prior=1.0)
    ad = StiffnessAdaptation(P.arrays, g)
    q = Q0.copy()
    q[:3] += 0.05
    for k in range(200):
        # A huge constant "residual" drives every estimate to a bound.
        obs = np.concatenate([np.zeros(6), 1e3 * np.ones(6), np.zeros(6)])
        ad.update(k * 1e-3, q, obs)
    assert np.all((ad.rho >= 0.7 - 1e-12) & (ad.rho <= 1.3 + 1e-12))
    assert np.any(np.isclose(ad.rho, 0.7)) or np.any(np.isclose(ad.rho, 1.3))


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"rate": -1.0}, "rate"),
        ({"observer_gain": float("nan")}, "observer_gain"),
        ({"prior": 2.0}, "prior"),
        ({"lo": 0.0}, "lo"),
        ({"force_scale": (1.0,)}, "force_scale"),
        ({"force_scale": (1.0, -1.0)}, "force_scale"),
        ({"eps": True}, "eps"),
    ],
)
def test_bad_settings_name_themselves(kwargs, needle):
    with pytest.raises(ValueError, match=needle):
        AdaptationGains(**kwargs)


def test_controller_refuses_bad_adaptation():
    with pytest.raises(ValueError, match="AdaptationGains"):
        TaskSpaceController(P, Gains(), HoldPose(X_GOAL), adaptation=1.0)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="lookahead"):
        TaskSpaceController(P, Gains(), HoldPose(X_GOAL), adaptation=AdaptationGains(), lookahead=5e-4)
