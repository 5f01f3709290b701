"""The success logic every scenario shares: criteria, their order, and how a failure is
labelled.

:func:`judge` turns measured values into ``success`` and ``reason``: a run succeeds only
if it ended as planned (status "ok" or "stopped" by its own schedule), every metric it
needs is finite, and every criterion passes. Each criterion is reported separately in
``metrics["criteria"]`` (value, limit, passed), so a table can say which one failed. A
failure is labelled by what happened first, in this order: the loop's own end
(diverged, timeout, interrupted), object lost, no contact (or a run that ended early),
then the criteria in the order given: for a grasp short wrap, slipped, weak grip,
penetration, over limits.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = [
    "Criterion",
    "GRIP_MIN_WEIGHTS",
    "HOLD_MAX_M",
    "LIMIT_MAX_RATIO",
    "OBJECT_LOST_M",
    "PENETRATION_MAX_M",
    "WRAP_MIN_DEG",
    "finite",
    "grasp_run_end",
    "grip_criterion",
    "judge",
    "limits_criterion",
    "lost_criterion",
    "object_excursion",
    "penetration_criterion",
    "wrap_criterion",
]

WRAP_MIN_DEG = 180.0  # a planar grasp of a free object needs a wrap above 180 deg
HOLD_MAX_M = 0.01  # [m] the cylinder may move at most this much in the hold test
PENETRATION_MAX_M = 0.002  # [m] deepest arm-cylinder penetration allowed
#: A section counts as over its limits beyond this multiple of a length or curvature
#: limit (or below min_length / this), measured on the MuJoCo chain: the stiff limits
#: leave a section driven by its largest motor within it at rest (docs/model.md, "Limits").
LIMIT_MAX_RATIO = 1.02
#: The grip must hold at least this many times the object's weight m g beyond the table's
#: friction in its weakest direction: a grip that could carry the object against gravity
#: were it in the plane. The grip test's ramp stops at 3 N, which the heaviest object of
#: the designs (300 g, 2.94 N) stays under.
GRIP_MIN_WEIGHTS = 1.0
#: [m] An object that ends up farther than this from where it should be (its placement, or
#: for a carry the segment to its goal) is lost: flung, not slipped.
OBJECT_LOST_M = 0.05


def finite(v: Any) -> bool:
    """Whether ``v`` is a finite number (not a bool, not None)."""
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


class Criterion:
    """A success criterion: ``value <= limit`` (``at_most``) or ``value >= limit``.

    ``reason`` is what the run's ``reason`` says when this criterion is the first to fail.
    """

    def __init__(self, name: str, value: Any, limit: float, *, at_most: bool, reason: str) -> None:
        self.name, self.value, self.limit, self.at_most, self.reason = name, value, limit, at_most, reason

    @property
    def passed(self) -> bool:
        if not finite(self.value):
            return False
        return bool(self.value <= self.limit) if self.at_most else bool(self.value >= self.limit)

    def as_dict(self) -> dict[str, Any]:
        return {
            "value": self.value if finite(self.value) else None,
            "limit": self.limit,
            "at_most": self.at_most,
            "passed": self.passed,
        }


def grasp_run_end(log: Any, ev: Any, *, done: int, unfinished: str) -> tuple[bool, str]:
    """Whether a grasp-like run ended as planned (the loop finished or stopped by design
    with ``ev.phase == done``) and, if not, why: the loop's status, "no contact", or
    ``unfinished``."""
    ok = log.status in ("ok", "stopped")
    ended = ok and ev.phase == done
    reason = log.status if not ok else "no contact" if ev.contact_time is None else unfinished
    return ended, reason


def judge(
    m: dict[str, Any],
    *,
    ended: bool,
    end_reason: str,
    required: dict[str, Any],
    criteria: list[Criterion],
    first: list[Criterion] | None = None,
    loop_failed: bool = False,
) -> None:
    """Set ``m["success"]``, ``m["reason"]``, ``m["ran_to_end"]`` and ``m["criteria"]`` in place.

    Args:
        ended: the run ended as planned. end_reason: the reason if it did not.
        required: metrics that must be finite (name -> value); the first that is not
            gives the reason "non-finite NAME".
        criteria: checked in order; the first failure gives its ``reason``.
        first: criteria that name a failure before an unfinished run does (an object
            lost), checked only where their value is finite.
        loop_failed: the loop itself ended the run (diverged, timeout, interrupted):
            ``end_reason`` names it, ahead of everything else.
    """
    early = first or []
    m["criteria"] = {c.name: c.as_dict() for c in [*early, *criteria]}
    m["ran_to_end"] = bool(ended)
    lost = [c for c in early if finite(c.value) and not c.passed]
    if not ended and loop_failed:
        reason = end_reason
    elif lost:
        reason = lost[0].reason
    elif not ended:
        reason = end_reason
    else:
        bad = [k for k, v in required.items() if not finite(v)]
        failed = [c for c in [*early, *criteria] if not c.passed]
        reason = f"non-finite {bad[0]}" if bad else failed[0].reason if failed else "ok"
    m["reason"] = reason
    m["success"] = reason == "ok"


def wrap_criterion(wrap_deg: Any) -> Criterion:
    """A wrap of the force-carrying contacts of at least ``WRAP_MIN_DEG`` (grasp, carry)."""
    return Criterion("wrap_angle_deg", wrap_deg, WRAP_MIN_DEG, at_most=False, reason="wrap below 180 deg")


def penetration_criterion(penetration_m: Any) -> Criterion:
    """An arm-cylinder penetration of at most ``PENETRATION_MAX_M`` (grasp, carry)."""
    return Criterion(
        "max_penetration_m", penetration_m, PENETRATION_MAX_M, at_most=True, reason="penetration above 2 mm"
    )


def grip_criterion(grip_min_N: Any, weight_N: float, *, measured: bool) -> Criterion:
    """The weakest direction's grip [N] beyond friction of at least
    ``GRIP_MIN_WEIGHTS`` x the object's weight ``weight_N`` [N]; a run without the grip
    test (``measured`` False) fails it with "grip not measured"."""
    return Criterion(
        "grip_min_net_force_N",
        grip_min_N if measured else None,
        GRIP_MIN_WEIGHTS * weight_N,
        at_most=False,
        reason="weak grip" if measured else "grip not measured",
    )


def limits_criterion(m: dict[str, Any]) -> Criterion:
    """Every section within ``LIMIT_MAX_RATIO`` of its length and curvature limits over
    the run: ``m["limit_max_ratio"]`` (:func:`~octarm_mj.scenarios.metrics.limit_ratios`)."""
    return Criterion(
        "limit_max_ratio", m.get("limit_max_ratio"), LIMIT_MAX_RATIO, at_most=True, reason="over limits"
    )


def object_excursion(qpos: np.ndarray, adr: int, start: Any, goal: Any = None) -> float:
    """Largest distance [m] of the object's planar position (``qpos[:, adr:adr + 2]`` over
    a run's finite rows) from ``start`` (2,) [m], or with ``goal`` (2,) [m] from the
    segment from start to goal (the way a carry takes it); NaN without a finite row."""
    xy = np.asarray(qpos, float)[:, adr : adr + 2]
    xy = xy[np.all(np.isfinite(xy), axis=1)]
    if not len(xy):
        return float("nan")
    a = np.asarray(start, float)
    b = a if goal is None else np.asarray(goal, float)
    ab = b - a
    den = float(ab @ ab)
    s = np.zeros(len(xy)) if den == 0.0 else np.clip((xy - a) @ ab / den, 0.0, 1.0)
    return float(np.max(np.linalg.norm(xy - (a + s[:, None] * ab), axis=1)))


def lost_criterion(excursion_m: Any) -> Criterion:
    """The object stays within ``OBJECT_LOST_M`` of where it should be
    (:func:`object_excursion`)."""
    return Criterion("object_excursion_m", excursion_m, OBJECT_LOST_M, at_most=True, reason="object lost")
