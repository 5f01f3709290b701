"""Stiffness calibration on the MuJoCo arm before a task (octarm_mj.scenarios.calibration).

Against an independent reference: the plant's true stiffness relative to the model
(1 / the episode's model scale) in the directions the move excites, and the prior where
it excites nothing.
"""

from __future__ import annotations

import numpy as np
import pytest

from octarm_mj.control.adaptation import AdaptationGains, StiffnessAdaptation
from octarm_mj.model.params import ArmParams
from octarm_mj.scenarios.calibration import CALIBRATION_RATE, calibrate_stiffness
from octarm_mj.scenarios.config import EpisodeConfig
from octarm_mj.scenarios.grasp.design import GRASP_GAINS
from octarm_mj.scenarios.specs import ControllerSpec, ModelErrors, NoiseSpec

# A planned-grasp-like start: sections 1-2 bent, the tip section straight.
Q_START = np.array([0.29, 0.28, 0.26, 1.5, -6.0, 0.0])


# A strongly bent start of a close placement (section 2 bent 9.7 1/m, about 160 deg).
Q_BENT = np.array([0.29, 0.29, 0.30, 0.31, 9.74, 0.0])


@pytest.mark.episode
@pytest.mark.parametrize("q_start", [Q_START, Q_BENT], ids=["bent", "strongly_bent"])
@pytest.mark.parametrize("scale", [1.0, 1.2])
def test_calibration_finds_the_plants_bending_stiffness(scale, q_start):
    """Model bending stiffness x scale in section 2: after the 2 s move and 3 s at the
    start, the excited bending estimates match the plant / model ratio (1, 1/scale) and
    the straight tip section stays near the prior (its bending is barely excited: Y = 0 at
    k3 = 0, and only the move's dynamics and the noise bend it)."""
    cfg = EpisodeConfig(
        scenario="grasp", seed=3, model=ModelErrors(bending=(1.0, scale, 1.0)), noise=NoiseSpec(snr_db=60.0)
    )
    cal = calibrate_stiffness(cfg, q_start, gains=GRASP_GAINS, mass_prior=0.85)
    assert cal.status == "ok"
    assert cal.sim_s == pytest.approx(5.0, abs=2e-3)  # 2 s move, 3 s hold
    # Measured within 0.08 % (bent) and 0.26 % (strongly bent) (seed 3, 60 dB; N = 10
    # MuJoCo segments read as constant curvature): asserted at 1 %.
    np.testing.assert_allclose(cal.rho[0, :2], [1.0, 1.0 / scale], rtol=0.01)
    # Measured 0.81-0.88 against the prior 0.8.
    assert abs(cal.rho[0, 2] - AdaptationGains().prior) < 0.1


@pytest.mark.episode
def test_a_via_configuration_identifies_the_bending_the_start_lacks():
    """A start that barely bends section 2 (k2 = 0.15 1/m, as a planned start can) leaves
    its bending estimate poorly identified; passing through a configuration that bends it
    (as a grasp passes its touching configuration) identifies it. Model EI of section 2
    x 0.9: the plant / model ratio is 1.11."""
    cfg = EpisodeConfig(
        scenario="grasp", seed=3, model=ModelErrors(bending=(1.0, 0.9, 1.0)), noise=NoiseSpec(snr_db=60.0)
    )
    start = np.array([0.29, 0.28, 0.26, 1.5, 0.15, 0.0])
    plain = calibrate_stiffness(cfg, start, gains=GRASP_GAINS, mass_prior=0.85)
    via = calibrate_stiffness(
        cfg,
        start,
        gains=GRASP_GAINS,
        mass_prior=0.85,
        via=Q_START,
        via_hold_s=1.5,
        via_move_s=1.5,
        hold_s=2.0,
    )
    assert plain.status == via.status == "ok"
    assert via.sim_s == pytest.approx(7.0, abs=2e-3)  # 2 s, 1.5 s at Q_START, 1.5 s, 2 s
    truth = 1.0 / 0.9
    # Measured (seed 3, 60 dB): 0.95 without the via (14 % low), 1.115 with it (0.4 %).
    assert plain.rho[0, 1] < 0.9 * truth
    assert via.rho[0, 1] == pytest.approx(truth, rel=0.01)


@pytest.mark.episode
def test_calibration_at_the_tasks_rate_runs_off_in_a_strongly_bent_start():
    """Why the calibration identifies at CALIBRATION_RATE (3 1/s), not at the task's
    15 1/s: in the strongly bent start, with an exact model, the estimates at 15 1/s run
    to their bounds (measured 0.51 and 1.49 for sections 1-2's bending) and the run
    diverges; at 3 1/s they settle within 1 % (above)."""
    assert CALIBRATION_RATE == 3.0 and AdaptationGains().rate == 15.0
    cfg = EpisodeConfig(scenario="grasp", seed=3, noise=NoiseSpec(snr_db=60.0))
    cal = calibrate_stiffness(cfg, Q_BENT, gains=GRASP_GAINS, mass_prior=0.85, rate=15.0)
    assert cal.status != "ok" or np.abs(cal.rho[0, :2] - 1.0).max() > 0.3


def test_start_from_clips_and_validates():
    ad = StiffnessAdaptation(ArmParams().arrays, AdaptationGains())
    ad.start_from(np.array([[0.4, 1.0, 2.0], [0.9, 1.1, 1.2]]))
    np.testing.assert_array_equal(ad.rho, [[0.5, 1.0, 1.5], [0.9, 1.1, 1.2]])
    with pytest.raises(ValueError, match="rho must be a finite"):
        ad.start_from(np.ones(6))


def test_calibration_needs_the_identification():
    with pytest.raises(ValueError, match="identification on"):
        calibrate_stiffness(
            EpisodeConfig(scenario="grasp", controller=ControllerSpec(adaptation=False)),
            Q_START,
            gains=GRASP_GAINS,
        )
