"""Batch identification of masses and stiffnesses (octarm_mj.model.identify).

Against independent references: the analytic plant, whose masses and stiffnesses are
known exactly (the model's scale is the episode's); and the MuJoCo arm, where the
stiffnesses are recovered but the masses are not (a known failure, strict xfail).
"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from octarm_mj.control.trajectory import ConfigPath
from octarm_mj.model.identify import identify_dynamics
from octarm_mj.model.params import ArmParams
from octarm_mj.plant.analytic import simulate
from octarm_mj.plant.mujoco.hardware import qpos_from_q
from octarm_mj.plant.mujoco.loop import run_mujoco
from octarm_mj.plant.mujoco.mjcf import build_mjcf
from octarm_mj.scenarios.base import path_controller
from octarm_mj.scenarios.config import EpisodeConfig
from octarm_mj.scenarios.grasp.design import GRASP_GAINS
from octarm_mj.scenarios.specs import ModelErrors, NoiseSpec

# A planned-grasp-like start: sections 1-2 bent, the tip section straight.
Q_START = np.array([0.29, 0.28, 0.26, 1.5, -6.0, 0.0])
MASS = (1.2, 0.9, 0.8)  # model mass / plant mass per section
BEND, AXIAL = (0.9, 1.1, 0.9), (1.1, 0.9, 1.0)


def _cfg(**kw) -> EpisodeConfig:
    return EpisodeConfig(scenario="grasp", noise=NoiseSpec(None), **kw)


def _controller(cfg: EpisodeConfig):
    path = ConfigPath(tuple(cfg.plant.arm.q_rest), tuple(Q_START), 0.0, 2.0)
    return path_controller(cfg, GRASP_GAINS, path, mass_prior=1.0, posture_gain=30.0)


@pytest.mark.episode
def test_recovers_masses_and_stiffnesses_on_the_analytic_plant():
    """A 2 s move from rest to Q_START and 1 s held, on the analytic plant with every
    model parameter off: the identified ratios times the model's scale are 1 (the plant's
    own). Measured within 0.04 %; asserted at 0.2 % (the ZOH torque against the RK4 plant
    within a step)."""
    cfg = _cfg(model=ModelErrors(mass=MASS, bending=BEND, axial=AXIAL))
    log = simulate(cfg.plant.arm, _controller(cfg), cfg.plant.arm.q_rest, duration=3.0)
    assert log.status == "ok"
    r = identify_dynamics(cfg.model_params(), log.q, log.qd, log.tau, dt=1e-3)
    assert r.windows == 60
    np.testing.assert_allclose(r.mass * MASS, 1.0, atol=2e-3)
    np.testing.assert_allclose(r.bending * BEND, 1.0, atol=2e-3)
    np.testing.assert_allclose(r.axial * AXIAL, 1.0, atol=2e-3)


@pytest.fixture(scope="module")
def mujoco_move():
    """The same move on the MuJoCo arm (N = 10), exact model, no noise."""
    cfg = _cfg()
    model = mujoco.MjModel.from_xml_string(build_mjcf(cfg.plant.arm, 10, "arm"))
    data = mujoco.MjData(model)
    data.qpos[:] = qpos_from_q(model, cfg.plant.arm.q_rest, qpos=data.qpos)
    mujoco.mj_forward(model, data)
    log = run_mujoco(model, data, _controller(cfg), duration=3.0)
    assert log.status == "ok"
    return identify_dynamics(cfg.model_params(), log.q_hat, log.qd_hat, log.tau, dt=1e-3)


@pytest.mark.episode
def test_recovers_the_stiffnesses_on_mujoco(mujoco_move):
    """Stiffness ratios from the constant-curvature estimate of MuJoCo's arm: measured
    within 3.5 % of 1 (worst: section 2's K_a and the tip section's EI); asserted at 5 %."""
    np.testing.assert_allclose(mujoco_move.bending, 1.0, atol=0.05)
    np.testing.assert_allclose(mujoco_move.axial, 1.0, atol=0.05)


@pytest.mark.xfail(
    strict=True,
    reason="the chain's motion outside constant curvature dominates the estimated momentum: "
    "masses measured 1.85, 0.71, 1.04 x the plant's (docs/robustness.md)",
)
def test_recovers_the_masses_on_mujoco(mujoco_move):
    np.testing.assert_allclose(mujoco_move.mass, 1.0, atol=0.1)


def test_bad_input_is_refused():
    p, z = ArmParams(), np.zeros((10, 6))
    with pytest.raises(ValueError, match="ArmParams"):
        identify_dynamics("arm", z, z, z, dt=1e-3)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match=r"\(n, 6\)"):
        identify_dynamics(p, z, z[:, :5], z, dt=1e-3)
    with pytest.raises(ValueError, match="fewer than 3 windows"):
        identify_dynamics(p, z, z, z, dt=1e-3, window=0.005)
    bad = z.copy()
    bad[3, 2] = np.nan
    with pytest.raises(ValueError, match="finite"):
        identify_dynamics(p, bad, z, z, dt=1e-3)
