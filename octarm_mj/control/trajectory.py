"""Desired task-space trajectories x_d(t).

A trajectory is any callable ``traj(t) -> (x_d, xd_d, xdd_d)``, each (m,) (the arm's
task pose; [m, m, rad] for the planar arm) and their first two time derivatives.
:class:`PaperPath` (eq. (25)) and :class:`ShiftedPath`'s shift are planar: they move
the pose's first two coordinates (X, Z). Null-space sub-tasks g(t) are in
:mod:`octarm_mj.control.subtasks`.

The trajectories defined here evaluate through one compiled kernel,
:func:`trajectory_kernel`, from a kind code and a parameter array (:func:`trajectory_spec`), so
that the controller's compiled step (:mod:`octarm_mj.control.fused`) evaluates them with the same
arithmetic. Their parameters are fixed at construction (frozen dataclasses); only a
:class:`ShiftedPath`'s shift changes, through :meth:`ShiftedPath.steer`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from octarm_mj.model.arm import task_point
from octarm_mj.model.dims import MAX_N_Q
from octarm_mj.model.kinematics import split_u
from octarm_mj.util.validation import check_vec, refuse_rebinding

__all__ = ["PaperPath", "HoldPose", "MinJerk", "ConfigPath", "ShiftedPath", "trajectory_spec"]

TRAJ_HOLD, TRAJ_MINJERK, TRAJ_CONFIG, TRAJ_PAPER = 0, 1, 2, 3
TRAJ_GIVEN = -1  # x_d given by the controller's caller (a trajectory evaluated in Python)
TRAJ_NP = 2 * MAX_N_Q + 4  # length of a trajectory's parameter array; each kind names its slots
HOLD_X = 0  # HoldPose: the pose (m)
# MinJerk: start (m), end (m), start time, duration: slots MJ_A, mj_b(m), mj_t0(m), mj_t(m)
MJ_A = 0
# ConfigPath: q_a, q_b (n each), t0, T, u's section, fraction: config_slots(n)
PP_X0, PP_Z0, PP_AX, PP_AZ, PP_W = 0, 1, 2, 3, 4  # PaperPath: centre, amplitudes, omega
NO_SHIFT = np.full(6, np.nan)  # a shift state that is never steered (see ShiftedPath)


@njit(cache=True, inline="always")
def minjerk_slots(m):  # pragma: no cover - compiled
    """MinJerk's slots for a pose of m coordinates: start, end, start time, duration."""
    return 0, m, 2 * m, 2 * m + 1


@njit(cache=True, inline="always")
def config_slots(n):  # pragma: no cover - compiled
    """ConfigPath's slots for n joint coordinates: q_a, q_b, t0, T, section, fraction."""
    return 0, n, 2 * n, 2 * n + 1, 2 * n + 2, 2 * n + 3


@njit(cache=True)
def _pow(x, n):  # pragma: no cover - compiled
    """x ** n through the C library's pow, as Python evaluates a float to an integer
    power (LLVM would expand a constant exponent into products, rounded differently)."""
    return x ** (n + 0.0 * x)


@njit(cache=True)
def min_jerk_kernel(a, b, t, t0, T, out):  # pragma: no cover - compiled
    """Minimum-jerk move a -> b (n,) over [t0, t0 + T]: value, rate, acceleration into
    out (3, n)."""
    r = min(max((t - t0) / T, 0.0), 1.0)
    inside = 0.0 < t - t0 and t - t0 < T
    r2, r3, r4, r5 = _pow(r, 2.0), _pow(r, 3.0), _pow(r, 4.0), _pow(r, 5.0)
    s = 10.0 * r3 - 15.0 * r4 + 6.0 * r5
    sd = (30.0 * r2 - 60.0 * r3 + 30.0 * r4) / T if inside else 0.0
    sdd = (60.0 * r - 180.0 * r2 + 120.0 * r3) / _pow(T, 2.0) if inside else 0.0
    for i in range(a.shape[0]):
        d = b[i] - a[i]
        out[0, i] = a[i] + s * d
        out[1, i] = sd * d
        out[2, i] = sdd * d


@njit(cache=True, inline="always")
def shift_kernel(shift, t, out):  # pragma: no cover - compiled
    """A ShiftedPath's d(t) and d_dot(t) (2,) into out (2, 2) from its state ``shift``
    (6,) [d0 (2) m, rate (2) m/s, t0 s (NaN: never steered, d = 0), limit m]: d = d0 +
    (t - t0) rate, each component clipped to +-limit, its rate 0 where it is held."""
    for i in range(2):
        out[0, i] = 0.0
        out[1, i] = 0.0
    if shift[4] != shift[4]:
        return
    lim = shift[5]
    for i in range(2):
        d = shift[i] + (t - shift[4]) * shift[2 + i]
        out[0, i] = min(max(d, -lim), lim)
        out[1, i] = 0.0 if abs(d) >= lim else shift[2 + i]


@njit(cache=True, inline="always")
def config_path_kernel(p, t, out):  # pragma: no cover - compiled
    """A ConfigPath's q*(t), q*_dot, q*_ddot (n,) into out (3, n) from its parameters p."""
    n = out.shape[1]
    qa, qb, t0, tt, _, _ = config_slots(n)
    min_jerk_kernel(p[qa : qa + n], p[qb : qb + n], t, p[t0], p[tt], out)


@njit(cache=True)
def trajectory_kernel(kind, p, shift, t, n, out):  # pragma: no cover - compiled
    """x_d, xd_dot, xd_ddot (m,) each into out (3, m) at time t [s] of the trajectory of
    ``kind`` with parameters p (TRAJ_NP,; its kind's slots) and planar shift state
    ``shift`` (6,) [d0 (2) m, rate (2) m/s, t0 s (NaN: never steered), limit m]; n the
    arm's joint coordinates (a ConfigPath's)."""
    m = out.shape[1]
    for r in range(3):
        for c in range(m):
            out[r, c] = 0.0
    if kind == TRAJ_HOLD:
        for i in range(m):
            out[0, i] = p[HOLD_X + i]
    elif kind == TRAJ_MINJERK:
        a0, b0, t0, tt = minjerk_slots(m)
        min_jerk_kernel(p[a0 : a0 + m], p[b0 : b0 + m], t, p[t0], p[tt], out)
    elif kind == TRAJ_CONFIG:
        cfg = np.empty((3, n))
        config_path_kernel(p, t, cfg)
        sec, frac = config_slots(n)[4:6]
        kin = np.empty((2 + 2 * m, n))
        task_point(cfg[0], cfg[1], int(p[sec]), p[frac], kin)
        J = kin[2 : 2 + m].copy()
        Jd = kin[2 + m :].copy()
        qsd = cfg[1].copy()
        qsdd = cfg[2].copy()
        v = J @ qsd
        a = J @ qsdd + Jd @ qsd
        for i in range(m):
            out[0, i] = kin[0, i]
            out[1, i] = v[i]
            out[2, i] = a[i]
    else:  # TRAJ_PAPER: eq. (25)
        w = p[PP_W]
        s, c = math.sin(w * t), math.cos(w * t)
        out[0, 0] = p[PP_X0] + p[PP_AX] * s
        out[0, 1] = p[PP_Z0] + p[PP_AZ] * s
        out[1, 0] = p[PP_AX] * w * c
        out[1, 1] = p[PP_AZ] * w * c
        out[2, 0] = -p[PP_AX] * w * w * s
        out[2, 1] = -p[PP_AZ] * w * w * s
    if shift[4] == shift[4]:  # steered at least once
        dv = np.empty((2, 2))
        shift_kernel(shift, t, dv)
        for i in range(2):
            out[0, i] += dv[0, i]
            out[1, i] += dv[1, i]


def _length(v: Any) -> int:
    """The length of a 1-D vector argument (1 for a scalar: check_vec then names it)."""
    return int(np.size(v)) if np.ndim(v) == 1 else 1


class Packed:
    """A frozen component's parameters as one array, ``params`` (set once, in
    ``__post_init__``; not a dataclass field, so equality, ``replace`` and ``asdict`` see
    only the component's own fields)."""

    @property
    def params(self) -> np.ndarray:
        return self.__dict__["_params"]


def _params(*parts: Any) -> np.ndarray:
    p = np.zeros(TRAJ_NP)
    v = np.concatenate([np.atleast_1d(np.asarray(x, float)) for x in parts])
    if len(v) > TRAJ_NP:
        raise ValueError(f"a trajectory's parameters hold at most {TRAJ_NP} numbers, got {len(v)}")
    p[: len(v)] = v
    return p


def _evaluate(
    kind: int, p: np.ndarray, shift: np.ndarray, t: float, m: int, n: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    out = np.empty((3, m))
    trajectory_kernel(kind, p, shift, float(t), n, out)
    return out[0], out[1], out[2]


def trajectory_dims(traj: Any) -> tuple[int | None, int | None]:
    """(m, n) a trajectory of this module fixes: its pose's length m and a ConfigPath's
    joint coordinates n (None where it does not fix one)."""
    if type(traj) is ShiftedPath:
        return trajectory_dims(traj.base)
    if type(traj) is ConfigPath:
        return None, len(traj.q_a)
    if type(traj) in (HoldPose, MinJerk, PaperPath):
        return traj.dim, None
    return None, None


def trajectory_spec(traj: Any) -> tuple[int, np.ndarray, np.ndarray] | None:
    """(kind, parameters (TRAJ_NP,), shift state (6,), live) of a trajectory defined in
    this module, or None for any other callable (evaluated in Python)."""
    if type(traj) is ShiftedPath:
        base = trajectory_spec(traj.base)
        if base is None or base[2] is not NO_SHIFT:
            return None
        return base[0], base[1], traj.state
    if type(traj) in (HoldPose, MinJerk, ConfigPath, PaperPath):
        return traj.kind, traj.params, NO_SHIFT
    return None


@dataclass(frozen=True)
class PaperPath(Packed):
    """The paper's eq. (25): X = 0.7494 + 0.01 sin(pi t/6), Z = 0.124 + 0.05 sin(pi t/6), psi = 0."""

    x0: float = 0.7494
    z0: float = 0.124
    ax: float = 0.01
    az: float = 0.05
    omega: float = np.pi / 6.0

    kind = TRAJ_PAPER

    def __post_init__(self) -> None:
        object.__setattr__(self, "_params", _params(self.x0, self.z0, self.ax, self.az, self.omega))

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return _evaluate(TRAJ_PAPER, self.params, NO_SHIFT, t, 3)

    @property
    def dim(self) -> int:
        """The pose's length: 3, [X, Z, psi]."""
        return 3


@dataclass(frozen=True)
class HoldPose(Packed):
    """A constant pose x (m,) [m, m, rad for the planar arm]: regulation."""

    x: tuple

    def __post_init__(self) -> None:
        object.__setattr__(self, "x", tuple(check_vec(self.x, _length(self.x), "HoldPose.x")))
        object.__setattr__(self, "_params", _params(self.x))

    kind = TRAJ_HOLD

    @property
    def dim(self) -> int:
        """The pose's length m."""
        return len(self.x)

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return _evaluate(TRAJ_HOLD, self.params, NO_SHIFT, t, self.dim)


@dataclass(frozen=True)
class MinJerk(Packed):
    """Minimum-jerk move from x_start to x_end over [t0, t0 + duration], then hold."""

    x_start: tuple
    x_end: tuple
    t0: float
    duration: float

    def __post_init__(self) -> None:
        m = _length(self.x_start)
        object.__setattr__(self, "x_start", tuple(check_vec(self.x_start, m, "x_start")))
        object.__setattr__(self, "x_end", tuple(check_vec(self.x_end, m, "x_end")))
        if not self.duration > 0:
            raise ValueError(f"MinJerk.duration must be > 0, got {self.duration!r}")
        object.__setattr__(self, "_params", _params(self.x_start, self.x_end, self.t0, self.duration))

    kind = TRAJ_MINJERK

    @property
    def dim(self) -> int:
        """The pose's length m."""
        return len(self.x_start)

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return _evaluate(TRAJ_MINJERK, self.params, NO_SHIFT, t, self.dim)


@dataclass(frozen=True)
class ConfigPath(Packed):
    """A minimum-jerk path in configuration space and the task-space image of point u.

    q*(t) goes from q_a to q_b over [t0, t0 + duration]; as a trajectory it returns
    x_d = pose(q*, u), xdot_d = J q*_dot, xddot_d = J q*_ddot + Jdot q*_dot, so that a
    task-space controller and a configuration sub-task (:class:`WeightedSubtask`) agree.
    q_a and q_b are the arm's configurations (n,); ``m`` the length of its task pose.
    """

    q_a: tuple
    q_b: tuple
    t0: float
    duration: float
    u: float = 3.0
    m: int = 3

    def __post_init__(self) -> None:
        from octarm_mj.util.validation import check_u

        n = _length(self.q_a)
        object.__setattr__(self, "q_a", tuple(check_vec(self.q_a, n, "q_a")))
        object.__setattr__(self, "q_b", tuple(check_vec(self.q_b, n, "q_b")))
        if isinstance(self.m, bool) or not isinstance(self.m, int) or not 0 < self.m <= n:
            raise ValueError(f"ConfigPath.m must be an int in 1..{n}, got {self.m!r}")
        check_u(self.u)
        if not self.duration > 0:
            raise ValueError(f"ConfigPath.duration must be > 0, got {self.duration!r}")
        sec, f = split_u(float(self.u))
        p = _params(self.q_a, self.q_b, self.t0, self.duration, sec, f)
        object.__setattr__(self, "_params", p)

    kind = TRAJ_CONFIG

    def config(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q*(t), q*_dot, q*_ddot (each (n,))."""
        out = np.empty((3, len(self.q_a)))
        config_path_kernel(self.params, float(t), out)
        return out[0], out[1], out[2]

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return _evaluate(TRAJ_CONFIG, self.params, NO_SHIFT, t, self.m, len(self.q_a))


class ShiftedPath:
    """A trajectory plus a planar shift d(t) (2,) [m] of its position:
    (x + [d, 0], xdot + [d_dot, 0], xddot). d moves at the rate d_dot [m/s] last given to
    :meth:`steer` (piecewise linear in t, continuous); each component stays within
    +-``limit`` [m], its rate 0 while it is held there.

    ``state`` (6,) holds [d0 (2), rate (2), t0, limit]: d = d0 + (t - t0) rate, clipped.
    """

    def __init__(self, base: Any, limit: float) -> None:
        if not callable(base):
            raise ValueError(f"ShiftedPath.base must be a trajectory, got {type(base).__name__}")
        if not (math.isfinite(limit) and limit > 0):
            raise ValueError(f"ShiftedPath.limit must be > 0 [m], got {limit!r}")
        self.base = base
        self.limit = float(limit)
        self.state = np.array([0.0, 0.0, 0.0, 0.0, np.nan, self.limit])

    def __setattr__(self, name: str, value: Any) -> None:
        refuse_rebinding(self, name, frozenset(("base", "limit", "state")))
        object.__setattr__(self, name, value)

    def shift(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """d(t) and d_dot(t) (each (2,))."""
        out = np.empty((2, 2))
        shift_kernel(self.state, float(t), out)
        return out[0], out[1]

    def steer(self, t: float, rate: np.ndarray) -> None:
        """From time t [s], move d at ``rate`` (2,) [m/s]."""
        r = check_vec(rate, 2, "rate")
        d0 = self.shift(t)[0]
        self.state[0:2] = d0
        self.state[2:4] = r
        self.state[4] = float(t)

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        spec = trajectory_spec(self)
        if spec is not None:
            m, n = trajectory_dims(self.base)
            if m is None:
                m = self.base.m
            return _evaluate(spec[0], spec[1], spec[2], t, m, n or 0)
        x, xd, xdd = self.base(t)
        x = np.array(x, float)
        xd = np.array(xd, float)
        d, v = self.shift(t)
        x[:2] += d
        xd[:2] += v
        return x, xd, np.asarray(xdd, float)
