"""Grasp planner on the analytic model: from a cylinder on the table to a grasp plan.

The controller's world is its model, so the plan is made on the constant-curvature
kinematics (:mod:`octarm_mj.model.kinematics`), never on MuJoCo. For a cylinder of radius R at
(x, y) (world frame = the paper's (X, Z), the arm's base at the origin) and each wrap
side sigma (+1: the object on the arm's left, wrapped with positive curvature; -1: on
its right), the planner:

1. *Sizes the wrap.* The hug's backbone radius is rho = R + r_arm(u). The arc of the tip
   section beyond the contact, (3 - u_c) s3, must wrap at least ``WRAP_TARGET_RAD`` of it;
   u_c = 2 + f with f the first of ``CONTACT_FRACTIONS`` and s3 as long as that needs (at
   least its rest length, so a small cylinder gets a longer wrap; at most
   ``S3_MAX_FRACTION`` of its limit, else f shrinks toward 0.02). A wrap below
   ``WRAP_MIN_RAD`` is infeasible ("too large to wrap"); a hug curvature 1 / rho above the
   tip section's limit is ("curvature limit").
2. *Finds a touching configuration* q_t: the backbone point u_c lies ``GAP`` clear of the
   cylinder's surface on side sigma, its tangent along the surface: p(u_c) = c - sigma
   (rho + GAP) n(psi(u_c)), n the left normal; the tip section straight (k3 = 0) and s3
   as sized; the remaining redundancy by least distance to the rest lengths and zero
   curvature. Solved by ``scipy.optimize.least_squares`` (trust-region reflective with
   the analytic Jacobian, bounded by the limits less a margin) from starts ordered from
   the straightest; the first clear solution is kept. A miss of more than ``REACH_TOL``
   from every start is "out of reach".
3. *Checks the touching configuration is clear*: every other backbone point is at least
   ``GAP`` minus 0.5 mm from the surface ("collision with the arm's base sections" when
   the offending point is in sections 1-2, else "collision").
4. *Checks the wrap on the model* (:func:`wrap_path`): the curl's null-space motion from
   q_t to the hug curvature sigma / rho, holding u_c's pose and s3 as the wrap's sub-task
   does, must keep every coordinate within its limits. Holding u_c while the part of the
   tip section before it curls moves sections 1-2; the deeper u_c, the more. Where the
   wrap leaves a limit, steps 1-3 are repeated with the next, smaller fraction of
   ``CONTACT_FRACTIONS``; past the last, the placement is infeasible ("wrap leaves the
   limits").
5. *Finds a start configuration* q_0 clear of the cylinder: k1 and k2 moved (a 2x2
   Jacobian solve at u_c) so that u_c backs off along the normal, scaled until every
   backbone point is ``START_CLEAR`` from the surface (or as far as it gets, at least
   ``START_CLEAR_MIN``), |k1| and |k2| within ``START_BEND_MAX`` of their limits; the
   approach is the straight line q_0 -> q_end = q_t + ``OVERSHOOT`` (q_t - q_0) in
   configuration space (a minimum-jerk path), checked at ``PATH_SAMPLES`` points up to q_t to touch nothing
   before u_c does ("approach collides").
6. *Sets the wrap's curvature set point* k_wrap = sigma min(squeeze / rho, 0.97 k_max).

Both sides are planned and the feasible one with the larger planned wrap is kept. Cost:
a fraction of a second per plan (``python -m octarm_mj.bench`` reports it). Failure modes:
least squares can stop in a local minimum from every start (reported as out of reach);
the clearance checks use the rest-geometry collision radius; the approach is checked on
the model, not on MuJoCo's discretized, contact-deformed arm.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from octarm_mj.model.kinematics import jacobian, pose
from octarm_mj.model.params import ArmParams
from octarm_mj.planning.objects import (
    FRICTION_RANGE,
    MASS_RANGE,
    R_RANGE,
    SUPPORTED,
    TABLE_X,
    TABLE_Y,
    GraspObject,
    check_supported,
)
from octarm_mj.planning.wrap import wrap_path
from octarm_mj.plant.mujoco.mjcf import collision_radius

__all__ = [
    "FRICTION_RANGE", "GraspObject", "GraspPlan", "InfeasiblePlacement", "MASS_RANGE", "R_RANGE", "SUPPORTED",
    "TABLE_X", "TABLE_Y", "arm_radius_at", "check_supported", "clearance", "mid_arc_hug_radius", "plan_grasp",
    "wrap_centre",
]  # fmt: skip


GAP = 0.002  # [m] clearance of u_c from the surface in the touching configuration
WRAP_TARGET_RAD = 4.0  # [rad] arc of the hug beyond u_c the plan sizes for (229 deg)
WRAP_MIN_RAD = 3.4  # [rad] below this the tip section cannot wrap the object (195 deg)
CONTACT_FRACTIONS = (0.10, 0.07, 0.04)  # u_c - 2, tried in turn (step 4); 0.02 at least
S3_MAX_FRACTION = 0.92  # s3 at most this fraction of its length limit in the plan
REACH_TOL = 5e-4  # [m] largest accepted miss of the touching equations
START_CLEAR = 0.03  # [m] every backbone point this far from the surface at the start ...
START_CLEAR_MIN = 0.015  # [m] ... or, where no back-off reaches that, at least this far
START_BEND_MAX = 0.8  # |k1|, |k2| of the start within this fraction of their limits (docs/planner.md)
OVERSHOOT = 0.35  # the approach's end past q_t, as a fraction of q_t - q_0
PATH_SAMPLES = 60
SQUEEZE = 1.15  # k_wrap = squeeze / rho: the curl asks for a little tighter than the hug
WRAP_CURVATURE_CAP = 0.97  # ... but at most this fraction of the tip section's curvature limit


class InfeasiblePlacement(ValueError):
    """A placement the planner cannot grasp; ``reason`` is one short phrase."""

    def __init__(self, reason: str, detail: str = "") -> None:
        self.reason, self.detail = reason, detail
        super().__init__(f"{reason}: {detail}" if detail else reason)


@dataclass(frozen=True)
class GraspPlan:
    """A grasp plan (all on the analytic model).

    Attributes: side (+1 left / -1 right of the arm); u_touch, the contact's material
    coordinate; q_touch, q_start, q_end: (6,) configurations (touching, clear start,
    approach end); k_wrap [1/m], the wrap's curvature set point for k3; rho [m], the hug's
    backbone radius; wrap_planned_deg, the arc beyond u_c over rho; start_clearance_m and
    path_clearance_m, the smallest distance of the backbone's surface from the cylinder at
    the start and along the approach before u_c touches; plan_ms, the planning time.
    """

    side: int
    u_touch: float
    q_touch: tuple
    q_start: tuple
    q_end: tuple
    k_wrap: float
    rho: float
    wrap_planned_deg: float
    start_clearance_m: float
    path_clearance_m: float
    plan_ms: float = 0.0

    def as_dict(self) -> dict:
        return asdict(self)


def arm_radius_at(p: ArmParams, u: np.ndarray) -> np.ndarray:
    """Collision radius [m] at material coordinates u (rest geometry, as the MJCF's)."""
    sec = np.minimum(np.floor(u), 2).astype(int)
    l0 = np.asarray(p.rest_length)
    starts = np.concatenate([[0.0], np.cumsum(l0)])[:3]
    arc = starts[sec] + (u - sec) * l0[sec]
    total = float(l0.sum())
    r0, r1 = collision_radius(p, 0.0), collision_radius(p, total)
    return r0 + (r1 - r0) * np.clip(arc, 0.0, total) / total


def mid_arc_hug_radius(p: ArmParams, radius: float, u_c: float) -> float:
    """The hug's backbone radius [m] half-way along the wrap beyond the contact u_c:
    R + r_arm(u_m), u_m = (u_c + 3) / 2 (the tip section thins toward its end, so the hug
    there is tighter than at u_c)."""
    return float(radius) + float(arm_radius_at(p, np.array([0.5 * (float(u_c) + 3.0)]))[0])


_US = np.linspace(0.0, 3.0, 241)


def clearance(p: ArmParams, q: np.ndarray, obj: Any, us: np.ndarray = _US) -> np.ndarray:
    """Gap [m] between the arm's surface and the cylinder's at each material coordinate u
    (``us``, default 241 points over [0, 3]) of configuration q (6,); ``obj`` has the
    cylinder's centre ``x``, ``y`` and ``radius`` [m] (e.g. a :class:`GraspObject`)."""
    x = pose(q, us)
    return np.hypot(x[:, 0] - obj.x, x[:, 1] - obj.y) - obj.radius - arm_radius_at(p, us)


def _size_wrap(p: ArmParams, obj: GraspObject, f0: float) -> tuple[float, float, float]:
    """(u_c, s3, rho) of the wrap with contact fraction f0 (or less, where s3 is at its
    cap); raises InfeasiblePlacement."""
    s3_max = S3_MAX_FRACTION * p.max_length[2]
    f = f0
    for _ in range(3):  # rho depends (weakly) on u_c
        rho = obj.radius + float(arm_radius_at(p, np.array([2.0 + f]))[0])
        s3 = max(p.rest_length[2], WRAP_TARGET_RAD * rho / (1.0 - f))
        if s3 > s3_max:
            s3 = s3_max
            f = min(f0, max(0.02, 1.0 - WRAP_TARGET_RAD * rho / s3))
        else:
            f = f0
    rho = obj.radius + float(arm_radius_at(p, np.array([2.0 + f]))[0])
    if 1.0 / rho > p.max_curvature[2]:
        raise InfeasiblePlacement(
            "curvature limit",
            f"hugging R = {1e3 * obj.radius:.0f} mm needs k3 = {1 / rho:.1f} 1/m "
            f"> {p.max_curvature[2]:g} 1/m",
        )
    wrap = (1.0 - f) * s3 / rho
    if wrap < WRAP_MIN_RAD:
        raise InfeasiblePlacement(
            "too large to wrap",
            f"the tip section wraps {math.degrees(wrap):.0f} deg of R = {1e3 * obj.radius:.0f} mm",
        )
    return 2.0 + f, s3, rho


_NAMES = ("s1", "s2", "s3", "k1", "k2", "k3")


def _outside(p: ArmParams, path: np.ndarray) -> str | None:
    """None if every configuration of ``path`` is within the limits, else which one leaves."""
    lo, hi = p.q_lower(), p.q_upper()
    over = np.maximum(lo - path, path - hi)  # > 0 outside
    i, j = np.unravel_index(int(np.argmax(over)), over.shape)
    if over[i, j] <= 0.0:
        return None
    unit = "m" if j < 3 else "1/m"
    return f"{_NAMES[j]} reaches {path[i, j]:.3f} {unit} (limits {lo[j]:g} to {hi[j]:g})"


def _touching(p: ArmParams, obj: GraspObject, side: int, u: float, s3: float, rho: float) -> np.ndarray:
    c = np.array([obj.x, obj.y])
    d = rho + GAP
    lo, hi = p.q_lower(), p.q_upper()
    margin = np.r_[0.01 * (hi[:3] - lo[:3]), 0.05 * hi[3:]]
    lo, hi = lo + margin, hi - margin
    reg = np.array([3.0, 3.0, 0.0, 0.03, 0.03, 0.0])
    L0 = np.asarray(p.rest_length)

    def res(q: np.ndarray) -> np.ndarray:
        x = pose(q, u)
        n = np.array([-math.sin(x[2]), math.cos(x[2])])
        hard = 100.0 * (x[:2] - (c - side * d * n))
        return np.r_[hard, 10.0 * q[5], 10.0 * (q[2] - s3), reg[:2] * (q[:2] - L0[:2]), reg[3:5] * q[3:5]]

    def jac(q: np.ndarray) -> np.ndarray:
        x, Jx = pose(q, u), jacobian(q, u)
        dn = np.array([-math.cos(x[2]), -math.sin(x[2])])  # d n / d psi
        out = np.zeros((8, 6))
        out[:2] = 100.0 * (Jx[:2] + side * d * np.outer(dn, Jx[2]))
        out[2, 5], out[3, 2] = 10.0, 10.0
        out[4, 0], out[5, 1], out[6, 3], out[7, 4] = reg[0], reg[1], reg[3], reg[4]
        return out

    best: np.ndarray | tuple | None = None
    for k1, k2 in ((0.0, 0.0), (2.0, 2.0), (-2.0, -2.0), (2.0, -2.0), (-2.0, 2.0), (4.0, 0.0), (-4.0, 0.0)):
        q0 = np.clip(np.r_[L0[:2], s3, k1, k2, 0.0], lo, hi)
        sol = least_squares(
            res, q0, jac=jac, bounds=(lo, hi), xtol=1e-10, ftol=1e-10, gtol=1e-10, max_nfev=200
        )
        miss = float(np.linalg.norm(sol.fun[:2]) / 100.0)
        if miss > REACH_TOL:
            continue
        gap = clearance(p, sol.x, obj)
        if gap.min() < GAP - 5e-4:  # another part of the arm is in the way
            if best is None:
                best = ("collision", float(_US[int(np.argmin(gap))]))
            continue
        best = sol.x  # the first clear solution (starts ordered from the straightest)
        break
    if best is None:
        dist = math.hypot(obj.x, obj.y)
        raise InfeasiblePlacement(
            "out of reach", f"no configuration touches it at {dist:.3f} m from the base"
        )
    if isinstance(best, tuple):
        where = "the arm's base sections" if best[1] < 2.0 else "the arm"
        raise InfeasiblePlacement(f"collision with {where}", f"at u = {best[1]:.2f} in the touching pose")
    return np.asarray(best)


def _start(p: ArmParams, obj: GraspObject, side: int, u: float, qt: np.ndarray) -> tuple[np.ndarray, float]:
    x = pose(qt, u)
    n = np.array([-math.sin(x[2]), math.cos(x[2])])
    J = jacobian(qt, u)[:2, 3:5]
    try:
        dk = np.linalg.solve(J, -side * n)  # [1/m] per metre of back-off
    except np.linalg.LinAlgError:
        raise InfeasiblePlacement("out of reach", "singular at the touching pose") from None
    lo, hi = p.q_lower(), p.q_upper()
    bend = START_BEND_MAX * np.asarray(p.max_curvature[:2])
    best: tuple[float, np.ndarray | None] = (-math.inf, None)
    for back in np.arange(0.02, 0.30, 0.01):
        q0 = qt.copy()
        q0[3:5] += back * dk
        if np.any(q0 < lo) or np.any(q0 > hi) or np.any(np.abs(q0[3:5]) > bend):
            break
        gap = float(clearance(p, q0, obj).min())
        if gap >= START_CLEAR:
            return q0, gap
        if gap > best[0]:
            best = (gap, q0)
    if best[1] is not None and best[0] >= START_CLEAR_MIN:
        return best[1], best[0]
    raise InfeasiblePlacement("start not clear", "no start configuration backs the arm away from it")


def _path_clearance(p: ArmParams, obj: GraspObject, q0: np.ndarray, qt: np.ndarray) -> float:
    """Smallest gap of the arm's surface along q0 -> qt (excluding the touching end)."""
    gaps = [float(clearance(p, q0 + s * (qt - q0), obj).min()) for s in np.linspace(0.0, 0.97, PATH_SAMPLES)]
    return min(gaps)


# How close a failed plan came: later stages rank higher (others, e.g. collisions, highest).
_ORDER = ("curvature limit", "too large to wrap", "out of reach", "wrap leaves the limits", "start not clear")


def _rank(exc: InfeasiblePlacement) -> int:
    return _ORDER.index(exc.reason) if exc.reason in _ORDER else len(_ORDER)


def _plan_side(p: ArmParams, obj: GraspObject, side: int, squeeze: float) -> GraspPlan:
    last: InfeasiblePlacement | None = None
    for f0 in CONTACT_FRACTIONS:
        try:
            u, s3, rho = _size_wrap(p, obj, f0)
            qt = _touching(p, obj, side, u, s3, rho)
            out = _outside(p, wrap_path(qt, u, side / rho))
            if out is not None:
                raise InfeasiblePlacement("wrap leaves the limits", f"wrapping from u = {u:.2f}, {out}")
            break
        except InfeasiblePlacement as exc:
            if last is None or _rank(exc) > _rank(last):
                last = exc  # the reason of the attempt that came closest
    else:
        assert last is not None
        raise last
    q0, gap0 = _start(p, obj, side, u, qt)
    path = _path_clearance(p, obj, q0, qt)
    if path < 0.0:
        raise InfeasiblePlacement("approach collides", f"the arm passes {1e3 * -path:.1f} mm into it")
    q_end = qt + OVERSHOOT * (qt - q0)
    q_end = np.clip(q_end, p.q_lower(), p.q_upper())
    k_wrap = side * min(squeeze / rho, WRAP_CURVATURE_CAP * p.max_curvature[2])
    return GraspPlan(
        side=side,
        u_touch=float(u),
        q_touch=tuple(float(v) for v in qt),
        q_start=tuple(float(v) for v in q0),
        q_end=tuple(float(v) for v in q_end),
        k_wrap=float(k_wrap),
        rho=float(rho),
        wrap_planned_deg=float(math.degrees((3.0 - u) * qt[2] / rho)),
        start_clearance_m=gap0,
        path_clearance_m=path,
    )


def plan_grasp(
    params: ArmParams, obj: GraspObject, *, side: int | None = None, squeeze: float = SQUEEZE
) -> GraspPlan:
    """Plan a grasp of ``obj`` (either side, or only ``side`` = +1 / -1).

    Raises:
        InfeasiblePlacement: with the reason of the side that came closest.
    """
    t0 = time.perf_counter()
    plans, errors = [], []
    for s in (1, -1) if side is None else (side,):
        try:
            plans.append(_plan_side(params, obj, s, squeeze))
        except InfeasiblePlacement as exc:
            errors.append(exc)
    if not plans:
        raise sorted(errors, key=_rank)[-1]  # the side that came closest
    best = max(plans, key=lambda pl: (pl.path_clearance_m > 0.005, pl.wrap_planned_deg, pl.path_clearance_m))
    return GraspPlan(**{**best.as_dict(), "plan_ms": 1e3 * (time.perf_counter() - t0)})


def wrap_centre(p: ArmParams, q: Any, u_c: float, radius: float, side: int) -> np.ndarray:
    """The centre [m] (2,) of a wrapped cylinder as the model sees it.

    The point rho = R + r_arm(u_m) from the backbone at u_m = (u_c + 3) / 2, the middle of
    the wrap beyond the contact u_c, along the normal toward the object (side sigma:
    c = p(u_m) + sigma rho n(psi(u_m)), n the left normal; the touching configuration is
    planned with the same relation at u_c, rho + ``GAP``). Exact where the wrapped arc
    hugs the cylinder; the carry tracks the object's path on it.

    Args:
        q: (6,) configuration [m, 1/m]. u_c: contact point [-], in [0, 3].
        radius: R [m]. side: +1 (object on the arm's left) or -1.
    """
    if side not in (1, -1):
        raise ValueError(f"side must be +1 or -1, got {side!r}")
    um = 0.5 * (float(u_c) + 3.0)
    x, y, psi = pose(np.asarray(q, float), um)
    rho = mid_arc_hug_radius(p, radius, u_c)
    return np.array([x - side * rho * math.sin(psi), y + side * rho * math.cos(psi)])
