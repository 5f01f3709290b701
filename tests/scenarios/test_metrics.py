"""The scenario metrics on constructed inputs whose right answer is known: the wrap angle
and its inner gap, touching points and contact coordinates on a small MuJoCo scene, the
contact-point drift, the success logic, the hold and grip tests' forces, the sweep's
episode draw, rows, summary and Wilson interval."""

from __future__ import annotations

import csv
import math
from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

import octarm_mj  # noqa: F401  (MUJOCO_GL before mujoco)
from octarm_mj.model.kinematics import pose
from octarm_mj.model.params import ArmParams
from octarm_mj.plant.mujoco.hardware import material_pose, qpos_from_q
from octarm_mj.plant.mujoco.mjcf import Cylinder, build_mjcf
from octarm_mj.scenarios.config import EpisodeConfig
from octarm_mj.scenarios.criteria import Criterion, judge
from octarm_mj.scenarios.grasp.contact import (
    FORCE_MIN,
    ContactWindow,
    column_median,
    contact_u,
    touching_points,
    wrap_angle_deg,
    wrap_gaps_deg,
)
from octarm_mj.scenarios.grasp.design import GraspTuning, arm_radius, design_grasp
from octarm_mj.scenarios.grasp.hold import (
    GRIP_MAX_NET,
    GRIP_SETTLE_S,
    HOLD_FORCE_FACTOR,
    RAMP_RATE,
    GripTest,
    hold_force,
    push,
)
from octarm_mj.scenarios.metrics import (
    contact_point_drift,
    limit_line,
    limit_ratios,
    saturation_line,
    saturation_shares,
)
from octarm_mj.scenarios.specs import GoalSpec, ObjectSpec, TimingSpec
from octarm_mj.sweep import FIELDS, RANGES, draw_episodes
from octarm_mj.sweep.summary import summarize, wilson_interval


def _circle(center, degs, r=0.05):
    return np.array(
        [[center[0] + r * math.cos(math.radians(d)), center[1] + r * math.sin(math.radians(d))] for d in degs]
    )


# --- limits ----------------------------------------------------------------------------
def test_saturation_shares_count_the_steps_at_either_end_of_each_motors_range():
    model = mujoco.MjModel.from_xml_string(build_mjcf(ArmParams(), segments=4))
    lo, hi = model.actuator_ctrlrange[:6, 0], model.actuator_ctrlrange[:6, 1]
    ctrl = np.zeros((10, model.nu))
    ctrl[:4, 5] = hi[5]  # moment3 at its upper limit in 4 of phase 0's 5 rows
    ctrl[5:, 0] = lo[0]  # force1 at its lower limit for all of phase 1
    ctrl[9] = np.nan  # a row without a command is not counted
    phase = np.array([0] * 5 + [1] * 5)
    m = saturation_shares(SimpleNamespace(ctrl=ctrl, phase=phase), model, ("move", "hold"))
    assert m["saturation_share"]["moment3"] == pytest.approx(4 / 9)
    assert m["saturation_share"]["force1"] == pytest.approx(4 / 9)
    assert m["saturation_share_by_phase"]["move"] == dict.fromkeys(
        ["force1", "force2", "force3", "moment1", "moment2"], 0.0
    ) | {"moment3": 0.8}
    assert m["saturation_share_by_phase"]["hold"]["force1"] == 1.0
    lines = saturation_line(m)
    assert lines[0].startswith("  moment3 at its limit: move 80 % of the control steps")
    assert lines[1].startswith("  force1 at its limit: hold 100 % of the control steps")
    assert saturation_line({"saturation_share": dict.fromkeys(["force1"], 0.001)}) == []
    # a grip that only exists at the tip motor's limit says so
    at_cap = {"success": True, "saturation_share_by_phase": {"grip test": {"moment3": 0.66}}}
    assert saturation_line(at_cap)[-1].startswith(
        "  the grip holds with the tip section's moment at its limit for 66 %"
    )
    assert len(saturation_line(at_cap | {"success": False})) == 1


def test_limit_ratios_are_the_largest_excursions_over_the_limits():
    p = ArmParams()  # max lengths 0.40, 0.38, 0.36 m; max curvatures 8, 12, 20 1/m
    q = np.array(
        [
            [0.30, 0.28, 0.40, 1.0, -6.0, 10.0],
            [0.20, 0.19, 0.26, -4.0, 3.0, -25.0],
            [np.nan, 9.0, 9.0, 99.0, 99.0, 99.0],  # a non-finite row is no reading
        ]
    )
    r = limit_ratios(p, q)
    np.testing.assert_allclose(
        r["section_length_max_ratio"], [0.30 / 0.40, 0.28 / 0.38, 0.40 / 0.36], rtol=1e-12
    )
    np.testing.assert_allclose(
        r["section_curvature_max_ratio"], [4.0 / 8.0, 6.0 / 12.0, 25.0 / 20.0], rtol=1e-12
    )
    np.testing.assert_allclose(  # min lengths 0.22, 0.21, 0.20 m
        r["section_length_min_ratio"], [0.22 / 0.20, 0.21 / 0.19, 0.20 / 0.26], rtol=1e-12
    )
    assert r["length_limit_ratio"] == pytest.approx(0.40 / 0.36, rel=1e-12)
    assert r["limit_max_ratio"] == pytest.approx(25.0 / 20.0, rel=1e-12)
    assert limit_line(r) == [
        "  limits: section 3 1.11x its length limit, section 1 1.10x its shortest length limit, "
        "section 2 1.11x its shortest length limit, section 3 1.25x its curvature limit "
        "(MuJoCo's limits are soft; a success allows at most 1.02x)"
    ]
    assert limit_line(limit_ratios(p, np.array([[0.30, 0.28, 0.30, 0.0, 0.0, 0.0]]))) == []
    assert limit_ratios(p, np.full((3, 6), np.nan)) == {
        "section_length_max_ratio": None,
        "section_length_min_ratio": None,
        "section_curvature_max_ratio": None,
        "length_limit_ratio": None,
        "limit_max_ratio": None,
    }


# --- wrap angle ------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("degs", "wrap", "inner"),
    [
        ([0, 90, 180], 180.0, 90.0),  # open side 180 deg
        ([0, 60, 120, 180, 240], 240.0, 60.0),
        ([10, 20, 200, 210], 180.0, 160.0),  # two clusters: the 180 deg gap is the open side
        ([-170, 170], 20.0, 20.0),  # across +-180 deg; with 2 points the gap is the wrap
        ([0, 1, 2, 3, 4, 90, 180, 270], 360.0 - 90.0, 90.0),
        ([45], 0.0, 0.0),
        ([], 0.0, 0.0),
    ],
)
def test_wrap_angle_and_inner_gap_closed_form(degs, wrap, inner):
    c = np.array([0.3, -0.2])
    w, g = wrap_gaps_deg(c, _circle(c, degs).reshape(-1, 2))
    assert w == pytest.approx(wrap, abs=1e-9)
    assert g == pytest.approx(inner, abs=1e-9)
    assert wrap_angle_deg(c, _circle(c, degs).reshape(-1, 2)) == pytest.approx(wrap, abs=1e-9)


def test_wrap_angle_is_independent_of_radius_and_order():
    c = np.zeros(2)
    a = _circle(c, [5, 100, 230], r=0.03)
    b = _circle(c, [230, 5, 100], r=0.09)
    assert wrap_gaps_deg(c, a) == pytest.approx(wrap_gaps_deg(c, b), abs=1e-12)


def test_contact_window_points_are_the_force_carrying_ones_oldest_first():
    """ContactWindow.points against a plain gather of its ring, after it has wrapped round
    and grown: every contact above FORCE_MIN, in slot order from the oldest, bit for bit."""
    rng = np.random.default_rng(3)
    w = ContactWindow(steps=5, cap=4)
    added = []
    for _ in range(13):  # more steps than slots; some steps with more contacts than cap
        m = int(rng.integers(0, 7))
        pos = rng.normal(size=(m, 3))
        f = rng.choice([0.0, 0.5 * FORCE_MIN, FORCE_MIN, 2 * FORCE_MIN, 1.0], size=m)
        w.add(pos, f)
        added.append((pos, f))
    want = np.concatenate([p[f > FORCE_MIN, :2] for p, f in added[-5:]])
    got = w.points()
    assert got.shape == want.shape
    assert np.array_equal(got, want)
    assert ContactWindow().points().shape == (0, 2)
    c = np.array([0.1, -0.2])
    assert w.wrap_deg(c) == pytest.approx(wrap_angle_deg(c, want), abs=1e-9)
    assert ContactWindow().wrap_deg(c) == 0.0


@pytest.mark.parametrize("n", [1, 2, 3, 4, 7, 10])
def test_column_median_is_numpys_bit_for_bit(n):
    a = np.random.default_rng(n).normal(size=(n, 2))
    assert np.array_equal(column_median(a), np.median(a, axis=0))
    a[n // 2, 1] = np.nan  # a NaN in a column makes its median NaN, as numpy's
    assert np.array_equal(column_median(a), np.median(a, axis=0), equal_nan=True)


# --- geometry on a MuJoCo scene ---------------------------------------------------------
@pytest.fixture(scope="module")
def touching_scene():
    """The grasp scene at the design's touching configuration (cylinder 2 mm clear of u_touch)."""
    cfg, tn = EpisodeConfig(), GraspTuning()
    _, _, cyl = design_grasp(cfg.plant.arm, cfg, tn)
    m = mujoco.MjModel.from_xml_string(build_mjcf(cfg.plant.arm, 10, "grasp", cylinder=cyl))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, 0)
    d.qpos[:] = qpos_from_q(m, np.array(tn.q_touch), qpos=d.qpos)
    mujoco.mj_forward(m, d)
    return m, d, cyl, tn


def test_touching_points_lie_on_the_cylinder_facing_the_contact(touching_scene):
    m, d, cyl, tn = touching_scene
    assert len(touching_points(m, d, tol=1e-3)) == 0  # designed 2 mm clear
    pts = touching_points(m, d, tol=5e-3)
    assert len(pts) >= 1
    c = np.array(cyl.pos)
    np.testing.assert_allclose(np.hypot(*(pts - c).T), cyl.radius, atol=1e-6)  # on the surface
    x = pose(np.array(tn.q_touch), tn.u_touch)
    toward_arm = math.degrees(math.atan2(x[1] - c[1], x[0] - c[0]))
    bearings = np.degrees(np.arctan2(pts[:, 1] - c[1], pts[:, 0] - c[0]))
    # within the angle one arm link (~3 cm) subtends from the centre
    assert np.abs((bearings - toward_arm + 180) % 360 - 180).min() < 25.0


def test_design_places_the_cylinder_2mm_clear_of_u_touch():
    cfg, tn = EpisodeConfig(), GraspTuning()
    _, _, cyl = design_grasp(cfg.plant.arm, cfg, tn)
    x = pose(np.array(tn.q_touch), tn.u_touch)
    gap = math.dist(x[:2], cyl.pos) - cyl.radius - arm_radius(cfg.plant.arm, tn.u_touch)
    assert gap == pytest.approx(0.002, abs=1e-12)


@pytest.mark.parametrize("u", [0.4, 1.5, 2.1, 2.75])
def test_contact_u_recovers_the_material_coordinate(touching_scene, u):
    m, d, _, _ = touching_scene
    p = material_pose(m, d, np.array([u]))[0]
    assert contact_u(m, d, p[:2]) == pytest.approx(u, abs=2e-3)  # the fine grid's step is 1.25e-4


# --- drift and success logic ------------------------------------------------------------
def test_contact_point_drift_counts_only_wrap_and_hold_rows():
    t = np.arange(6) * 1e-3
    phase = np.array([0, 0, 1, 1, 2, 4])
    x_mj = np.zeros((6, 3))
    x_mj[1, :2] = (0.5, 0.0)  # approach: ignored (its next row starts the wrap)
    x_mj[3, :2] = (0.0, 0.004)
    x_mj[4, :2] = (0.003, 0.0)
    x_mj[5, :2] = (0.006, 0.0)  # follows a hold-phase row: counted
    log = SimpleNamespace(t=t, phase=phase, x_mj=x_mj)
    assert contact_point_drift(log, np.zeros(3)) == pytest.approx(0.006)
    assert math.isnan(contact_point_drift(log, None))


def _judge(**kw):
    m: dict = {}
    base = {
        "ended": True,
        "end_reason": "diverged",
        "required": {"a": 1.0},
        "criteria": [Criterion("w", 200.0, 180.0, at_most=False, reason="wrap below 180 deg")],
    }
    base.update(kw)
    judge(m, **base)
    return m


def test_success_logic():
    assert _judge()["success"] is True and _judge()["reason"] == "ok"
    assert _judge(ended=False)["reason"] == "diverged"
    assert _judge(required={"a": math.nan})["reason"] == "non-finite a"
    assert _judge(required={"a": math.inf})["success"] is False
    low = [Criterion("w", 179.9, 180.0, at_most=False, reason="wrap below 180 deg")]
    assert _judge(criteria=low)["reason"] == "wrap below 180 deg"
    nan = [Criterion("h", math.nan, 0.01, at_most=True, reason="slipped")]
    m = _judge(criteria=nan)
    assert m["success"] is False and m["criteria"]["h"] == {
        "value": None,
        "limit": 0.01,
        "at_most": True,
        "passed": False,
    }
    two = [
        Criterion("h", 0.02, 0.01, at_most=True, reason="slipped"),
        Criterion("p", 0.003, 0.002, at_most=True, reason="penetration above 2 mm"),
    ]
    m = _judge(criteria=two)
    assert m["reason"] == "slipped" and not m["criteria"]["p"]["passed"]
    edge = [Criterion("h", 0.01, 0.01, at_most=True, reason="slipped")]
    assert _judge(criteria=edge)["success"] is True  # the limit itself passes


def test_short_tip_run_fails_instead_of_reporting_nan_as_success():
    from octarm_mj.scenarios import run_episode

    m = run_episode(EpisodeConfig(scenario="tip", timing=TimingSpec(duration=0.05)))
    assert m["success"] is False and "error window" in m["reason"]


# --- hold and grip tests ----------------------------------------------------------------
def test_hold_force_and_schedule():
    cyl = Cylinder(pos=(0.5, 0.2), radius=0.035, mass=0.1, friction=0.5)
    f = hold_force(cyl)
    assert f == pytest.approx(HOLD_FORCE_FACTOR * 0.5 * 0.1 * 9.81)
    np.testing.assert_allclose(push(0.1, f), (f, 0.0))
    np.testing.assert_allclose(push(0.7, f), (0.0, 0.0))  # settling
    np.testing.assert_allclose(push(0.9 * 2 + 0.1, f), f * np.array([0.0, 1.0]), atol=1e-12)  # 90 deg
    assert push(8 * 0.9, f) is None


def test_grip_test_reports_the_net_force_at_a_1cm_slip():
    g = GripTest(friction_limit=0.5)
    dt, t, c = 1e-3, 0.0, np.zeros(2)
    # A cylinder that starts to move when the net push reaches 1 N (0.2 s into the ramp),
    # at 10 cm/s along the push; it is put back during each release.
    start, moved = None, np.zeros(2)
    while not g.done and t < 20:
        f = g.step(t, c + moved)
        net = np.linalg.norm(f) - 0.5 if np.linalg.norm(f) > 0 else -1.0
        if net >= 1.0:
            start = t if start is None else start
            moved = moved + 0.1 * dt * f / np.linalg.norm(f)
        elif net < 0 and np.linalg.norm(f) == 0:
            start, moved = None, np.zeros(2)
        t += dt
    assert g.done
    # slips 1 cm after 0.1 s of motion: at a net 1 N + RAMP_RATE * 0.1 s
    np.testing.assert_allclose(g.grip_net_N, 1.0 + RAMP_RATE * 0.1, atol=2 * RAMP_RATE * dt)
    assert not g.capped.any()
    # 8 ramps of 0.3 s and 7 releases between them; each of the 15 stages ends on the
    # first 1 ms step past its condition
    assert t == pytest.approx(8 * (1.0 + RAMP_RATE * 0.1) / RAMP_RATE + 7 * GRIP_SETTLE_S, abs=0.02)


def test_grip_test_caps_an_unbreakable_grip():
    g = GripTest(friction_limit=0.5)
    t = 0.0
    while not g.done:
        g.step(t, np.zeros(2))
        t += 1e-3
    np.testing.assert_allclose(g.grip_net_N, GRIP_MAX_NET)
    assert g.capped.all()


# --- sweep --------------------------------------------------------------------------------
def test_wilson_interval_matches_scipy_including_the_edges():
    from scipy.stats import binomtest

    for k, n in [(0, 10), (10, 10), (193, 200), (3, 200), (1, 1), (50, 100)]:
        ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
        lo, hi = wilson_interval(k, n, z=1.959963984540054)
        assert lo == pytest.approx(ci.low, abs=1e-12) and hi == pytest.approx(ci.high, abs=1e-12)
    assert all(math.isnan(x) for x in wilson_interval(0, 0))


def test_draw_episodes_is_seeded_latin_hypercube_with_distinct_noise_seeds():
    a, b = draw_episodes(20, seed=0), draw_episodes(20, seed=0)
    c = draw_episodes(20, seed=1)
    assert a == b and a != c
    for knob, (lo, hi) in RANGES.items():
        x = np.array([e["knobs"][knob] for e in a])
        assert np.all((lo <= x) & (x <= hi))
        # Latin hypercube: exactly one sample in each of the 20 strata of every knob
        assert sorted(np.floor((x - lo) / (hi - lo) * 20).astype(int).tolist()) == list(range(20))
    assert not {e["config"]["seed"] for e in a} & {e["config"]["seed"] for e in c}
    EpisodeConfig.from_dict(a[0]["config"])  # a valid configuration


def test_episode_row_reports_failed_criteria(monkeypatch):
    import octarm_mj.scenarios.base as base
    from octarm_mj.sweep import episode_row

    fake = {
        "success": False,
        "reason": "slipped",
        "status": "stopped",
        "ran_to_end": True,
        "criteria": {"wrap_angle_deg": {"passed": True}, "hold_test_max_displacement_m": {"passed": False}},
        "hold_test_max_displacement_m": 0.012,
    }
    monkeypatch.setattr(base, "run_episode", lambda cfg: dict(fake))
    row = episode_row(draw_episodes(1)[0])
    assert set(row) == set(FIELDS)
    assert row["failed_criteria"] == "hold_test_max_displacement_m" and row["reason"] == "slipped"

    def boom(cfg):
        raise RuntimeError("x")

    monkeypatch.setattr(base, "run_episode", boom)
    row = episode_row(draw_episodes(1)[0])
    assert row["success"] is False and row["reason"] == "crashed"


@pytest.mark.episode
def test_summary_counts_criteria_and_reports_distributions_where_defined(tmp_path):
    rows = [
        {"episode": 0, "success": "True", "reason": "ok", "ran_to_end": "True", "failed_criteria": "",
         "wrap_angle_deg": 300, "hold_test_max_displacement_m": 0.005, "max_penetration_m": 0.001},
        {"episode": 1, "success": "False", "reason": "slipped", "ran_to_end": "True",
         "failed_criteria": "hold_test_max_displacement_m;max_penetration_m",
         "wrap_angle_deg": 250, "hold_test_max_displacement_m": 20.9, "max_penetration_m": 0.003},
        {"episode": 2, "success": "False", "reason": "diverged", "ran_to_end": "False", "failed_criteria": "",
         "wrap_angle_deg": "", "hold_test_max_displacement_m": "nan", "max_penetration_m": "0.0005"},
        {"episode": 3, "success": "True", "reason": "ok", "ran_to_end": "True", "failed_criteria": "",
         "wrap_angle_deg": 280, "hold_test_max_displacement_m": 0.007, "max_penetration_m": 0.0015},
    ]  # fmt: skip
    path = tmp_path / "results.csv"
    keys = list(rows[0])
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
        f.write("4,0.9,tor")  # a torn last row: skipped, not a crash
    s = summarize(str(path), str(tmp_path), ranges={}, design_seed=7)
    assert (s["episodes"], s["successes"], s["ran_to_the_end"]) == (4, 2, 3)
    assert s["failed_criterion"] == {"hold_test_max_displacement_m": 1, "max_penetration_m": 1}
    hold = s["metrics"]["hold_test_max_displacement_m"]
    assert hold["successes"]["median"] == pytest.approx(6.0)  # mm, not dragged by the 20.9 m slip
    assert hold["measured"]["n"] == 3
    assert s["reasons"] == {"ok": 2, "slipped": 1, "diverged": 1}
    text = (tmp_path / "summary.md").read_text()
    assert "design seed 7" in text and "max_penetration_m: 1" in text


@pytest.mark.episode
def test_carry_design_places_feasible_goals_at_the_drawn_distance():
    import math

    from octarm_mj.scenarios.carry.scenario import check
    from octarm_mj.sweep.design import GOAL_RANGES

    eps = draw_episodes(6, scenario="carry", seed=5, design="carry")
    assert eps == draw_episodes(6, scenario="carry", seed=5, design="carry")  # deterministic
    for e in eps:
        k, c = e["knobs"], e["config"]
        d = math.hypot(c["goal_x"] - c["object_x"], c["goal_y"] - c["object_y"])
        assert math.isclose(d, k["goal_dist_m"], rel_tol=1e-12)
        assert GOAL_RANGES["goal_dist_m"][0] <= d <= GOAL_RANGES["goal_dist_m"][1]
        a = math.degrees(math.atan2(c["goal_y"] - c["object_y"], c["goal_x"] - c["object_x"]))
        assert math.isclose(a, k["goal_dir_deg"], abs_tol=1e-9)
        assert (k["goal_x"], k["goal_y"]) == (c["goal_x"], c["goal_y"])
        check(EpisodeConfig.from_dict(c))  # the carry's own pre-checks accept it


def test_a_carry_with_an_infeasible_goal_is_reported_not_simulated():
    from octarm_mj.scenarios import run_episode

    m = run_episode(
        EpisodeConfig(scenario="carry", object=ObjectSpec(x=0.5, y=0.0), goal=GoalSpec(x=0.95, y=0.0))
    )
    assert m["status"] == "infeasible" and not m["success"]
    assert m["reason"] == "infeasible placement: goal", m["reason"]


@pytest.mark.parametrize("friction", [0.5, 1e9])
def test_the_slide_without_the_arm_ends_in_its_steps(friction):
    """A fixed number of steps, whatever MuJoCo does with its clock (it resets data.time
    where the simulation goes unstable, as a friction of 1e9 makes it): the check ends
    within a minute and returns a number (NaN where MuJoCo flagged the instability); a
    sane cylinder slides away."""
    import threading

    from octarm_mj.scenarios.grasp.hold import hold_force, slide_without_arm

    cyl = Cylinder(pos=(0.6, 0.2), radius=0.035, friction=friction)
    xml = build_mjcf(ArmParams(), 4, "grasp", cylinder=cyl)
    got: list[float] = []
    push = hold_force(cyl)  # 1.25 mu m g: 1.2e9 N for mu = 1e9
    worker = threading.Thread(target=lambda: got.append(slide_without_arm(xml, push)), daemon=True)
    worker.start()
    worker.join(60.0)
    assert not worker.is_alive() and len(got) == 1 and isinstance(got[0], float)
    if friction == 0.5:
        assert got[0] > 0.05
