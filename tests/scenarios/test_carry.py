"""The carry scenario: its goal checks on the command line (before simulating) and the
default carry on MuJoCo, which meets every criterion."""

from __future__ import annotations

import numpy as np
import pytest

import octarm_mj  # noqa: F401  (MUJOCO_GL before mujoco)
from octarm_mj.cli.run import main as run_main
from octarm_mj.scenarios.config import EpisodeConfig
from octarm_mj.scenarios.specs import GoalSpec, ObjectSpec


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--object", "0.52,-0.12,0.035", "--goal", "0.55,-0.10"], "need 0.1-0.25 m"),  # 3.6 cm away
        (["--object", "0.52,-0.12,0.035", "--goal", "0.52,0.30"], "need 0.1-0.25 m"),  # 42 cm away
        (["--object", "0.40,-0.10,0.035", "--goal", "0.22,-0.05"], "unreachable"),
        (["--object", "0.52,-0.12,0.035", "--goal", "0.5"], "--goal"),
        (["--object", "0.52,-0.12,0.035", "--goal", "a,b"], "--goal"),
    ],
)
def test_carry_refuses_bad_goals_before_simulating(argv, needle, capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        run_main(["--scenario", "carry", *argv, "--out", str(tmp_path / "o"), "--no-video", "--quiet"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err and "Traceback" not in err, err
    assert not (tmp_path / "o").exists()


def test_goal_fields_apply_to_carry_only():
    with pytest.raises(ValueError, match=r"goal\.x"):
        EpisodeConfig(scenario="grasp", object=ObjectSpec(x=0.5, y=0.0), goal=GoalSpec(x=0.5, y=0.15))
    with pytest.raises(ValueError, match="object"):
        EpisodeConfig(scenario="carry", goal=GoalSpec(x=0.5, y=0.15))
    with pytest.raises(ValueError, match="together"):
        EpisodeConfig(scenario="carry", object=ObjectSpec(x=0.5, y=0.0), goal=GoalSpec(x=0.5))


@pytest.mark.episode
@pytest.mark.parametrize("seed", [0, 1])
def test_default_carry_places_the_object(seed):
    """The default carry (R 35 mm from (0.52, -0.12) to (0.50, 0.06) m) on MuJoCo meets
    every criterion (placed within 1 cm of the goal, moved <= 5 mm in the release, ...) at
    these noise seeds, with the model's belief of the object's centre at the release
    within 5 mm of MuJoCo's and the release ending when the arm has let go, before its
    4 s bound (at seed 0: placed 2.2 mm off, 1.7 mm moved in the release, slip 0.6 mm)."""
    from octarm_mj.scenarios import run_episode

    m = run_episode(EpisodeConfig(scenario="carry", seed=seed))
    assert m["ran_to_end"], m["reason"]
    assert m["reason"] == "ok", (m["reason"], m["criteria"])
    assert m["centre_estimate_error_m"] < 0.005
    assert 0.1 <= m["release_duration_s"] < 4.0


def test_shifted_path_moves_at_its_rate_and_holds_at_its_limit():
    """ShiftedPath: d is continuous and piecewise linear at the steered rate; a component
    at +-limit stays there with rate 0; the base trajectory's x and xdot are offset by
    (d, d_dot), its xddot unchanged."""
    import numpy as np

    from octarm_mj.control.trajectory import MinJerk, ShiftedPath

    base = MinJerk((0.5, 0.0, 0.3), (0.6, 0.1, 0.3), 0.0, 2.0)
    path = ShiftedPath(base, 0.03)
    np.testing.assert_array_equal(path(0.5)[0], base(0.5)[0])  # never steered: no shift
    path.steer(1.0, np.array([0.02, -0.05]))
    d, v = path.shift(1.5)
    np.testing.assert_allclose(d, [0.01, -0.025], atol=1e-15)
    np.testing.assert_allclose(v, [0.02, -0.05], atol=1e-15)
    d, v = path.shift(2.0)  # y reached -0.03 at t = 1.6 and stays
    np.testing.assert_allclose(d, [0.02, -0.03], atol=1e-15)
    np.testing.assert_allclose(v, [0.02, 0.0], atol=1e-15)
    path.steer(2.0, np.array([0.0, 0.01]))  # back off the limit, continuously
    np.testing.assert_allclose(path.shift(2.0)[0], [0.02, -0.03], atol=1e-15)
    np.testing.assert_allclose(path.shift(2.5)[0], [0.02, -0.025], atol=1e-15)
    x, xd, xdd = path(2.5)
    bx, bxd, bxdd = base(2.5)
    np.testing.assert_allclose(x, bx + [0.02, -0.025, 0.0], atol=1e-15)
    np.testing.assert_allclose(xd, bxd + [0.0, 0.01, 0.0], atol=1e-15)
    np.testing.assert_array_equal(xdd, bxdd)


@pytest.mark.parametrize("side", [1, -1])
def test_measured_centre_reads_the_wrap_and_ignores_a_loose_tip(side):
    """measured_centre on the MuJoCo arm (N = 10): set to a constant-curvature hug it
    gives the hug's centre (the model's wrap_centre of the same configuration) within
    1.5 mm (the arm is built untapered, so that the arc is an exact hug of one cylinder;
    the hinges of a chain of equal links turning theta = k s / N each lie on a circle of
    radius (s / 2N) / sin(theta / 2), about 1 % larger than 1 / k here); with the last three links of the tip
    section straightened (a loose tip) it stays within 2 mm, while the constant-curvature
    estimate of that shape is thrown off by more than 5 mm."""
    from dataclasses import replace

    import mujoco
    import numpy as np

    from octarm_mj.model.params import ArmParams
    from octarm_mj.planning.planner import arm_radius_at, wrap_centre
    from octarm_mj.plant.mujoco.hardware import arm_index, estimate, qpos_from_q
    from octarm_mj.plant.mujoco.mjcf import build_mjcf
    from octarm_mj.scenarios.carry.events import measured_centre

    P, R, u_c = replace(ArmParams(), radius=(0.024, 0.03, 0.03)), 0.04, 2.1  # r_arm 24 mm throughout
    rho = R + float(arm_radius_at(P, np.array([0.5 * (u_c + 3.0)]))[0])
    q = np.array([0.30, 0.27, 0.33, 1.2, -2.5, side / rho])
    model = mujoco.MjModel.from_xml_string(build_mjcf(P, 10, "arm"))
    data = mujoco.MjData(model)
    data.qpos[:] = qpos_from_q(model, q, qpos=data.qpos)
    mujoco.mj_kinematics(model, data)
    want = wrap_centre(P, q, u_c, R, side)
    assert np.linalg.norm(measured_centre(model, data, P, u_c, R, side) - want) < 1.5e-3
    hinges = arm_index(model).hinge_qpos[2]  # the tip section's hinges, base to tip
    data.qpos[hinges[-3:]] = 0.0
    mujoco.mj_kinematics(model, data)
    assert np.linalg.norm(measured_centre(model, data, P, u_c, R, side) - want) < 2e-3
    qh, _ = estimate(model, data)
    assert np.linalg.norm(wrap_centre(P, qh, u_c, R, side) - want) > 5e-3


def release_chatter_steps(log, t_release0: float) -> int:
    """Control steps from ``t_release0`` [s] on where a bending moment's control of
    section 1 or 2 turns by more than 4 units within two steps (|second difference|):
    the loop oscillating at half the control rate."""
    t = np.asarray(log.t)
    u = np.asarray(log.ctrl)[np.searchsorted(t, t_release0) :, 3:5]
    return int(np.sum(np.abs(np.diff(u, 2, axis=0)) > 4.0))


@pytest.mark.episode
def test_the_release_does_not_oscillate_at_half_the_control_rate():
    """A carry (a tuning-set placement) whose vented arm, with the hold's K_v = 20, turns
    the moments of sections 1-2 between their limits step after step (5386 such steps):
    with ``RELEASE_KV`` the release's moments stay smooth (4). The object still moves
    6.5 mm in this release (5.4 mm with the oscillation)."""
    from octarm_mj.scenarios.carry.scenario import events_for, object_and_goal
    from octarm_mj.scenarios.grasp.scenario import plan_of, run_grasp

    cfg = EpisodeConfig(
        scenario="carry",
        object=ObjectSpec(x=0.4425, y=0.2965, radius=0.0394, mass=0.156, friction=0.424),
        goal=GoalSpec(x=0.499, y=0.5375),
    )
    obj, goal = object_and_goal(cfg)
    log, ev, _, _ = run_grasp(cfg, plan=plan_of(cfg), events=events_for(obj, goal), goal=goal)
    assert log.status == "stopped" and ev.t_release0 > 0, log.message
    assert release_chatter_steps(log, ev.t_release0) < 50


def test_the_slip_is_measured_in_the_held_points_frame():
    # An object held rigidly while the held point turns and moves has not slipped (in
    # world axes its offset from the held point turns: 2 |r| sin(dpsi / 2), 23 mm for
    # r = 6 cm turned 22 deg); moved within the grasp, it has.
    import numpy as np

    from octarm_mj.scenarios.carry.events import in_held_frame

    held0, c0 = np.array([0.50, -0.10, 0.3]), np.array([0.53, -0.05])
    rel0 = in_held_frame(c0, held0)
    turn = np.radians(22.0)
    r = np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]])
    held1 = np.r_[held0[:2] + [0.02, 0.15], held0[2] + turn]
    c1 = held1[:2] + r @ (c0 - held0[:2])
    np.testing.assert_allclose(in_held_frame(c1, held1), rel0, atol=1e-15)
    assert np.linalg.norm((c1 - held1[:2]) - (c0 - held0[:2])) > 0.02  # the world-axes reading
    d = np.array([0.004, -0.003])  # slid 5 mm within the grasp
    assert np.linalg.norm(in_held_frame(c1 + r @ d, held1) - rel0) == pytest.approx(0.005, abs=1e-12)
