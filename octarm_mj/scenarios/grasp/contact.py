"""Arm-cylinder contact geometry on MuJoCo: which contacts, where, and how far they wrap.

The arm touches the cylinder's side geom ``cylinder_grip`` (a coaxial capsule of the
cylinder's radius, margin 0, so every contact MuJoCo reports is active). Two measures of
the wrap are used:

* :func:`wrap_angle_deg` of the points where contacts carried normal force (the grasp's
  criterion; MuJoCo's contacts flicker between steps under a squeeze, so the points are
  collected over a short window, :class:`ContactWindow`);
* the same angle of the geometric touching points (:func:`touching_points`: arm geoms
  within 1 mm of the cylinder), reported alongside.
"""

from __future__ import annotations

import functools
import math

import mujoco
import numpy as np
from numba import njit

from octarm_mj.model.params import ArmParams
from octarm_mj.planning.planner import arm_radius_at
from octarm_mj.plant.mujoco.hardware import arm_index, material_pose

__all__ = [
    "ContactFilter",
    "ContactWindow",
    "window_add",
    "window_points",
    "window_wrap_deg",
    "arm_contacts",
    "column_median",
    "contact_arrays",
    "contact_u",
    "measured_centre",
    "touching_points",
    "wrap_angle_deg",
    "wrap_gaps_deg",
]

TOUCH_TOL = 1e-3  # [m] an arm geom within this distance of the cylinder touches it
FORCE_MIN = 1e-3  # [N] a contact carries force above this normal force


class ContactFilter:
    """The cylinder's side geom id, a (ngeom,) mask of the arm's collision geoms and
    whether the model's friction cone is elliptic (read once: the enum is slow to read)."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.cylinder = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "cylinder_grip")
        self.arm = np.zeros(model.ngeom, dtype=bool)
        self.arm[arm_index(model).arm_geoms] = True
        self.elliptic = bool(model.opt.cone == mujoco.mjtCone.mjCONE_ELLIPTIC)


def contact_arrays(
    data: mujoco.MjData, filt: ContactFilter
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Arm-cylinder contacts of ``data``: indices into data.contact (m,), arm geom ids (m,),
    positions (m, 3) [m] and signed distances (m,) [m] (negative = penetration)."""
    n = data.ncon
    if n == 0:
        return np.zeros(0, int), np.zeros(0, int), np.zeros((0, 3)), np.zeros(0)
    g = data.contact.geom[:n]
    cid, mask = filt.cylinder, filt.arm
    sel = ((g[:, 0] == cid) & mask[g[:, 1]]) | ((g[:, 1] == cid) & mask[g[:, 0]])
    idx = np.nonzero(sel)[0]
    other = np.where(g[idx, 0] == cid, g[idx, 1], g[idx, 0])
    return idx, other, data.contact.pos[:n][idx].copy(), data.contact.dist[:n][idx].copy()


def normal_forces(
    model: mujoco.MjModel, data: mujoco.MjData, idx: np.ndarray, buf: np.ndarray | None = None
) -> np.ndarray:
    """Normal force [N] (>= 0) of each contact in ``idx`` (``buf``: a reusable (6,) scratch
    array for ``mj_contactForce``, so a per-step caller allocates nothing for it)."""
    buf = np.zeros(6) if buf is None else buf
    f = np.zeros(len(idx))
    for j, i in enumerate(idx):
        mujoco.mj_contactForce(model, data, int(i), buf)
        f[j] = abs(buf[0])
    return f


@njit(cache=True)
def _arm_contact_kernel(
    geom, pos, dist, efc_adr, dim, efc_force, cid, mask, elliptic, out_pos, out_f
):  # pragma: no cover - compiled
    """Arm-cylinder contacts: count, smallest distance, positions and normal forces (as
    ``mj_contactForce``: the normal component for an elliptic cone, the sum of the
    pyramid's edge forces for a pyramidal one, 0 for a contact without constraint)."""
    m = 0
    dmin = np.inf
    for i in range(geom.shape[0]):
        g0, g1 = geom[i, 0], geom[i, 1]
        if not ((g0 == cid and mask[g1]) or (g1 == cid and mask[g0])):
            continue
        for j in range(3):
            out_pos[m, j] = pos[i, j]
        dmin = min(dmin, dist[i])
        a = efc_adr[i]
        f = 0.0
        if a >= 0:
            if elliptic or dim[i] == 1:
                f = efc_force[a]
            else:
                for e in range(2 * (dim[i] - 1)):
                    f += efc_force[a + e]
        out_f[m] = abs(f)
        m += 1
    return m, dmin


def arm_contacts(
    model: mujoco.MjModel, data: mujoco.MjData, filt: ContactFilter, pos_buf: np.ndarray, f_buf: np.ndarray
) -> tuple[int, float]:
    """The arm-cylinder contacts of ``data`` in one compiled pass: their number m, the
    smallest signed distance [m] (inf without contact); ``pos_buf[:m]`` (>= (ncon, 3))
    gets their positions [m] and ``f_buf[:m]`` their normal forces [N], the values of
    :func:`contact_arrays` and :func:`normal_forces`."""
    n = data.ncon
    if n == 0:
        return 0, float("inf")
    c = data.contact
    m, dmin = _arm_contact_kernel(
        c.geom, c.pos, c.dist, c.efc_address, c.dim, data.efc_force, filt.cylinder, filt.arm,
        filt.elliptic, pos_buf, f_buf,
    )  # fmt: skip
    return int(m), float(dmin)


class ContactWindow:
    """The force-carrying contact points of the last ``steps`` control steps.

    A ring of ``steps`` slots of up to ``cap`` contacts each (grown as needed): ``pos``
    (steps, cap, 3), ``f`` (steps, cap), ``cnt`` (steps,) and ``meta`` = [next slot,
    slots filled], arrays that the loop's compiled stretches fill too
    (:func:`window_add`)."""

    def __init__(self, steps: int = 20, cap: int = 64) -> None:
        self.pos = np.zeros((steps, cap, 3))
        self.f = np.zeros((steps, cap))
        self.cnt = np.zeros(steps, dtype=np.int64)
        self.meta = np.zeros(2, dtype=np.int64)

    @property
    def cap(self) -> int:
        return self.f.shape[1]

    def ensure_cap(self, m: int) -> None:
        """Room for m contacts per slot (the slots' contents kept)."""
        if m > self.cap:
            steps, cap = self.f.shape[0], max(m, 2 * self.cap)
            pos2, f2 = np.zeros((steps, cap, 3)), np.zeros((steps, cap))
            pos2[:, : self.cap], f2[:, : self.cap] = self.pos, self.f
            self.pos, self.f = pos2, f2

    def add(self, pos: np.ndarray, force: np.ndarray) -> None:
        """One step's contact positions (m, 3) and normal forces (m,) (copied; the
        force-carrying ones are selected when :meth:`points` is read)."""
        m = len(force)
        self.ensure_cap(m)
        window_add(self.pos, self.f, self.cnt, self.meta, pos, force, m)

    def points(self) -> np.ndarray:
        """(k, 2) in-plane points [m], oldest step first."""
        out = np.empty((int(self.cnt.sum()), 2))
        k = window_points(self.pos, self.f, self.cnt, self.meta, FORCE_MIN, out)
        return out[:k]

    def wrap_deg(self, center: np.ndarray) -> float:
        """The wrap angle [deg] of :meth:`points` about ``center`` (2,) [m], compiled
        (:func:`window_wrap_deg`; what the loop's compiled stretches compute too)."""
        return float(
            window_wrap_deg(
                float(center[0]), float(center[1]), self.pos, self.f, self.cnt, self.meta, FORCE_MIN
            )
        )


@njit(cache=True)
def window_points(wpos, wf, wcnt, wmeta, fmin, out):  # pragma: no cover - compiled
    """ContactWindow.points into out (>= (sum of wcnt, 2)): the in-plane positions of the
    ring's contacts with normal force above fmin, oldest slot first; returns their number."""
    steps, size = wf.shape[0], wmeta[1]
    start = (wmeta[0] - size) % steps
    k = 0
    for j in range(size):
        s = (start + j) % steps
        for i in range(wcnt[s]):
            if wf[s, i] > fmin:
                out[k, 0] = wpos[s, i, 0]
                out[k, 1] = wpos[s, i, 1]
                k += 1
    return k


@njit(cache=True)
def window_wrap_deg(cx, cy, wpos, wf, wcnt, wmeta, fmin):  # pragma: no cover - compiled
    """:func:`wrap_angle_deg` about (cx, cy) of the ring's contacts with normal force
    above fmin, in one compiled pass. The bearings come from libm's atan2, which can
    differ from numpy's ``arctan2`` in the last bit (numpy's SIMD code, on AVX-512): the
    angle then differs by about 1e-13 deg."""
    pts = np.empty((wcnt.sum(), 2))
    k = window_points(wpos, wf, wcnt, wmeta, fmin, pts)
    if k < 2:
        return 0.0
    ang = np.empty(k)
    for i in range(k):
        ang[i] = math.atan2(pts[i, 1] - cy, pts[i, 0] - cx)
    a = np.sort(ang)
    big = (a[0] + 2 * math.pi) - a[k - 1]
    for i in range(k - 1):
        big = max(big, a[i + 1] - a[i])
    return 360.0 - big * (180.0 / math.pi)


@njit(cache=True)
def window_add(wpos, wf, wcnt, wmeta, pos, force, m):  # pragma: no cover - compiled
    """Store m contacts (pos (>= m, 3), force (>= m,)) in the ring's next slot."""
    slot = wmeta[0]
    for i in range(m):
        for j in range(3):
            wpos[slot, i, j] = pos[i, j]
        wf[slot, i] = force[i]
    wcnt[slot] = m
    wmeta[0] = (slot + 1) % wf.shape[0]
    wmeta[1] = min(wmeta[1] + 1, wf.shape[0])


def touching_points(model: mujoco.MjModel, data: mujoco.MjData, tol: float = TOUCH_TOL) -> np.ndarray:
    """(k, 2) points of the cylinder nearest to each arm geom within ``tol`` [m] of it.

    Geometric (``mj_geomDistance``): a point counts whether or not it carries force.
    """
    cid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "cylinder_grip")
    ft = np.zeros(6)
    out = []
    for g in arm_index(model).arm_geoms:
        dist = mujoco.mj_geomDistance(model, data, int(g), cid, 0.01, ft)
        if dist <= tol:
            out.append(ft[3:5].copy())
    return np.array(out).reshape(-1, 2)


def wrap_gaps_deg(center: np.ndarray, points: np.ndarray) -> tuple[float, float]:
    """Wrap angle and the largest contact-free gap inside it [deg].

    The points' bearings around ``center`` split the circle into gaps; the wrap is 360
    minus the largest gap (the open side), and the inner gap is the largest of the
    others. Fewer than 2 distinct points: (0, 0). (In the plane, a free object is held
    only if the wrap exceeds 180 deg.)
    """
    p = np.asarray(points, float).reshape(-1, 2)
    if len(p) < 2:
        return 0.0, 0.0
    ang = np.sort(np.arctan2(p[:, 1] - center[1], p[:, 0] - center[0]))
    gaps = np.degrees(np.diff(np.append(ang, ang[0] + 2 * math.pi)))
    gaps.sort()  # the largest is the open side; the next largest, the inner gap
    return float(360.0 - gaps[-1]), float(gaps[-2])


def wrap_angle_deg(center: np.ndarray, points: np.ndarray) -> float:
    """360 minus the largest angular gap between the points around ``center`` [deg]."""
    return wrap_gaps_deg(center, points)[0]


def contact_u(model: mujoco.MjModel, data: mujoco.MjData, pos: np.ndarray) -> float:
    """Material coordinate u in [0, 3] of the backbone point nearest to a world position."""
    us = np.linspace(0.0, 3.0, 601)
    pts = material_pose(model, data, us)
    d = np.hypot(pts[:, 0] - pos[0], pts[:, 1] - pos[1])
    j = int(np.argmin(d))
    lo, hi = us[max(j - 1, 0)], us[min(j + 1, 600)]
    fine = np.linspace(lo, hi, 41)
    pf = material_pose(model, data, fine)
    return float(fine[int(np.argmin(np.hypot(pf[:, 0] - pos[0], pf[:, 1] - pos[1])))])


def measured_centre(
    model: mujoco.MjModel, data: mujoco.MjData, params: ArmParams, u_c: float, radius: float, side: int
) -> np.ndarray:
    """The wrapped cylinder's centre [m] (2,) from the arm's measured shape (MuJoCo's
    backbone, :func:`~octarm_mj.plant.mujoco.hardware.material_pose`, the sensor the measured integral
    also reads): each hinge of the tip section beyond u_c (where the links meet; between
    hinges a link is a chord of the arc) proposes p(u) + side (R + r_arm(u)) n(psi(u)),
    n the left normal, and the median of the proposals is the centre. Where the arc hugs
    the cylinder the proposals agree; the median ignores a loose tip. The
    constant-curvature estimate of the same relation (:func:`~octarm_mj.planning.planner.wrap_centre`)
    is off by the wrap's uneven curvature (docs/planner.md)."""
    us, rho = _centre_geometry(params, arm_index(model).hinge_qpos.shape[1], float(u_c), float(radius))
    x = material_pose(model, data, us.copy())  # (a writable array: numba types read-only apart)
    props = np.empty((len(us), 2))
    props[:, 0] = x[:, 0] - side * rho * np.sin(x[:, 2])
    props[:, 1] = x[:, 1] + side * rho * np.cos(x[:, 2])
    return column_median(props)


def column_median(a: np.ndarray) -> np.ndarray:
    """``np.median(a, axis=0)`` of an (n, k) array, bit for bit, without numpy's per-call
    overhead: the middle value of each column, or the mean of the two middle ones; NaN
    where the column has a NaN."""
    s = np.sort(a, axis=0)  # (NaN sorts last)
    m = len(s) // 2
    out = s[m] if len(s) % 2 else (s[m - 1] + s[m]) / 2.0
    out[np.isnan(s[-1])] = np.nan
    return out


@functools.lru_cache(maxsize=64)
def _centre_geometry(params: ArmParams, n: int, u_c: float, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """measured_centre's hinge coordinates u beyond u_c (the tip section's n hinges) and
    the hug's backbone radius R + r_arm(u) [m] at each (cached, read-only)."""
    us = 2.0 + (np.arange(n) + 0.5) / n
    us = us[us > u_c] if np.any(us > u_c) else us[-1:]
    rho = radius + arm_radius_at(params, us)
    us.flags.writeable = False
    rho.flags.writeable = False
    return us, rho
