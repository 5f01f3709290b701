"""The grasp planner on the analytic model: its plans touch, start clear, respect the
limits, cover the required region for every supported radius on both sides, and refuse
what cannot be grasped with a reason (one line and exit 2 on the command line)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import octarm_mj  # noqa: F401  (MUJOCO_GL before mujoco)
from octarm_mj.cli.run import main as run_main
from octarm_mj.model.kinematics import pose
from octarm_mj.model.params import ArmParams
from octarm_mj.planning.planner import (
    GAP,
    R_RANGE,
    REACH_TOL,
    START_BEND_MAX,
    START_CLEAR_MIN,
    GraspObject,
    InfeasiblePlacement,
    arm_radius_at,
    clearance,
    plan_grasp,
    wrap_centre,
)
from octarm_mj.planning.wrap import wrap_path
from octarm_mj.scenarios.specs import ObjectSpec

P = ArmParams()


def _check(plan, obj):
    qt, q0, qe = (np.array(x) for x in (plan.q_touch, plan.q_start, plan.q_end))
    lo, hi = P.q_lower(), P.q_upper()
    for q in (qt, q0, qe):
        assert np.all(q >= lo - 1e-12) and np.all(q <= hi + 1e-12)
    assert abs(plan.k_wrap) <= P.max_curvature[2] and np.sign(plan.k_wrap) == plan.side
    # u_c touches: its surface GAP clear of the cylinder's, its tangent along the surface
    x = pose(qt, plan.u_touch)
    c = np.array([obj.x, obj.y])
    gap = math.dist(x[:2], c) - obj.radius - float(arm_radius_at(P, np.array([plan.u_touch]))[0])
    assert abs(gap - GAP) < REACH_TOL
    radial = (x[:2] - c) / np.linalg.norm(x[:2] - c)
    assert abs(radial @ np.array([math.cos(x[2]), math.sin(x[2])])) < 1e-2
    # ... on the planned side: the object on the arm's left for side +1
    left = np.array([-math.sin(x[2]), math.cos(x[2])])
    assert np.sign((c - x[:2]) @ left) == plan.side
    # nothing else of the arm is closer; the start is clear; the approach touches nothing first
    assert clearance(P, qt, obj).min() >= GAP - 5e-4
    assert clearance(P, q0, obj).min() >= START_CLEAR_MIN
    # ... and not strongly bent (such starts blow up on MuJoCo, docs/planner.md)
    assert np.all(np.abs(q0[3:5]) <= START_BEND_MAX * np.asarray(P.max_curvature[:2]) + 1e-12)
    assert plan.path_clearance_m >= 0.0
    assert plan.wrap_planned_deg > 180.0
    # the model's wrap (the curl from q_t to the hug curvature) stays within the limits
    path = wrap_path(qt, plan.u_touch, plan.side / plan.rho)
    assert np.all(path >= lo - 1e-12) and np.all(path <= hi + 1e-12)


REGION = [
    (r, b, R)
    for R in (R_RANGE[0], 0.04, R_RANGE[1])
    for r in (0.38, 0.48, 0.58)
    for b in (-50.0, -25.0, 0.0, 25.0, 50.0)
]


@pytest.mark.episode
def test_every_centre_of_the_required_region_is_planned_for_every_radius():
    # The supported region: 0.38-0.58 m from the base, bearing within +-50 deg, R 25-55 mm.
    for r, b, R in REGION:
        obj = GraspObject(r * math.cos(math.radians(b)), r * math.sin(math.radians(b)), R)
        _check(plan_grasp(P, obj), obj)


@pytest.mark.parametrize("side", [1, -1])
@pytest.mark.parametrize("R", [0.025, 0.055])
def test_both_wrap_directions_small_and_large(side, R):
    obj = GraspObject(0.50, 0.05, R)
    plan = plan_grasp(P, obj, side=side)
    assert plan.side == side
    _check(plan, obj)
    # a large object is wrapped from nearer the tip section's base, with s3 stretched
    if R == 0.055:
        assert plan.u_touch < 2.1 and plan.q_touch[2] > P.rest_length[2]


@pytest.mark.episode
@pytest.mark.parametrize(
    ("obj", "reason"),
    [
        (GraspObject(0.10, 0.05, 0.04), "collision with the arm's base sections"),
        (GraspObject(1.00, 0.0, 0.04), "out of reach"),
        (GraspObject(0.20, 0.0, 0.04), "out of reach"),
    ],
)
def test_infeasible_placements_say_why(obj, reason):
    with pytest.raises(InfeasiblePlacement) as exc:
        plan_grasp(P, obj)
    assert exc.value.reason == reason


@pytest.mark.parametrize("k_end", [19.0, -12.0])
def test_wrap_path_holds_the_contact_pose_and_s3(k_end):
    # The curl's integral curve: u's pose and s3 stay, k3 ends at k_end; the classical
    # Runge-Kutta steps (0.5 1/m) agree with steps 8 times smaller to 1e-7 (4th order).
    q0 = np.array([0.28, 0.27, 0.26, 0.5, 4.0, 0.0])
    path = wrap_path(q0, 2.1, k_end)
    assert path[-1, 5] == pytest.approx(k_end, abs=1e-12)
    np.testing.assert_allclose(
        pose(path, 2.1) if path.ndim == 1 else [pose(q, 2.1) for q in path],
        np.tile(pose(q0, 2.1), (len(path), 1)),
        rtol=0,
        atol=1e-7,
    )
    np.testing.assert_allclose(path[:, 2], q0[2], rtol=0, atol=1e-12)
    fine = wrap_path(q0, 2.1, k_end, step=0.0625)
    np.testing.assert_allclose(path[-1], fine[-1], rtol=0, atol=1e-7)
    assert np.ptp(path[:, :2]) > 0.01  # sections 1-2 do move to hold u's pose


def test_a_wrap_that_leaves_the_limits_moves_the_contact_toward_the_base():
    # R 25 mm at (0.448, 0.061): holding u_c = 2.10 while the tip section curls to the hug
    # would take s2 to 0.185 m (limit 0.21 m); from u_c = 2.07 the wrap stays inside.
    obj = GraspObject(0.448, 0.061, 0.025)
    plan = plan_grasp(P, obj)
    assert plan.u_touch == pytest.approx(2.07)
    _check(plan, obj)
    # with section 2 no shorter than 0.25 m no contact fraction keeps the wrap inside
    with pytest.raises(InfeasiblePlacement, match="wrap leaves the limits") as exc:
        plan_grasp(ArmParams(min_length=(0.22, 0.25, 0.2)), GraspObject(0.5, 0.05, 0.03))
    assert "s2 reaches" in str(exc.value)


def test_curvature_limit_is_detected():
    stiff = P.scaled(max_curvature=(1.0, 1.0, 0.75))  # k3 <= 15 1/m: a 25 mm object needs ~20
    with pytest.raises(InfeasiblePlacement, match="curvature limit"):
        plan_grasp(stiff, GraspObject(0.5, 0.0, 0.025))


@pytest.mark.parametrize(
    ("kw", "needle"),
    [
        ({"radius": 0.06}, "radius"),
        ({"radius": 0.02}, "radius"),
        ({"mass": 0.4}, "mass"),
        ({"mass": 0.01}, "mass"),
        ({"friction": 0.9}, "friction"),
        ({"x": 1.2}, "off the table"),
        ({"y": -0.7}, "off the table"),
        ({"x": math.nan}, "x"),
    ],
)
def test_objects_outside_the_supported_range_are_rejected(kw, needle):
    args = {"x": 0.5, "y": 0.0, "radius": 0.04, "mass": 0.1, "friction": 0.5, **kw}
    with pytest.raises(ValueError, match=needle):
        GraspObject(**args)


@pytest.mark.episode
@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--object", "0.1,0.05,0.04"], "base sections"),
        (["--object", "1.0,0,0.04"], "out of reach"),
        (["--object", "1.5,0,0.04"], "off the table"),
        (["--object", "0.5,0,0.1"], "radius"),
        (["--object", "0.5,0,0.04", "--cylinder-mass", "0.5"], "mass"),
        (["--object", "0.5,0,0.04", "--cylinder-friction", "0.1"], "friction"),
        (["--object", "a,b,c"], "--object"),
        (["--object", "0.5,0.1"], "--object"),
        (["--object", "0.5,0,0.04", "--scenario", "tip"], "object"),
    ],
)
def test_cli_refuses_bad_objects_before_simulating(argv, needle, capsys, tmp_path):
    with pytest.raises(SystemExit) as exc:
        run_main([*argv, "--out", str(tmp_path / "o"), "--no-video", "--quiet"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and needle in err and "Traceback" not in err, err
    assert not (tmp_path / "o").exists()  # nothing simulated, nothing written


@pytest.mark.episode
@pytest.mark.parametrize(
    "obj",
    [
        pytest.param((0.55, 0.30, 0.05), id="left-wrap-R50mm"),
        pytest.param((0.40, -0.20, 0.03), id="right-wrap-R30mm"),
    ],
)
def test_planned_grasps_hold_on_mujoco(obj):
    # End to end on the MuJoCo plant (60 dB, seed 0, stiffness calibrated, then identified
    # online): a large object wrapped on the arm's left, a small one on its right
    # (measured: wrap 225 / 238 deg, hold 2.5 / 2.5 mm, penetration 0.43 / 0.26 mm). Every
    # grasp criterion it measures must pass (wrap >= 180 deg, hold <= 10 mm, penetration
    # <= 2 mm, limits; the grip test is skipped, so the run is not a success), and the
    # object must not move more than 5 mm before the wrap starts.
    from octarm_mj.scenarios import run_episode
    from octarm_mj.scenarios.config import EpisodeConfig

    cfg = EpisodeConfig(grip_test=False, object=ObjectSpec(x=obj[0], y=obj[1], radius=obj[2]))
    m = run_episode(cfg)
    assert m["reason"] == "grip not measured", (m["reason"], m["criteria"])
    assert all(c["passed"] for k, c in m["criteria"].items() if k != "grip_min_net_force_N")
    assert m["plan"]["side"] == (1 if obj[1] > 0 else -1)
    assert m["object_moved_before_wrap_m"] <= 0.005


@pytest.mark.episode
def test_the_objects_centre_fed_back_stiffens_the_hold(monkeypatch):
    # A heavy cylinder on a mid-friction table (0.29 kg, friction 0.40: the hold test
    # pushes with 1.43 N) wrapped on the arm's right. The centre fed back onto the held
    # point's set point (GraspTuning.hold_centre_gain, planned grasps: 2) stiffens the
    # hold against the wrap's own give: measured 1.7 mm against 6.2 mm without it (with
    # the Euclidean task inverse in contact as well, 4.9 mm against 14.2 mm, a slip).
    from octarm_mj.scenarios import run_episode
    from octarm_mj.scenarios.config import EpisodeConfig
    from octarm_mj.scenarios.grasp import design

    obj = ObjectSpec(x=0.506, y=-0.115, radius=0.046, mass=0.29, friction=0.40)
    cfg = EpisodeConfig(grip_test=False, object=obj)
    on = run_episode(cfg)
    monkeypatch.setattr(design, "PLANNED_HOLD_CENTRE_GAIN", 0.0)
    off = run_episode(cfg)
    assert on["reason"] == "grip not measured", (on["reason"], on["criteria"])
    assert on["hold_test_max_displacement_m"] < 0.4 * off["hold_test_max_displacement_m"]
    assert on["wrap_angle_deg"] == off["wrap_angle_deg"]  # the same grasp until the hold


@pytest.mark.parametrize("side", [1, -1])
@pytest.mark.parametrize("u_c", [2.02, 2.2, 2.5])
def test_wrap_centre_is_the_centre_of_a_hugging_tip_section(side, u_c):
    """Closed form: with k3 = sigma / rho(u_m) the tip section is an arc of radius rho
    about its centre of curvature p(u) + n(u) / k3 (the same for every u in it); a
    cylinder of radius rho - r_arm(u_m) hugged by it has that centre."""
    R = 0.04
    um = 0.5 * (u_c + 3.0)
    rho = R + float(arm_radius_at(P, np.array([um]))[0])
    q = np.array([0.30, 0.27, 0.33, 1.2, -2.5, side / rho])
    for u in (2.0, 2.4, 3.0):
        x, y, psi = pose(q, u)
        centre = np.array([x - math.sin(psi) / q[5], y + math.cos(psi) / q[5]])
        np.testing.assert_allclose(wrap_centre(P, q, u_c, R, side), centre, rtol=0, atol=1e-12)


def test_wrap_centre_refuses_a_bad_side():
    with pytest.raises(ValueError, match="side"):
        wrap_centre(P, P.q_rest, 2.2, 0.04, 0)


@pytest.mark.parametrize("side", [1, -1])
def test_wrap_centre_of_a_squeezing_tip_section_by_hand(side):
    """Sections 1-2 straight along +X (k1 = k2 = 0), the tip section curled tighter than
    the hug (k3 = 1.15 sigma / rho): the backbone at u_m = 2 + f is, by hand,
    p = (L + sin(phi) / k3, (1 - cos(phi)) / k3), psi = phi = k3 f s3, L = s1 + s2, and
    the believed centre is rho along the normal there, p + sigma rho (-sin psi, cos psi)
    (not the section's centre of curvature, which is 1 / |k3| < rho away)."""
    R, u_c = 0.035, 2.2
    um = 0.5 * (u_c + 3.0)
    rho = R + float(arm_radius_at(P, np.array([um]))[0])
    s1, s2, s3 = 0.30, 0.28, 0.33
    k3 = 1.15 * side / rho
    f = um - 2.0
    phi = k3 * f * s3
    p = np.array([s1 + s2 + math.sin(phi) / k3, (1.0 - math.cos(phi)) / k3])
    want = p + side * rho * np.array([-math.sin(phi), math.cos(phi)])
    got = wrap_centre(P, [s1, s2, s3, 0.0, 0.0, k3], u_c, R, side)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


@pytest.mark.parametrize("R", [0.025, 0.028, 0.030, 0.031, 0.032, 0.036, 0.045, 0.055])
def test_the_curl_gain_is_raised_where_the_curvature_limit_caps_the_wrap(R):
    # Where the wrap's set point is capped at WRAP_CURVATURE_CAP k_max (of these radii,
    # R <= 32 mm), the curl's gain K is raised so that the rate it asks for at the hug
    # half-way along the arc, K (|k_wrap| - k_hug), is the rate clip r_max, within [the
    # tuning's K, CAPPED_CURL_GAIN_MAX]; uncapped wraps keep the tuning's K (and ask for
    # 24-30 1/(m s) there). k_hug = 1 / (R + r_arm(u_m)), u_m = (u_c + 3) / 2, by hand
    # here (the rest geometry: sections 1-2 0.58 m long, section 3 0.26 m).
    from octarm_mj.planning.planner import WRAP_CURVATURE_CAP
    from octarm_mj.planning.wrap import CURL_WEIGHTS
    from octarm_mj.plant.mujoco.mjcf import collision_radius
    from octarm_mj.scenarios.grasp.design import (
        CAPPED_CURL_GAIN_MAX,
        GraspTuning,
        capped_curl_gain,
        planned_tuning,
    )

    p, tn = ArmParams(), GraspTuning()
    plan = plan_grasp(p, GraspObject(0.48, -0.05, R, 0.1, 0.5))
    k_hug = 1.0 / (R + collision_radius(p, 0.58 + 0.5 * (plan.u_touch - 2.0 + 1.0) * 0.26))
    excess = abs(plan.k_wrap) - k_hug
    gain = capped_curl_gain(p, tn, plan, R)
    planned = planned_tuning(tn, plan, p, radius=R)
    assert planned.curl_gain == gain
    # From contact on every grasp weights its task inverse as the curl does.
    assert tn.contact_task_weights == CURL_WEIGHTS and planned.contact_task_weights == CURL_WEIGHTS
    capped = abs(plan.k_wrap) >= WRAP_CURVATURE_CAP * p.max_curvature[2] - 1e-9
    assert capped == (R <= 0.032)
    if not capped:
        assert gain == tn.curl_gain
        assert 24.0 < tn.curl_gain * excess < 30.0
    elif excess <= tn.curl_max_rate / CAPPED_CURL_GAIN_MAX:
        assert gain == CAPPED_CURL_GAIN_MAX
    else:
        assert tn.curl_gain < gain < CAPPED_CURL_GAIN_MAX
        assert gain * excess == pytest.approx(tn.curl_max_rate, rel=1e-9)
