"""The MuJoCo arm as the controller's "hardware": joint maps, estimator, actuator map.

Everything here is a free function of ``(model, data, ...)`` in the MuJoCo style, plus a
small cached :class:`ArmIndex` of the arm's joint and body ids (built from the names that
:mod:`octarm_mj.plant.mujoco.mjcf` writes).

* :func:`qpos_from_q`: the arm's joints set to the constant-curvature shape q.
* :func:`q_from_qpos` / :func:`estimate`: q-hat = (s_i, k_i) from the segment joints,
  s_i = L0_i + sum of the section's slides, k_i = (sum of its hinges) / s_i, and the rate
  (sdot, kdot = (thetadot - k sdot)/s).
* :func:`ctrl_from_tau`: tau (conjugate to q) -> motor controls [f1, f2, f3, m1, m2, m3]
  by virtual work, m_i = tau_k,i / s_i, f_i = tau_s,i - m_i k_i.
* :func:`material_pose`: pose [X, Z, psi] of material point u read from MuJoCo's bodies.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np
from numba import njit

from octarm_mj.model.dims import PLANAR, ArmDims
from octarm_mj.model.linalg3 import pairwise_sum
from octarm_mj.util.validation import check_q, check_u, check_vec

__all__ = [
    "ArmIndex",
    "arm_index",
    "qpos_from_q",
    "q_from_qpos",
    "estimate",
    "estimate_kernel",
    "estimator_indices",
    "ctrl_from_tau",
    "ctrl_kernel",
    "tau_from_ctrl",
    "applied_kernel",
    "material_pose",
    "arm_polyline",
]


@dataclass(frozen=True)
class ArmIndex:
    """Ids of the arm's elements in a compiled model.

    Attributes:
        n_seg: segments per section N. rest_length: (3,) L0 [m] read from the model.
        hinge_qpos, slide_qpos: (3, N) and (3, N+1) qpos addresses per section.
        hinge_dof, slide_dof: the same as dof addresses.
        point_body: (3, N+2) body ids of section i's polyline: its base, hinge bodies,
            end body. act: (6,) actuator ids [force1..3, moment1..3].
        arm_geoms: ids of the arm's collision geoms; geom_u: (ngeom,) material coordinate
            at the start of each arm collision geom (nan for others), geom_du: its span.
    """

    n_seg: int
    rest_length: np.ndarray
    hinge_qpos: np.ndarray
    slide_qpos: np.ndarray
    hinge_dof: np.ndarray
    slide_dof: np.ndarray
    point_body: np.ndarray
    act: np.ndarray
    arm_geoms: np.ndarray
    geom_sec: np.ndarray
    geom_seg: np.ndarray

    @property
    def dims(self) -> ArmDims:
        """The arm model this MJCF realizes: the planar three-section arm's dimensions."""
        return PLANAR


def _id(model: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    i = mujoco.mj_name2id(model, kind, name)
    if i < 0:
        raise ValueError(f"model has no {kind.name[6:].lower()} named {name!r}: not an octarm model")
    return i


@lru_cache(maxsize=32)
def _index_cached(model_id: int, model: mujoco.MjModel) -> ArmIndex:
    J = mujoco.mjtObj.mjOBJ_JOINT
    B = mujoco.mjtObj.mjOBJ_BODY
    n = 0
    while mujoco.mj_name2id(model, J, f"s1_j{n}_hinge") >= 0:
        n += 1
    if n == 0:
        raise ValueError("model has no joint named 's1_j0_hinge': not an octarm model")
    hq, sq, hd, sd, pb = [], [], [], [], []
    for i in range(3):
        h = [_id(model, J, f"s{i + 1}_j{k}_hinge") for k in range(n)]
        s = [_id(model, J, f"s{i + 1}_j{k}_slide") for k in range(n)] + [_id(model, J, f"s{i + 1}_end_slide")]
        hq.append(model.jnt_qposadr[h])
        sq.append(model.jnt_qposadr[s])
        hd.append(model.jnt_dofadr[h])
        sd.append(model.jnt_dofadr[s])
        base = "base" if i == 0 else f"s{i}_end"
        end = "tip" if i == 2 else f"s{i + 1}_end"
        pb.append(
            [_id(model, B, base)] + [_id(model, B, f"s{i + 1}_j{k}") for k in range(n)] + [_id(model, B, end)]
        )
    act = np.array(
        [_id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"force{i + 1}") for i in range(3)]
        + [_id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, f"moment{i + 1}") for i in range(3)]
    )
    # Rest lengths from the model itself: sum of the body offsets along the section.
    L0 = np.zeros(3)
    for i in range(3):
        L0[i] = float(sum(model.body_pos[b][0] for b in pb[i][1:]))
    geoms, gsec, gseg = [], [], []
    for g in range(model.ngeom):
        nm = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g) or ""
        if nm.endswith("_col") and nm.startswith("s") and "_j" in nm:
            sec = int(nm[1]) - 1
            seg = int(nm.split("_j")[1].split("_")[0])
            geoms.append(g)
            gsec.append(sec)
            gseg.append(seg)
        elif nm == "tip_col":
            geoms.append(g)
            gsec.append(2)
            gseg.append(n)
    return ArmIndex(
        n_seg=n,
        rest_length=L0,
        hinge_qpos=np.array(hq),
        slide_qpos=np.array(sq),
        hinge_dof=np.array(hd),
        slide_dof=np.array(sd),
        point_body=np.array(pb),
        act=act,
        arm_geoms=np.array(geoms),
        geom_sec=np.array(gsec),
        geom_seg=np.array(gseg),
    )


def arm_index(model: mujoco.MjModel) -> ArmIndex:
    """The (cached) :class:`ArmIndex` of an octarm model."""
    if not isinstance(model, mujoco.MjModel):
        raise ValueError(f"model must be a mujoco.MjModel, got {type(model).__name__}")
    return _index_cached(id(model), model)


def qpos_from_q(model: mujoco.MjModel, q, *, qpos: np.ndarray | None = None) -> np.ndarray:
    """qpos (nq,) with the arm on the constant-curvature shape q, the rest at qpos0.

    Every hinge of section i turns theta_i / N; every link stretches by the same fraction,
    full links (s_i - L0_i)/N, the two half links half of that.
    """
    ix = arm_index(model)
    qv = check_q(q)
    out = model.qpos0.copy() if qpos is None else np.array(qpos, dtype=float)
    n = ix.n_seg
    for i in range(3):
        s, k = qv[i], qv[3 + i]
        d = (s - ix.rest_length[i]) / n
        out[ix.hinge_qpos[i]] = s * k / n
        sl = np.full(n + 1, d)
        sl[0] = sl[-1] = d / 2
        out[ix.slide_qpos[i]] = sl
    return out


def q_from_qpos(model: mujoco.MjModel, qpos) -> np.ndarray:
    """Estimator q-hat (6,) [m, 1/m]: s = L0 + sum of slides, k = sum of hinges / s."""
    ix = arm_index(model)
    qp = check_vec(qpos, model.nq, "qpos")
    s = ix.rest_length + qp[ix.slide_qpos].sum(axis=1)
    th = qp[ix.hinge_qpos].sum(axis=1)
    return np.concatenate([s, th / s])


@njit(cache=True)
def estimate_kernel(qpos, qvel, hq, sq, hd, sd, L0, q, qd):  # pragma: no cover - compiled
    """q-hat and its rate into q, qd (6,) from MuJoCo's qpos, qvel: per section i,
    s = L0[i] + the sum of its slides (qpos[sq[i]]), k = (the sum of its hinges,
    qpos[hq[i]]) / s, sdot and kdot = (thetadot - k sdot) / s from qvel[sd[i]], qvel[hd[i]].
    The sums in numpy's pairwise order (:func:`~octarm_mj.model.linalg3.pairwise_sum`, up
    to 128 joints a section)."""
    for i in range(3):
        s = L0[i] + pairwise_sum(qpos, sq[i])
        th = pairwise_sum(qpos, hq[i])
        sdot = pairwise_sum(qvel, sd[i])
        thd = pairwise_sum(qvel, hd[i])
        k = th / s
        q[i], q[3 + i] = s, k
        qd[i], qd[3 + i] = sdot, (thd - k * sdot) / s


@njit(cache=True)
def ctrl_kernel(q, tau, c):  # pragma: no cover - compiled
    """Motor controls c = [f1, f2, f3, m1, m2, m3] realising tau at q (virtual work on a
    constant-curvature section: m_i = tau_k,i / s_i, f_i = tau_s,i - m_i k_i)."""
    for i in range(3):
        m = tau[3 + i] / q[i]
        c[i] = tau[i] - m * q[3 + i]
        c[3 + i] = m


@njit(cache=True)
def applied_kernel(q, c, out):  # pragma: no cover - compiled
    """The torque (conjugate to q) that controls c apply at q: tau_s = f + m k, tau_k = m s."""
    for i in range(3):
        out[i] = c[i] + c[3 + i] * q[3 + i]
        out[3 + i] = c[3 + i] * q[i]


def estimator_indices(model: mujoco.MjModel) -> tuple[np.ndarray, ...]:
    """The arrays :func:`estimate_kernel` reads: (hq, sq, hd, sd) int64 (3, N) joint
    indices and the rest lengths L0 (3,) [m]; ValueError past 127 segments a section."""
    ix = arm_index(model)
    if ix.n_seg + 1 > 128:
        raise ValueError(f"the estimator supports up to 127 segments per section, got {ix.n_seg}")
    idx = tuple(
        np.ascontiguousarray(a, dtype=np.int64)
        for a in (ix.hinge_qpos, ix.slide_qpos, ix.hinge_dof, ix.slide_dof)
    )
    return (*idx, np.ascontiguousarray(ix.rest_length, dtype=float))


def estimate(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    """q-hat (6,) and its rate (6,) from the segment joints of ``data``
    (:func:`estimate_kernel`)."""
    q, qd = np.empty(6), np.empty(6)
    hq, sq, hd, sd, L0 = estimator_indices(model)
    estimate_kernel(data.qpos, data.qvel, hq, sq, hd, sd, L0, q, qd)
    return q, qd


def ctrl_from_tau(q, tau) -> np.ndarray:
    """Motor controls [f1, f2, f3, m1, m2, m3] ([N], [N m]) realising tau (6,).

    Virtual work on a constant-curvature section: f ds + m d(s k) = tau_s ds + tau_k dk
    gives tau_s = f + m k and tau_k = m s (:func:`ctrl_kernel`).
    """
    c = np.empty(6)
    ctrl_kernel(check_q(q), check_vec(tau, 6, "tau"), c)
    return c


def tau_from_ctrl(q, ctrl) -> np.ndarray:
    """Inverse of :func:`ctrl_from_tau`: tau_s = f + m k, tau_k = m s (:func:`applied_kernel`)."""
    out = np.empty(6)
    applied_kernel(check_q(q), check_vec(ctrl, 6, "ctrl"), out)
    return out


def arm_polyline(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """(3, N+2, 2) world (x, y) of each section's polyline: base, hinge points, end."""
    ix = arm_index(model)
    return data.xpos[ix.point_body][..., :2].copy()


def material_pose(model: mujoco.MjModel, data: mujoco.MjData, u) -> np.ndarray:
    """Pose [X, Z, psi] (paper frame) of material point(s) u, read from MuJoCo.

    Section i's material fraction f maps to the polyline base - hinges - end at the arc
    position of the discretization: hinge n sits at f = (n + 1/2)/N, with linear
    interpolation along each link (each link stretches uniformly). psi is the direction
    from the hinge angles: at a hinge the mean of its two links' directions, linear in f
    in between (not wrapped to (-pi, pi]). Positions require
    ``mj_kinematics`` (or a step) on data.

    Returns:
        (3,) for scalar u, else (n, 3).
    """
    ix = arm_index(model)
    uv, scalar = check_u(u)
    out = np.empty((len(uv), 3))
    material_pose_gather(data.xpos, data.qpos, ix.point_body, ix.hinge_qpos, uv, out)
    return out[0] if scalar else out


@njit(cache=True)
def material_pose_gather(xpos, qpos, point_body, hinge_qpos, us, out):  # pragma: no cover - compiled
    """:func:`_material_pose_kernel` of ``xpos[point_body]``, ``qpos[hinge_qpos]`` (the
    full MuJoCo arrays and the arm's index arrays), gathered without a Python copy."""
    pts = np.empty((point_body.shape[0], point_body.shape[1], 3))
    for i in range(point_body.shape[0]):
        for j in range(point_body.shape[1]):
            for c in range(3):
                pts[i, j, c] = xpos[point_body[i, j], c]
    phi = np.empty(hinge_qpos.shape)
    for i in range(hinge_qpos.shape[0]):
        for j in range(hinge_qpos.shape[1]):
            phi[i, j] = qpos[hinge_qpos[i, j]]
    _material_pose_kernel(pts, phi, us, out)


@njit(cache=True, inline="always")
def _material_pose_kernel(pts, phi, us, out):  # pragma: no cover - compiled
    """pts (3, N+2, 3) polyline body positions, phi (3, N) hinge angles, us (m,)."""
    n = phi.shape[1]
    psi0 = np.zeros(4)
    for i in range(3):
        psi0[i + 1] = psi0[i] + phi[i].sum()
    for a in range(us.shape[0]):
        uu = us[a]
        sec = min(int(math.floor(uu)), 2)
        f = uu - sec
        # knots: 0, (j + 1/2)/N for j < N, 1; find the link j (0..N) containing f
        j = int(math.floor(f * n + 0.5))
        if j > n:
            j = n
        k0 = 0.0 if j == 0 else (j - 0.5) / n
        k1 = 1.0 if j == n else (j + 0.5) / n
        w = (f - k0) / (k1 - k0)
        out[a, 0] = pts[sec, j, 0] + w * (pts[sec, j + 1, 0] - pts[sec, j, 0])
        out[a, 1] = pts[sec, j, 1] + w * (pts[sec, j + 1, 1] - pts[sec, j, 1])
        # tangent at the knots: 0, cum(phi) - phi/2 at hinges, theta at the end
        c = 0.0
        for m in range(j):
            c += phi[sec, m]
        a0 = 0.0 if j == 0 else c - 0.5 * phi[sec, j - 1]  # knot j = hinge j-1 (or base)
        a1 = c if j == n else c + 0.5 * phi[sec, j]  # knot j+1 = hinge j (or the end)
        out[a, 2] = psi0[sec] + a0 + w * (a1 - a0)
