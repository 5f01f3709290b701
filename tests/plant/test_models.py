"""The checked-in MJCF models (models/*.xml), menagerie style: they compile, have a
"home" keyframe, step stably under random actuation, are deterministic, are what the
generator writes today; plus the generator's input checks and the arm's collision filter.
"""

from __future__ import annotations

import filecmp
import math
from pathlib import Path

import numpy as np
import pytest

import octarm_mj  # noqa: F401  (first: sets MUJOCO_GL before mujoco is imported)

# isort: split
import mujoco

from octarm_mj.model.params import ArmParams
from octarm_mj.plant.mujoco.hardware import arm_index, qpos_from_q
from octarm_mj.plant.mujoco.mjcf import DEFAULT_SEGMENTS, build_mjcf, write_models
from octarm_mj.scenarios.specs import PlantSpec, TimingSpec

MODELS_DIR = Path(__file__).resolve().parents[2] / "models"
MODEL_FILES = sorted(MODELS_DIR.glob("*.xml"))
SIM_TIME = 1.0  # [s]
CTRL_PERIOD = 0.01  # [s] a new random control every 10 ms


def test_models_dir_has_the_two_models():
    assert {p.name for p in MODEL_FILES} >= {"octarm.xml", "scene_grasp.xml"}


def _random_actuation_run(path: Path, seed: int) -> tuple[np.ndarray, mujoco.MjData]:
    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    mujoco.mj_resetDataKeyframe(model, data, key)
    rng = np.random.default_rng(seed)
    lo, hi = model.actuator_ctrlrange.T
    assert np.all(model.actuator_ctrllimited == 1) and np.all(lo < hi)
    n_sub = int(round(CTRL_PERIOD / model.opt.timestep))
    arm = set(arm_index(model).arm_geoms.tolist())
    for _ in range(int(round(SIM_TIME / CTRL_PERIOD))):
        data.ctrl[:] = rng.uniform(lo, hi)
        mujoco.mj_step(model, data, n_sub)
        for c in data.contact[: data.ncon]:
            assert not (c.geom1 in arm and c.geom2 in arm), "arm-arm contact"
    return data.qpos.copy(), data


@pytest.mark.parametrize("path", MODEL_FILES, ids=lambda p: p.name)
def test_model_compiles_and_steps(path):
    model = mujoco.MjModel.from_xml_path(str(path))
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home")
    assert key >= 0, f"{path.name} has no 'home' keyframe"
    assert model.nu == 6
    # The home keyframe is the straight arm at rest: all arm joints at zero.
    ix = arm_index(model)
    arm_qpos = np.concatenate([ix.hinge_qpos.ravel(), ix.slide_qpos.ravel()])
    np.testing.assert_array_equal(model.key_qpos[key][arm_qpos], 0.0)
    qpos, data = _random_actuation_run(path, seed=7)
    warnings = {mujoco.mjtWarning(i).name: int(w.number) for i, w in enumerate(data.warning)}
    assert not any(warnings.values()), warnings
    assert np.all(np.isfinite(qpos)) and np.all(np.isfinite(data.qvel))
    assert data.time == pytest.approx(SIM_TIME)
    # the same seed gives the same final state, bit for bit
    qpos2, _ = _random_actuation_run(path, seed=7)
    np.testing.assert_array_equal(qpos, qpos2)
    # ... and the actuation did something (the arm is not at home)
    assert np.abs(qpos[arm_qpos]).max() > 1e-3


def test_octarm_xml_is_current():
    text = (MODELS_DIR / "octarm.xml").read_text()
    first, rest = text.split("\n", 1)
    assert first.startswith("<!--") and first.endswith("-->")
    assert f"N = {DEFAULT_SEGMENTS}" in first
    assert rest == build_mjcf(ArmParams(), DEFAULT_SEGMENTS, "arm"), (
        "models/octarm.xml is stale: run `python -m octarm_mj.mjcf`"
    )


def test_write_models_reproduces_checked_in_files(tmp_path):
    written = write_models(str(tmp_path))
    assert sorted(Path(p).name for p in written) == ["octarm.xml", "scene_grasp.xml"]
    for p in written:
        name = Path(p).name
        assert filecmp.cmp(p, MODELS_DIR / name, shallow=False), (
            f"models/{name} is stale: run `python -m octarm_mj.mjcf`"
        )
    # The written scene compiles from its own folder (it includes octarm.xml).
    model = mujoco.MjModel.from_xml_path(str(tmp_path / "scene_grasp.xml"))
    assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "cylinder") >= 0


@pytest.mark.parametrize(
    "kwargs, needle",
    [
        ({"segments": 0}, "got 0"),
        ({"segments": -3}, "got -3"),
        ({"segments": 2.5}, "got 2.5"),
        ({"segments": True}, "got True"),
        ({"segments": "10"}, "got '10'"),
        ({"scene": "foo"}, "got 'foo'"),
        ({"params": "default"}, "got str"),
        ({"params": {"mass": (1, 1, 1)}}, "got dict"),
        ({"timestep": 0.0}, "got 0.0"),
        ({"timestep": 0.05}, "got 0.05"),
        ({"limit_timeconst": 0.001}, "got 0.001"),  # below 2 timesteps of 1 ms
        ({"limit_timeconst": "hard"}, "got 'hard'"),
    ],
)
def test_build_mjcf_rejects_bad_input(kwargs, needle):
    with pytest.raises(ValueError) as exc:
        build_mjcf(**kwargs)
    assert needle in str(exc.value)
    assert next(iter(kwargs)) in str(exc.value)  # names the argument too


def _pulled(motor: str, end: int, limit_timeconst=None, segments: int = 10):
    """A section driven from rest by one motor at one end of its range (``end`` 1: the
    largest extending force or bending moment, 0: the largest contracting force) for
    1.5 s: (largest, mean over the last 0.5 s) of the limit ratio it loads [-]: s /
    max_length, min_length / s or |k| / max_curvature."""
    from octarm_mj.plant.mujoco.hardware import estimate

    p = ArmParams()
    m = mujoco.MjModel.from_xml_string(build_mjcf(p, segments, "arm", limit_timeconst=limit_timeconst))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    a = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, motor)
    d.ctrl[a] = m.actuator_ctrlrange[a][end]
    i = int(motor[-1]) - 1
    r = np.empty(1500)
    for n in range(1500):
        mujoco.mj_step(m, d)
        q = np.asarray(estimate(m, d)[0])
        if motor.startswith("moment"):
            r[n] = abs(q[3 + i]) / p.max_curvature[i]
        else:
            r[n] = q[i] / p.max_length[i] if end == 1 else p.min_length[i] / q[i]
    return float(r.max()), float(r[-500:].mean())


@pytest.mark.parametrize(
    ("motor", "end"),
    [("force1", 1), ("force2", 1), ("force3", 1), ("force1", 0), ("force2", 0), ("force3", 0)],
)
def test_a_section_pulled_by_its_largest_force_stops_within_its_length_limits(motor, end):
    # Stiff limits (the default, two 1 ms steps): where the section comes to rest (mean
    # of the last 0.5 s) it is within 1.02x its length limit (measured 1.008, 1.002,
    # 1.008 against max_length; 1.018, 1.003, 1.017 against min_length). The step's
    # overshoot on arrival is larger (up to 1.04x and 1.08x; docs/model.md, "Limits").
    peak, rest = _pulled(motor, end)
    assert rest <= 1.02
    assert peak <= 1.10
    # MuJoCo's own soft default lets the same pull through (1.04-1.18x at rest).
    assert _pulled(motor, end, limit_timeconst=0.02)[1] > rest + 0.01


@pytest.mark.parametrize(
    "motor",
    [
        "moment1",
        "moment2",
        pytest.param(
            "moment3",
            marks=pytest.mark.xfail(
                strict=True,
                reason="the tip section bounces on its curvature limit: mean 1.028x, peaks 1.049x at N = 10",
            ),
        ),
    ],
)
def test_a_section_bent_by_its_largest_moment_stops_within_its_curvature_limit(motor):
    # Measured at rest (mean of the last 0.5 s): 1.008 and 1.014 for sections 1 and 2.
    peak, rest = _pulled(motor, 1)
    assert rest <= 1.02
    assert peak <= 1.06


@pytest.mark.parametrize("n", [1, 3])
def test_grasp_scene_compiles(n):
    model = mujoco.MjModel.from_xml_string(build_mjcf(ArmParams(), n, "grasp"))
    for body in ("cylinder", "tip", "base"):
        assert mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body) >= 0, body
    # arm joints first (3 sections x (2N + 1)), then the cylinder's free joint
    assert model.nq == 3 * (2 * n + 1) + 7
    assert arm_index(model).n_seg == n
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home"))
    mujoco.mj_step(model, data, 100)
    assert np.all(np.isfinite(data.qpos))
    assert not any(int(w.number) for w in data.warning)


@pytest.mark.parametrize("n", [3, 10])
def test_arm_geoms_do_not_collide_with_each_other(n):
    p = ArmParams()
    model = mujoco.MjModel.from_xml_string(build_mjcf(p, n, "grasp"))
    data = mujoco.MjData(model)
    # Curled: every section near its curvature limit and extended (section 3 turns
    # 0.33 * 19 = 6.3 rad, a full loop), so the arm's capsules overlap one another.
    q = np.array([0.36, 0.34, 0.33, 0.95 * 8.0, 0.95 * 12.0, 0.95 * 20.0])
    assert np.all(q <= p.q_upper())
    data.qpos[:] = qpos_from_q(model, q, qpos=data.qpos)
    mujoco.mj_forward(model, data)
    ix = arm_index(model)
    arm = sorted(ix.arm_geoms.tolist())
    assert len(arm) == 3 * n + 1  # one capsule per segment, the tip sphere
    # The test is meaningful: non-neighbouring arm geoms do interpenetrate here.
    overlapping = [
        (g1, g2)
        for a, g1 in enumerate(arm)
        for g2 in arm[a + 2 :]
        if mujoco.mj_geomDistance(model, data, g1, g2, 0.05, None) < 0
    ]
    assert overlapping
    arm_set = set(arm)
    pairs = [(c.geom1, c.geom2) for c in data.contact[: data.ncon]]
    assert not [pr for pr in pairs if pr[0] in arm_set and pr[1] in arm_set], pairs


@pytest.mark.parametrize("radius", [0.025, 0.045, 0.05, 0.055])
@pytest.mark.parametrize("lift", [0.0, 0.02])
def test_the_arm_presses_the_cylinder_horizontally(radius, lift):
    # The arm (its plane 5 cm above the table) pressed 1 mm into the side of a cylinder
    # of every supported radius, resting or lifted 2 cm: every contact normal lies in
    # the arm's plane. A normal with an upward part would let a squeeze of tens of N
    # lift the cylinder off the table (its weight is 0.5-3 N).
    from octarm_mj.plant.mujoco.mjcf import Cylinder
    from octarm_mj.scenarios.grasp.design import arm_radius

    p = ArmParams()
    x = p.rest_length[0] + 0.5 * p.rest_length[1]  # the middle of the straight section 2
    y = radius + arm_radius(p, 1.5) - 0.001
    model = mujoco.MjModel.from_xml_string(
        build_mjcf(p, 10, "grasp", cylinder=Cylinder(pos=(x, y), radius=radius))
    )
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home"))
    data.qpos[-7:-4] += (0.0, 0.0, lift)
    mujoco.mj_forward(model, data)
    grip = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "cylinder_grip")
    normals = [c.frame[:3] for c in data.contact[: data.ncon] if grip in (c.geom1, c.geom2)]
    assert normals, "the arm does not touch the cylinder"
    assert max(abs(n[2]) for n in normals) < 1e-9, normals


def test_readme_actuator_limits_and_world_placement():
    """README: the motors' ranges (Model and parameters: "moment m, up to 10 / 6 / 4 N m",
    "force f, up to 200 / 150 / 100 N") and the MuJoCo world (Conventions: paper X = world
    +x, paper Z = world +y, psi = yaw about world +z; base at (0, 0, 0.10) m, table top at
    z = 0.05 m), exactly as written."""
    p = ArmParams()
    model = mujoco.MjModel.from_xml_string(build_mjcf(p, 3, "grasp"))
    data = mujoco.MjData(model)
    ix = arm_index(model)
    names = [model.actuator(i).name for i in ix.act]
    assert names == ["force1", "force2", "force3", "moment1", "moment2", "moment3"]
    limits = np.array([200.0, 150.0, 100.0, 10.0, 6.0, 4.0])
    np.testing.assert_array_equal(model.actuator_ctrlrange[ix.act], np.c_[-limits, limits])
    mujoco.mj_resetDataKeyframe(model, data, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, "home"))
    mujoco.mj_forward(model, data)
    body = {b: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, b) for b in ("base", "tip")}
    table = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "table")
    # positions are sums of the MJCF's 9-digit numbers: a few ulps
    np.testing.assert_allclose(data.xpos[body["base"]], [0.0, 0.0, 0.10], atol=1e-12)
    assert data.geom_xpos[table][2] + model.geom_size[table][2] == pytest.approx(0.05, abs=1e-12)
    # Straight at rest: the tip is sum(L0) = 0.84 m along world +x.
    assert sum(p.rest_length) == pytest.approx(0.84, abs=1e-12)
    np.testing.assert_allclose(data.xpos[body["tip"]], [0.84, 0.0, 0.10], atol=1e-12)
    # Bent toward +Z (positive curvature): the tip moves to world +y in the z = 0.10 plane,
    # its yaw is psi = sum s_i k_i (the hinges turn exactly theta_i in total).
    q = np.array([0.30, 0.28, 0.26, 1.0, 1.0, 0.5])
    data.qpos[:] = qpos_from_q(model, q, qpos=data.qpos)
    mujoco.mj_forward(model, data)
    tip, rot = data.xpos[body["tip"]], data.xmat[body["tip"]].reshape(3, 3)
    assert tip[1] > 0.1 and tip[2] == pytest.approx(0.10, abs=1e-12)
    assert math.atan2(rot[1, 0], rot[0, 0]) == pytest.approx(q[:3] @ q[3:], abs=1e-12)
    np.testing.assert_allclose(rot[2], [0.0, 0.0, 1.0], atol=1e-12)


def _tip_status(arm: ArmParams, segments: int, duration: float) -> str:
    from octarm_mj.scenarios import run_episode
    from octarm_mj.scenarios.config import EpisodeConfig

    cfg = EpisodeConfig(
        scenario="tip", timing=TimingSpec(duration=duration), plant=PlantSpec(segments=segments, arm=arm)
    )
    return run_episode(cfg)["status"]


def _scaled_damping(axial: float, bending: float) -> ArmParams:
    from dataclasses import replace

    d = ArmParams()
    return replace(
        d,
        axial_damping=tuple(axial * x for x in d.axial_damping),
        bending_damping=tuple(bending * x for x in d.bending_damping),
    )


@pytest.mark.parametrize("segments", [10, 20])
@pytest.mark.parametrize("which", ["axial", "bending"])
def test_the_damping_floor_runs_and_below_it_is_refused(segments, which):
    # At DAMPING_FLOOR (the other damping at its default) the closed-loop tip scenario runs
    # 0.3 s without blowing up; below it the MuJoCo arm is not built.
    from octarm_mj.plant.mujoco.mjcf import DAMPING_FLOOR

    fa, fb = DAMPING_FLOOR
    at = _scaled_damping(fa, 1.0) if which == "axial" else _scaled_damping(1.0, fb)
    assert _tip_status(at, segments, 0.3) == "ok"
    below = _scaled_damping(fa / 3, 1.0) if which == "axial" else _scaled_damping(1.0, fb / 3)
    with pytest.raises(ValueError, match=f"{which}_damping of section 1 .* needs >="):
        build_mjcf(below, segments=segments)


@pytest.mark.parametrize(("which", "segments"), [("axial", 20), ("bending", 20)])
def test_a_third_of_the_damping_floor_blows_up(which, segments, monkeypatch):
    # The floor is needed: with the check bypassed, a third of it makes the same run
    # diverge within 0.15 s (the fast modes, not the slow control loop). At N = 10 the
    # same axial damping runs the 0.3 s with the stiff limits; the floor holds for all N.
    from octarm_mj.plant.mujoco import mjcf
    from octarm_mj.scenarios import run_episode
    from octarm_mj.scenarios.config import EpisodeConfig

    fa, fb = mjcf.DAMPING_FLOOR
    below = _scaled_damping(fa / 3, 1.0) if which == "axial" else _scaled_damping(1.0, fb / 3)
    monkeypatch.setattr(mjcf, "check_damping", lambda p: None)
    cfg = EpisodeConfig(scenario="tip", timing=TimingSpec(duration=0.3), plant=PlantSpec(below, segments))
    m = run_episode(cfg)
    assert m["status"] == "diverged" and m["duration_s"] < 0.15, (m["status"], m.get("duration_s"))
