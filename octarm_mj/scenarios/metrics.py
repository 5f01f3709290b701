"""Metrics of the MuJoCo scenarios: what each run measured, judged by the shared
success logic of :mod:`octarm_mj.scenarios.criteria`."""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import numpy as np

from octarm_mj.plant.mujoco.hardware import arm_index
from octarm_mj.plant.mujoco.loop import MjLog
from octarm_mj.scenarios.criteria import (
    HOLD_MAX_M,
    LIMIT_MAX_RATIO,
    Criterion,
    finite,
    grasp_run_end,
    grip_criterion,
    judge,
    limits_criterion,
    lost_criterion,
    object_excursion,
    penetration_criterion,
    wrap_criterion,
)
from octarm_mj.scenarios.grasp.events import DONE, HOLD, PHASES, GraspEvents
from octarm_mj.scenarios.grasp.hold import G

__all__ = [
    "adaptation_metrics",
    "contact_point_drift",
    "error_stats",
    "fmt_mm",
    "grasp_metrics",
    "object_excursion_of",
    "limit_line",
    "limit_ratios",
    "record_adaptation",
    "saturation_line",
    "saturation_shares",
    "tip_metrics",
    "TIP_TARGET_M",
    "TIP_WINDOW_S",
]

TIP_WINDOW_S = 5.0  # [s] tip errors are measured from this time on (transient excluded)
TIP_TARGET_M = 0.01  # [m] the tip's RMS error target under model mismatch


def error_stats(err: np.ndarray, window: np.ndarray) -> dict[str, float]:
    """``tip_rms_error_m`` and ``tip_max_error_m`` of error norms ``err`` [m] over a boolean
    window (NaN if the window is empty, e.g. a run that stopped early)."""
    if not window.any():
        return {"tip_rms_error_m": float("nan"), "tip_max_error_m": float("nan")}
    e = err[window]
    return {"tip_rms_error_m": float(np.sqrt(np.mean(e**2))), "tip_max_error_m": float(e.max())}


def fmt_mm(x: Any, digits: int = 2) -> str:
    """A length [m] in mm for the terminal, or "n/a"."""
    return f"{1e3 * x:.{digits}f} mm" if finite(x) else "n/a"


def tip_metrics(log: MjLog, *, gains_name: str, seed: int, segments: int, snr_db: float | None) -> dict:
    """Tip tracking on MuJoCo (the MuJoCo pose of the tip against eq. (25)) from 5 s on.

    Success: the run did not diverge, it lasted past the 5 s window's start, and the tip
    RMS error is within 1 cm.
    """
    t = log.t
    w = t >= TIP_WINDOW_S
    en = np.linalg.norm(log.x_d[:, :2] - log.x_mj[:, :2], axis=1)
    sim_t = float(t[-1]) if len(t) else 0.0
    m: dict[str, Any] = {
        "scenario": "tip",
        "status": log.status,
        "message": log.message,
        "gains": gains_name,
        "seed": seed,
        "segments": segments,
        "snr_db": snr_db,
        "duration_s": sim_t,
        "wall_s": log.wall_s,
        "realtime_factor": sim_t / log.wall_s if log.wall_s > 0 else float("nan"),
        **error_stats(en, w),
        "psi_rms_error_rad": float(np.sqrt(np.mean((log.x_d[w, 2] - log.x_mj[w, 2]) ** 2)))
        if w.any()
        else float("nan"),
        "peak_ctrl": np.nanmax(np.abs(log.ctrl), axis=0).tolist() if len(t) else [],
        "warnings": log.warnings,
    }
    ended = log.status == "ok" and bool(w.any())
    end_reason = log.status if log.status != "ok" else f"run shorter than the {TIP_WINDOW_S:g} s error window"
    judge(
        m,
        ended=ended,
        end_reason=end_reason,
        required={k: m[k] for k in ("tip_rms_error_m", "tip_max_error_m", "psi_rms_error_rad")},
        criteria=[
            Criterion(
                "tip_rms_error_m",
                m["tip_rms_error_m"],
                TIP_TARGET_M,
                at_most=True,
                reason="tracking error above 1 cm",
            )
        ],
    )
    return m


def contact_point_drift(log: MjLog, contact_pose: np.ndarray | None) -> float:
    """Largest distance [m] of the MuJoCo pose of u_c from its pose at contact.

    Over the control steps that start in the wrap or hold phase (the log's ``x_mj`` is the
    MuJoCo pose of the task point, which is u_c from the switch on); NaN without contact.
    """
    if contact_pose is None or len(log.t) < 2:
        return float("nan")
    prev = log.phase[:-1]
    rows = np.nonzero((prev == 1) | (prev == 2))[0] + 1
    if not len(rows):
        return float("nan")
    return float(np.max(np.linalg.norm(log.x_mj[rows, :2] - contact_pose[:2], axis=1)))


def limit_ratios(params: Any, q: np.ndarray) -> dict[str, Any]:
    """How far the arm went against its limits over a run: per section, the largest
    s_i / max_length_i, min_length_i / s_i and |k_i| / max_curvature_i [-] over the finite rows of ``q``
    (n, 6) (e.g. ``MjLog.q_hat``, the estimator's noise-free reading of MuJoCo's chain).

    MuJoCo's joint limits are soft constraints, so a large enough force pushes the chain
    past them; a ratio above 1 says the run relied on a section longer (or more curved)
    than the arm is built to be. ``length_limit_ratio`` is the largest of the length
    ratios, ``limit_max_ratio`` the largest of them all. None where no row is finite.
    """
    q = np.asarray(q, float).reshape(-1, 6)
    q = q[np.all(np.isfinite(q), axis=1)]
    if len(q) == 0:
        return {
            "section_length_max_ratio": None,
            "section_length_min_ratio": None,
            "section_curvature_max_ratio": None,
            "length_limit_ratio": None,
            "limit_max_ratio": None,
        }
    s = q[:, :3].max(axis=0) / np.asarray(params.max_length)
    s_min = np.asarray(params.min_length) / q[:, :3].min(axis=0)
    k = np.abs(q[:, 3:]).max(axis=0) / np.asarray(params.max_curvature)
    return {
        "section_length_max_ratio": s.tolist(),
        "section_length_min_ratio": s_min.tolist(),
        "section_curvature_max_ratio": k.tolist(),
        "length_limit_ratio": float(s.max()),
        "limit_max_ratio": float(max(s.max(), s_min.max(), k.max())),
    }


def saturation_shares(log: Any, model: Any, phases: tuple[str, ...] | None = None) -> dict[str, Any]:
    """How much of a run the arm's motors spent at their limits: per motor (named as in
    the MJCF: ``force1`` ... ``moment3``), the share [-] of the logged control steps whose
    command sat at either end of its range (the loop clips to the range, so a saturated
    command equals the bound), over the run and, with ``phases`` (the names of the log's
    phase numbers), per phase. Steps without a finite command are not counted. None where
    no step is."""
    ix = arm_index(model)
    names = [model.actuator(int(a)).name for a in ix.act]
    lo, hi = model.actuator_ctrlrange[ix.act, 0], model.actuator_ctrlrange[ix.act, 1]
    c = np.asarray(log.ctrl, float)[:, ix.act]
    rows = np.all(np.isfinite(c), axis=1)
    if not rows.any():
        return {"saturation_share": None, "saturation_share_by_phase": None}
    sat = (c[rows] <= lo) | (c[rows] >= hi)
    out: dict[str, Any] = {"saturation_share": dict(zip(names, sat.mean(axis=0).tolist(), strict=True))}
    if phases is not None:
        ph = np.asarray(log.phase)[rows]
        out["saturation_share_by_phase"] = {
            phases[p] if 0 <= p < len(phases) else str(p): dict(
                zip(names, sat[ph == p].mean(axis=0).tolist(), strict=True)
            )
            for p in np.unique(ph).tolist()
        }
    return out


def saturation_line(m: dict[str, Any]) -> list[str]:
    """The command line's lines on the motors that spent 1 % or more of a phase (or of
    the run, without phases) at their limits, one per motor (none if none did), and for a
    successful grasp whose tip moment sat at its limit for half the grip test or more, a
    line saying the grip exists at the actuator's capacity."""
    by = m.get("saturation_share_by_phase") or (
        {"run": m["saturation_share"]} if m.get("saturation_share") else {}
    )
    hot: dict[str, list[str]] = {}
    for phase, shares in by.items():
        for name, share in shares.items():
            if share >= 0.01:
                hot.setdefault(name, []).append(f"{phase} {100 * share:.0f} %")
    lines = [
        f"  {name} at its limit: {', '.join(parts)} of the control steps (the law's command is clipped there)"
        for name, parts in hot.items()
    ]
    grip = (by.get("grip test") or {}).get("moment3", 0.0)
    if m.get("success") and grip >= 0.5:
        lines.append(
            f"  the grip holds with the tip section's moment at its limit for {100 * grip:.0f} % of the "
            "grip test: at the actuator's capacity, not inside it"
        )
    return lines


def limit_line(m: dict[str, Any]) -> list[str]:
    """The command line's line on the sections that went past a limit (none if none did)."""
    over = []
    for key, what in (
        ("section_length_max_ratio", "length"),
        ("section_length_min_ratio", "shortest length"),
        ("section_curvature_max_ratio", "curvature"),
    ):
        for i, r in enumerate(m.get(key) or []):
            if round(r, 2) > 1.0:  # past the limit at the printed precision
                over.append(f"section {i + 1} {r:.2f}x its {what} limit")
    if not over:
        return []
    soft = f"MuJoCo's limits are soft; a success allows at most {LIMIT_MAX_RATIO:g}x"
    return [f"  limits: {', '.join(over)} ({soft})"]


def record_adaptation(log: Any, ctrl: Any) -> None:
    """The final stiffness estimate (relative to the model) into ``log.extra``."""
    ad = ctrl.adaptation
    if ad is not None:
        log.extra["stiffness_estimate"] = {"bending": ad.rho[0].tolist(), "axial": ad.rho[1].tolist()}


def adaptation_metrics(cfg: Any, log: Any) -> dict[str, Any]:
    """Whether the identification ran, what it found and the truth (plant / model)."""
    est = log.extra.get("stiffness_estimate")
    return {
        "adaptation": est is not None,
        "stiffness_estimate_over_model": est,
        "stiffness_plant_over_model": {
            "bending": [1.0 / x for x in cfg.model.bending],
            "axial": [1.0 / x for x in cfg.model.axial],
        },
    }


def grasp_metrics(
    log: MjLog, ev: GraspEvents, *, seed: int, segments: int, snr_db: float | None, slide_m: float
) -> dict[str, Any]:
    """The grasp's measures and its success.

    Success: the run reached the end of the grip test without diverging, the object
    stayed within ``OBJECT_LOST_M`` of its placement, and ``wrap_angle_deg``
    (force-carrying contacts) >= 180, ``hold_test_max_displacement_m`` <= 10 mm,
    ``grip_min_net_force_N`` >= ``GRIP_MIN_WEIGHTS`` x its weight, ``max_penetration_m``
    <= 2 mm and every section within ``LIMIT_MAX_RATIO`` of its limits; each criterion is
    in ``criteria`` (:mod:`octarm_mj.scenarios.criteria`: the order of the labels).
    """
    drift = contact_point_drift(log, ev.contact_pose)
    sim_t = float(log.t[-1] - log.t[0]) if len(log.t) else 0.0
    friction_limit = ev.cyl.friction * ev.cyl.mass * G
    held = ev.phase >= HOLD
    gripped = ev.grip_test and ev.phase == DONE
    grip = ev.grip.grip_net_N
    m: dict[str, Any] = {
        "scenario": "grasp",
        "status": log.status,
        "message": log.message,
        "seed": seed,
        "segments": segments,
        "snr_db": snr_db,
        "duration_s": sim_t,
        "wall_s": log.wall_s,
        "realtime_factor": sim_t / log.wall_s if log.wall_s > 0 else float("nan"),
        "contact_time_s": ev.contact_time,
        "contact_u": ev.contact_u,
        "wrap_angle_deg": ev.wrap_deg if held else None,
        "wrap_inner_gap_deg": ev.wrap_inner_gap_deg if held else None,
        "wrap_touch_deg": ev.wrap_touch_deg if held else None,
        "wrap_angle_min_during_hold_deg": ev.wrap_min_during_hold if ev.phase > HOLD else None,
        "contact_point_drift_m": drift if ev.contact_time is not None else None,
        "object_moved_before_wrap_m": ev.moved_before_wrap,
        "hold_test_force_N": ev.force,
        "table_friction_limit_N": friction_limit,
        "hold_test_arm_force_N": ev.force - friction_limit,
        "hold_test_max_displacement_m": ev.hold_max_disp if held else None,
        "slide_without_arm_m": slide_m,
        "grip_net_force_N": grip.tolist() if gripped else None,
        "grip_min_net_force_N": float(grip.min()) if gripped else None,
        "grip_capped": ev.grip.capped.tolist() if gripped else None,
        "n_contacts": ev.n_contacts,
        "max_penetration_m": ev.max_penetration,
        "object_excursion_m": object_excursion_of(log, ev),
        **limit_ratios(ev.params, log.q_hat),
        **saturation_shares(log, ev.model, PHASES),
        "warnings": log.warnings,
        "n_singular_steps": int(log.singular.sum()),
        "cylinder": asdict(ev.cyl),
    }
    unfinished = f"run ended before the {'hold' if ev.phase <= HOLD else 'grip'} test finished"
    ended, end_reason = grasp_run_end(log, ev, done=DONE, unfinished=unfinished)
    held_m = m["hold_test_max_displacement_m"]
    judge(
        m,
        ended=ended,
        end_reason=end_reason,
        loop_failed=log.status not in ("ok", "stopped"),
        required={"contact_point_drift_m": drift, "slide_without_arm_m": slide_m},
        first=[lost_criterion(m["object_excursion_m"])],
        criteria=[
            wrap_criterion(m["wrap_angle_deg"]),
            Criterion("hold_test_max_displacement_m", held_m, HOLD_MAX_M, at_most=True, reason="slipped"),
            grip_criterion(m["grip_min_net_force_N"], ev.cyl.mass * G, measured=ev.grip_test),
            penetration_criterion(m["max_penetration_m"]),
            limits_criterion(m),
        ],
    )
    return m


def object_excursion_of(log: MjLog, ev: Any, goal: Any = None) -> float:
    """:func:`~octarm_mj.scenarios.criteria.object_excursion` of a grasp-like run: the
    object (``ev.cyl``, body ``ev.cyl_body`` of ``ev.model``) over ``log.qpos``, from its
    placement, or with ``goal`` (2,) [m] from the segment to it."""
    adr = int(ev.model.jnt_qposadr[ev.model.body_jntadr[ev.cyl_body]])
    return object_excursion(log.qpos, adr, ev.cyl.pos, goal)
