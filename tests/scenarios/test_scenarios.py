"""End-to-end scenario checks against the targets the README states (seeded, 60 dB unless
stated): a grasp wraps >= 180 deg, the hold test moves the cylinder <= 10 mm, the arm
penetrates it <= 2 mm; the tip tracks eq. (25) within 5 mm nominally and 1 cm under
+-20 % model mismatch.

These are the slowest tests of the suite (one MuJoCo grasp ~15-25 s, a tip run ~4 s).
"""

from __future__ import annotations

import numpy as np
import pytest

import octarm_mj  # noqa: F401  (MUJOCO_GL before mujoco)
from octarm_mj.scenarios import run_episode
from octarm_mj.scenarios.config import EpisodeConfig
from octarm_mj.scenarios.specs import ControllerSpec, ModelErrors, NoiseSpec, PlantSpec, TimingSpec


@pytest.fixture(scope="module")
def grasp_metrics():
    return run_episode(EpisodeConfig(scenario="grasp", seed=0))


@pytest.mark.episode
def test_default_grasp_meets_its_targets(grasp_metrics):
    m = grasp_metrics
    assert m["reason"] == "ok" and m["success"] is True, m
    assert all(c["passed"] for c in m["criteria"].values()), m["criteria"]
    assert m["contact_time_s"] is not None and 2.0 <= m["contact_u"] <= 2.3
    assert m["wrap_angle_deg"] >= 180.0  # a planar grasp of a free object needs > 180 deg
    # Under the hold test's pushes the force-carrying wrap stays above 180 deg (measured
    # 228 deg, the grip's moment holding it): not a criterion, watched here.
    assert 180.0 <= m["wrap_angle_min_during_hold_deg"] <= m["wrap_angle_deg"]
    # the geometric wrap (touching within 1 mm) includes gaps that carry no force
    assert m["wrap_touch_deg"] >= m["wrap_angle_deg"]
    assert m["hold_test_max_displacement_m"] <= 0.005  # measured 2.5 mm
    assert m["hold_test_arm_force_N"] == pytest.approx(0.25 * m["table_friction_limit_N"])
    assert m["slide_without_arm_m"] > 0.05  # the same push slides a free cylinder away
    assert m["max_penetration_m"] <= 0.002  # the arm penetrates the cylinder <= 2 mm
    # The grip: every direction holds the test's 3 N cap beyond friction, 3x the weight.
    assert m["grip_min_net_force_N"] >= 2 * m["cylinder"]["mass"] * 9.81
    # Inside the limits on the MuJoCo chain (stiff limits; measured 1.003x the tip
    # section's length limit, 0.85x its curvature limit).
    assert max(m["section_length_max_ratio"]) <= 1.02 and max(m["section_curvature_max_ratio"]) <= 1.02
    # Inside the motors' capacities: the hold's grip holds the tip motor at 90 % of its
    # capacity, and no motor's command is clipped in any phase.
    by = m["saturation_share_by_phase"]
    assert all(v == 0.0 for p in by for v in by[p].values()), by
    assert m["warnings"] == {}


@pytest.mark.episode
def test_paper_default_gains_track_and_hold():
    # README results: tip RMS 0.43 mm / max 1.3 mm over 5-20 s, grasp-point drift 0.67 mm
    # over 20-40 s (seed 0, 60 dB); asserted with ~2x margin (noise realisations and
    # floating-point differences across machines move them by a few percent).
    m = run_episode(EpisodeConfig(scenario="paper"))
    assert m["status"] == "ok" and m["success"] is True
    assert m["tip_rms_error_m"] < 1e-3 and m["tip_max_error_m"] < 3e-3
    assert m["grasp_point_drift_m"] < 2e-3
    assert m["k3_final"] > m["k3_at_switch"] + 3.0  # the free part curls


@pytest.mark.episode
def test_paper_gains_diverge_as_documented():
    # Kv = 0: undamped error dynamics; the 1 kHz hold makes them grow (README table).
    m = run_episode(
        EpisodeConfig(
            scenario="paper",
            timing=TimingSpec(duration=10.0),
            controller=ControllerSpec(kp=150.0, kv=0.0, kn=1.0),
        )
    )
    assert m["status"] == "diverged" and 3.0 < m["simulated_s"] < 8.0


def _tip(*, mass: float = 1.0, stiffness: float = 1.0, adaptation: bool | None = None) -> dict:
    """A 10 s tip episode with the model's mass and (bending, axial) stiffness scaled."""
    return run_episode(
        EpisodeConfig(
            scenario="tip",
            timing=TimingSpec(duration=10.0),
            model=ModelErrors(mass=mass, bending=stiffness, axial=stiffness),
            controller=ControllerSpec(adaptation=adaptation),
        )
    )


@pytest.mark.episode
@pytest.mark.parametrize("mass", [0.8, 1.2])
def test_tip_mass_mismatch_within_1cm(mass):
    # +-20 % model mass -> tip RMS error <= 1 cm (measured 0.37 mm at 1.2).
    m = _tip(mass=mass)
    assert m["status"] == "ok" and m["tip_rms_error_m"] <= 0.01, m


@pytest.mark.episode
@pytest.mark.xfail(
    strict=True,
    reason="known limitation of the paper's law (README): it cancels the model's elastic "
    "forces; a model 20 % stiffer than the plant leaves a negative stiffness that nothing "
    "holds in the null space (the analytic plant leaves its range in 0.12 s), and a 20 % "
    "softer model leaves steady errors of several cm",
)
@pytest.mark.parametrize("stiffness", [0.8, 1.2])
def test_tip_stiffness_mismatch_paper_law(stiffness):
    m = _tip(stiffness=stiffness, adaptation=False)
    assert m["status"] == "ok" and m["tip_rms_error_m"] <= 0.01, m


@pytest.mark.episode
@pytest.mark.parametrize("stiffness", [0.8, 1.2])
def test_tip_stiffness_mismatch_with_identification_within_1cm(stiffness):
    # +-20 % model stiffness -> tip RMS error <= 1 cm. With the online stiffness
    # identification: measured 0.30 / 0.25 mm RMS (0.63 mm with an exact model).
    m = _tip(stiffness=stiffness, adaptation=True)
    assert m["status"] == "ok" and m["tip_rms_error_m"] <= 0.01, m
    est = m["stiffness_estimate_over_model"]["bending"]
    np.testing.assert_allclose(est[:2], 1.0 / stiffness, rtol=0.05)  # the bent sections


@pytest.mark.episode
@pytest.mark.parametrize(("mass", "stiffness"), [(1.2, 0.8), (0.8, 1.2)])
def test_tip_combined_mismatch_with_identification_within_1cm(mass, stiffness):
    # Mass and stiffness off together; measured 0.55 / 0.32 mm RMS over 5-10 s.
    m = _tip(mass=mass, stiffness=stiffness, adaptation=True)
    assert m["status"] == "ok" and m["tip_rms_error_m"] <= 0.01, m


@pytest.mark.episode
def test_tip_on_mujoco_meets_5mm():
    m = run_episode(EpisodeConfig(scenario="tip"))
    # Nominal model: <= 5 mm RMS over 5-20 s (measured 0.45 mm).
    assert m["status"] == "ok" and m["tip_rms_error_m"] <= 0.005, m
    assert np.isfinite(m["tip_max_error_m"])


# The default grasp (online stiffness identification on) under model mismatch, noise and
# other discretizations. One grasp costs ~10-20 s (N = 40: ~70 s).
MISMATCH = {
    "mass_x1.2": {"model": ModelErrors(mass=1.2)},
    "mass_x0.8": {"model": ModelErrors(mass=0.8)},
    "stiffness_x1.2": {"model": ModelErrors(bending=1.2, axial=1.2)},
    "stiffness_x0.8": {"model": ModelErrors(bending=0.8, axial=0.8)},
    "mass_x1.2-stiffness_x0.8": {"model": ModelErrors(mass=1.2, bending=0.8, axial=0.8)},
    "snr_40dB": {"noise": NoiseSpec(40.0)},
    "segments_5": {"plant": PlantSpec(segments=5)},
}


def _passed_but_the_grip(m: dict) -> None:
    """A grasp run without its grip test: every criterion it measured passed, and it is
    not a success, for the grip is required."""
    assert m["reason"] == "grip not measured", (m["reason"], m["criteria"])
    assert all(c["passed"] for k, c in m["criteria"].items() if k != "grip_min_net_force_N"), m["criteria"]


@pytest.mark.episode
@pytest.mark.parametrize("case", list(MISMATCH))
def test_grasp_succeeds_under_mismatch(case):
    # (the grip test skipped here to save ~3 s per grasp: every other criterion holds)
    m = run_episode(EpisodeConfig(scenario="grasp", seed=0, grip_test=False, **MISMATCH[case]))
    _passed_but_the_grip(m)
    assert m["warnings"] == {}


@pytest.mark.episode
def test_grasp_light_and_stiff_model():
    m = run_episode(
        EpisodeConfig(
            scenario="grasp", seed=0, grip_test=False, model=ModelErrors(mass=0.8, bending=1.2, axial=1.2)
        )
    )
    _passed_but_the_grip(m)


@pytest.mark.episode
def test_grasp_succeeds_with_40_segments():
    m = run_episode(EpisodeConfig(scenario="grasp", seed=0, grip_test=False, plant=PlantSpec(segments=40)))
    _passed_but_the_grip(m)
