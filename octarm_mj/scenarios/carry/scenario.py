"""Scenario ``carry``: grasp a cylinder, carry it across the table to a goal, let it go.

1. *Approach, contact, wrap*: as the planned grasp (:mod:`octarm_mj.scenarios.grasp.scenario`).
2. *Carry*: the held point u_c, the task point of eq. (10) since contact, follows a
   minimum-jerk path that translates its pose at contact by the goal's offset from the
   object. The held point is what eq. (10) controls (its pose and Jacobian are the
   model's). The object's centre as the arm's measured shape shows it
   (:func:`~octarm_mj.scenarios.carry.events.measured_centre`) is fed back: the path is shifted so
   that this centre follows the object's path to the goal, then holds there for
   ``CARRY_SETTLE_S``. The object slides on the table with its friction; the arm holds
   it against that load.
3. *Release*: the held point stays where the model sees it, sections 1-2 hold their
   posture, and the tip section is vented: its forces ramp to zero and it uncurls and
   shortens on its own elasticity. The release ends once the arm has let go (no force
   on the object for ``RELEASE_CLEAR_STEPS`` control steps), or 4 s in.
4. *Retract*: a configuration path to a bending (k1, k2) that leaves the arm 7 cm clear
   of the object where the model believes it (or as clear as the grid gets), the tip
   section still venting; it ends no earlier than the vent.

Success: the object slips at most 1 cm relative to the held point during the carry
(MuJoCo's poses of both), ends within 1 cm of the goal, upright (tilt <= 10 deg), moved
<= 5 mm during the release and retract, and the arm's surface ends >= 5 cm from it; the
grasp's own criteria held (wrap >= 180 deg at the end of the wrap, penetration <= 2 mm);
no section beyond 1.02x a limit; and the object never strays 5 cm from the segment from
its placement to the goal (else it is lost).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from octarm_mj.planning.planner import GraspObject, InfeasiblePlacement, plan_grasp
from octarm_mj.scenarios.base import ScenarioResult, infeasible_result
from octarm_mj.scenarios.carry.events import CARRY, CARRY_PHASES, DONE, RELEASE, CarryEvents
from octarm_mj.scenarios.config import EpisodeConfig
from octarm_mj.scenarios.criteria import (
    Criterion,
    grasp_run_end,
    judge,
    limits_criterion,
    lost_criterion,
    penetration_criterion,
    wrap_criterion,
)
from octarm_mj.scenarios.grasp.scenario import finish, plan_of, run_recorded
from octarm_mj.scenarios.metrics import (
    fmt_mm,
    limit_line,
    limit_ratios,
    object_excursion_of,
    saturation_line,
    saturation_shares,
)

__all__ = ["carry_metrics", "check", "events_for", "run", "summary_lines"]

DEFAULT_OBJECT = (0.52, -0.12, 0.035)  # [m] x, y, R when the configuration names none
DEFAULT_GOAL = (0.50, 0.06)  # [m]
GOAL_DISTANCE = (0.10, 0.25)  # [m] supported distance of the goal from the object
PLACE_TOL_M = 0.01
TILT_MAX_DEG = 10.0
RELEASE_MOVE_MAX_M = 0.005
SLIP_MAX_M = 0.01  # [m] the object's slip relative to the held point during the carry
CLEARANCE_MIN_M = 0.05


def object_and_goal(cfg: EpisodeConfig) -> tuple[GraspObject, tuple[float, float]]:
    """The configuration's object and goal (the defaults where it names none)."""
    if cfg.object.x is None or cfg.object.y is None:
        x, y, r = DEFAULT_OBJECT
    else:
        x, y, r = cfg.object.x, cfg.object.y, cfg.object.radius
    goal = DEFAULT_GOAL if cfg.goal.x is None or cfg.goal.y is None else (cfg.goal.x, cfg.goal.y)
    return GraspObject(x, y, r, cfg.object.mass, cfg.object.friction), goal


def with_object(cfg: EpisodeConfig) -> EpisodeConfig:
    """``cfg`` with the object's place and radius filled in (the carry's defaults)."""
    obj, goal = object_and_goal(cfg)
    return cfg.updated(
        **{
            "object.x": obj.x,
            "object.y": obj.y,
            "object.radius": obj.radius,
            "goal.x": goal[0],
            "goal.y": goal[1],
        }
    )


def check(cfg: EpisodeConfig) -> None:
    """Raise ValueError naming why the carry cannot be done (before simulating): the grasp
    is infeasible, the goal is too close or too far, or the arm cannot hold the object at
    the goal or half-way (each planned as a grasp on the analytic model)."""
    obj, goal = object_and_goal(cfg)
    where = f"({obj.x:g}, {obj.y:g}) m"
    try:
        side = plan_grasp(cfg.model_params(), obj).side
    except InfeasiblePlacement as exc:
        raise ValueError(f"the object at {where} cannot be grasped: {exc}") from None
    check_goal(cfg, obj, goal, side)


def check_goal(cfg: EpisodeConfig, obj: GraspObject, goal: tuple[float, float], side: int) -> None:
    """Raise ValueError naming why ``goal`` [m] cannot be reached with ``obj`` held by a
    grasp on ``side`` (+1 / -1): too close, too far, or no grasp half-way or there."""
    d = math.hypot(goal[0] - obj.x, goal[1] - obj.y)
    if not GOAL_DISTANCE[0] <= d <= GOAL_DISTANCE[1]:
        lo, hi = GOAL_DISTANCE
        raise ValueError(
            f"the goal ({goal[0]:g}, {goal[1]:g}) m is {d:.3f} m from the object (need {lo:g}-{hi:g} m)"
        )
    for f in (0.5, 1.0):
        gx, gy = obj.x + f * (goal[0] - obj.x), obj.y + f * (goal[1] - obj.y)
        try:
            plan_grasp(cfg.model_params(), GraspObject(gx, gy, obj.radius, obj.mass, obj.friction), side=side)
        except (InfeasiblePlacement, ValueError) as exc:
            raise ValueError(
                f"the goal ({goal[0]:g}, {goal[1]:g}) m is unreachable with the object held: {exc}"
            ) from None


def events_for(obj: GraspObject, goal: tuple[float, float]) -> Callable[..., CarryEvents]:
    """The carry's state machine for ``obj`` and ``goal`` [m], as the builder
    :func:`~octarm_mj.scenarios.grasp.scenario.run_grasp` takes (``events``)."""
    return lambda model, params, tuning, cyl: CarryEvents(
        model, params, tuning, cyl, goal=goal, planned_center=(obj.x, obj.y)
    )


def carry_metrics(log: Any, ev: CarryEvents, cfg: EpisodeConfig) -> dict[str, Any]:
    """The carry's measures and its success (module docstring)."""
    te = np.asarray(ev.track_err)
    placed = None if ev.final_center is None else float(np.linalg.norm(ev.final_center - ev.goal))
    sim_t = float(log.t[-1] - log.t[0]) if len(log.t) else 0.0
    m: dict[str, Any] = {
        "scenario": "carry",
        "status": log.status,
        "message": log.message,
        "seed": cfg.seed,
        "segments": cfg.plant.segments,
        "snr_db": cfg.noise.snr_db,
        "duration_s": sim_t,
        "wall_s": log.wall_s,
        "realtime_factor": sim_t / log.wall_s if log.wall_s > 0 else float("nan"),
        "object": [ev.cyl.pos[0], ev.cyl.pos[1], ev.cyl.radius],
        "goal": ev.goal.tolist(),
        "contact_time_s": ev.contact_time,
        "contact_u": ev.contact_u,
        "wrap_angle_deg": ev.wrap_deg if ev.phase >= CARRY else None,
        "object_moved_before_wrap_m": ev.moved_before_wrap,
        "max_penetration_m": ev.max_penetration,
        "carry_path_rms_m": float(np.sqrt(np.mean(te**2))) if len(te) else None,
        "carry_path_max_m": float(te.max()) if len(te) else None,
        "slip_during_carry_m": ev.slip_max if ev.phase > CARRY else None,
        "centre_estimate_error_m": ev.centre_error,
        "placement_error_m": placed,
        "tilt_max_deg": ev.tilt_max_deg,
        "release_motion_m": ev.release_move if ev.phase > RELEASE else None,
        "release_duration_s": ev.t_retract0 - ev.t_release0 if ev.phase > RELEASE else None,
        "arm_clearance_m": ev.final_gap,
        "object_excursion_m": object_excursion_of(log, ev, ev.goal),
        **limit_ratios(cfg.plant.arm, log.q_hat),
        **saturation_shares(log, ev.model, CARRY_PHASES),
        "warnings": log.warnings,
    }
    ended, end_reason = grasp_run_end(
        log, ev, done=DONE, unfinished=f"run ended in the {CARRY_PHASES[ev.phase]} phase"
    )
    judge(
        m,
        ended=ended,
        end_reason=end_reason,
        loop_failed=log.status not in ("ok", "stopped"),
        required={k: m[k] for k in ("carry_path_rms_m", "carry_path_max_m", "slip_during_carry_m")},
        first=[lost_criterion(m["object_excursion_m"])],
        criteria=[
            wrap_criterion(m["wrap_angle_deg"]),
            Criterion(
                "slip_during_carry_m", m["slip_during_carry_m"], SLIP_MAX_M, at_most=True, reason="slipped"
            ),
            penetration_criterion(m["max_penetration_m"]),
            Criterion(
                "placement_error_m",
                placed,
                PLACE_TOL_M,
                at_most=True,
                reason="placed more than 1 cm off the goal",
            ),
            Criterion("tilt_max_deg", ev.tilt_max_deg, TILT_MAX_DEG, at_most=True, reason="tipped over"),
            Criterion(
                "release_motion_m",
                m["release_motion_m"],
                RELEASE_MOVE_MAX_M,
                at_most=True,
                reason="moved in the release",
            ),
            Criterion(
                "arm_clearance_m", ev.final_gap, CLEARANCE_MIN_M, at_most=False, reason="arm not clear of it"
            ),
            limits_criterion(m),
        ],
    )
    return m


def run(
    cfg: EpisodeConfig, *, out: str | None = None, video: bool = False, progress: bool = False
) -> ScenarioResult:
    """The registry's entry: the carry of ``cfg`` (its object and goal, or the defaults)."""
    t0 = time.perf_counter()
    cfg = with_object(cfg)
    obj, goal = object_and_goal(cfg)
    try:
        plan = plan_of(cfg)
        assert plan is not None  # with_object gave it an object
        check_goal(cfg, obj, goal, plan.side)
    except InfeasiblePlacement as exc:
        return infeasible_result(cfg, exc)
    except ValueError as exc:
        return infeasible_result(cfg, InfeasiblePlacement("goal", str(exc)))
    log, ev, xml, finish_video = run_recorded(
        cfg,
        out=out,
        video=video,
        progress=progress,
        plan=plan,
        name="carry",
        phases=CARRY_PHASES,
        snapshots=(0.0, 4.0, 10.0, 14.0),
        events=events_for(obj, goal),
        goal=goal,
    )
    assert isinstance(ev, CarryEvents)
    m = carry_metrics(log, ev, cfg)
    video_info = finish_video()
    return finish(
        m,
        cfg,
        log,
        ev,
        xml,
        plan,
        name="carry",
        video_info=video_info,
        t0=t0,
        out=out,
        video=video,
    )


def summary_lines(m: dict[str, Any], out: str) -> list[str]:
    """What the command line prints after a carry."""
    if m.get("status") == "infeasible":
        return []
    lines = []
    if m.get("wrap_angle_deg") is not None:
        lines.append(
            f"  contact at t = {m['contact_time_s']:.3f} s, u_c = {m['contact_u']:.3f}; "
            f"wrap {m['wrap_angle_deg']:.0f} deg"
        )
    if m.get("carry_path_rms_m") is not None:
        lines.append(
            f"  carry: object path RMS {fmt_mm(m['carry_path_rms_m'])}, max {fmt_mm(m['carry_path_max_m'])}; "
            f"slip {fmt_mm(m['slip_during_carry_m'])}; tilt up to {m['tilt_max_deg']:.1f} deg"
        )
    if m.get("placement_error_m") is not None:
        lines.append(
            f"  placed {fmt_mm(m['placement_error_m'])} from the goal; moved {fmt_mm(m['release_motion_m'])} "
            f"in the release; arm {fmt_mm(m['arm_clearance_m'], 0)} clear"
        )
    return [*lines, *limit_line(m), *saturation_line(m)]
