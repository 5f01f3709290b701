"""Null-space sub-task signals g(t) of eq. (9).

A sub-task is any callable ``sub(t, q, qd) -> (g, g_dot)``, each (6,), the desired
configuration velocity of eq. (9) [m/s, 1/(m s)] and its total time derivative along
the motion. Desired task-space paths are in :mod:`octarm_mj.control.trajectory`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from octarm_mj.control.subtask_kernels import (
    MAX_PARTS,
    SUB_CURL,
    SUB_NP,
    SUB_POSTURE,
    SUB_WEIGHTED,
    _curl_kernel,
    curl_kernel,
    posture_kernel,
    weighted_rest_kernel,
)
from octarm_mj.control.trajectory import NO_SHIFT, TRAJ_NP, ConfigPath, Packed, trajectory_spec
from octarm_mj.model.kinematics import split_u
from octarm_mj.util.validation import check_vec, read_only, refuse_rebinding

__all__ = ["ZeroSubtask", "PostureSubtask", "TimeSubtask", "CurlSubtask", "WeightedSubtask", "SumSubtask"]


@dataclass(frozen=True)
class ZeroSubtask:
    """g = 0: the null-space velocity is damped to zero (no self-motion)."""

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(6), np.zeros(6)


@dataclass(frozen=True)
class PostureSubtask(Packed):
    """g = K_g (q* - q), each component clipped to +-max_rate: drift toward a posture.

    Used for joint-limit avoidance while tracking (q* = a mid-range posture) and, in the
    grasping mode, to bend the free part of the arm (q* with a larger tip curvature and the
    lengths held). g_dot is the exact time derivative along the motion, -K_g qd where the
    clip is inactive and 0 where it saturates.

    Attributes:
        q_target: (6,) target posture [m, 1/m].
        gain: (6,) K_g [1/s].
        max_rate: (6,) clip on |g| [m/s, 1/(m s)].
    """

    q_target: tuple
    gain: tuple
    max_rate: tuple = field(default=(np.inf,) * 6)

    def __post_init__(self) -> None:
        object.__setattr__(self, "q_target", tuple(check_vec(self.q_target, 6, "q_target")))
        g = np.broadcast_to(np.asarray(self.gain, float), (6,))
        r = np.broadcast_to(np.asarray(self.max_rate, float), (6,))
        if np.any(~np.isfinite(g)) or np.any(g < 0):
            raise ValueError(f"PostureSubtask.gain must be finite and >= 0, got {self.gain!r}")
        if np.any(np.isnan(r)) or np.any(r <= 0):
            raise ValueError(f"PostureSubtask.max_rate must be > 0, got {self.max_rate!r}")
        object.__setattr__(self, "gain", tuple(g.tolist()))
        object.__setattr__(self, "max_rate", tuple(r.tolist()))
        p = np.zeros(SUB_NP)
        p[0:18] = np.concatenate([self.q_target, g, r])
        object.__setattr__(self, "_params", p)

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out = np.empty((2, 6))
        posture_kernel(self.params, np.asarray(q, float), np.asarray(qd, float), out)
        return out[0], out[1]


class TimeSubtask:
    """g given as explicit functions of time: ``g(t)`` and ``g_dot(t)``, each (6,)."""

    def __init__(self, g, g_dot) -> None:
        self._g, self._gd = g, g_dot

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self._g(t), float), np.asarray(self._gd(t), float)


class CurlSubtask:
    """Grasping-mode sub-task: curl the arm about a held task point, inside the null space.

    g = r(q) n(q), where n is the null-space direction of the task Jacobian J(q, u) (3, 6)
    that moves the *driven* coordinates at unit rate (``drive``, e.g. k3), keeps the
    ``fixed`` coordinates still (e.g. the tip section's length) and moves the remaining
    ones by the weighted minimum-norm amount that keeps the task point's pose:
    J_F y = -J d, y = W^-1 J_F^T (J_F W^-1 J_F^T)^-1 (-J d), n = d + y. Because J n = 0,
    P g = g, so Theorem 2 gives qd's null-space part -> g exactly. The rate
    r = clip(K (c* - c), +-r_max) drives the first driven coordinate c to c*. g_dot is the
    exact derivative along the motion (from J and Jdot). Where the curl is blocked (by
    the object), qd cannot follow g and the null-space loop of eq. (11) presses with
    M P K_N (g - qd): the grasp's squeeze grows with K r_max.

    Args:
        u: material coordinate of the held point (the controller's task point).
        drive: (6,) direction of the driven coordinates (e.g. unit k3).
        target: c* [units of the first driven coordinate].
        gain: K [1/s]. max_rate: r_max.
        fixed: indices held still (besides the driven ones).
        weights: (6,) metric W on the free coordinates (large = move less).
        ramp: if given, the set point c*(t) moves from the value at the first call to
            ``target`` at this rate [units of c per s], and r = c*_dot + K (c* - c) (a
            stiff position loop on a smooth set point); else c* = target.
        hold: optional (q_hold (6,), gain (6,) [1/s]): an added posture term
            Lambda (q_hold - q) (e.g. on the section lengths) that keeps the coordinates
            the curl does not drive from drifting; it is projected by P like any g.
    """

    def __init__(
        self,
        u: float,
        drive,
        target: float,
        *,
        gain: float = 1.0,
        max_rate: float = 2.0,
        fixed: tuple[int, ...] = (),
        weights=(100.0, 100.0, 100.0, 1.0, 1.0, 1.0),
        hold: tuple | None = None,
        ramp: float | None = None,
    ) -> None:
        from octarm_mj.util.validation import check_u

        check_u(u)
        self.u = float(u)
        self.drive = check_vec(drive, 6, "drive")
        if not np.any(self.drive != 0):
            raise ValueError("CurlSubtask.drive must not be all zero")
        self.lead = int(np.argmax(np.abs(self.drive)))
        self.target = float(target)
        if not (gain > 0 and max_rate > 0):
            raise ValueError(f"CurlSubtask gain and max_rate must be > 0, got {gain}, {max_rate}")
        self.gain, self.max_rate = float(gain), float(max_rate)
        w = check_vec(weights, 6, "weights")
        if np.any(w <= 0):
            raise ValueError(f"CurlSubtask.weights must be > 0, got {w.tolist()}")
        self.free = np.array([i for i in range(6) if self.drive[i] == 0 and i not in fixed], dtype=np.int64)
        if len(self.free) < 3:
            raise ValueError(f"CurlSubtask needs >= 3 free coordinates, got {self.free.tolist()}")
        self.winv = 1.0 / w[self.free]
        self._sec, self._f = split_u(self.u)
        if ramp is not None and not (np.isfinite(ramp) and ramp > 0):
            raise ValueError(f"CurlSubtask.ramp must be > 0, got {ramp!r}")
        self.ramp = None if ramp is None else float(ramp)
        self.state = np.array([np.nan, 0.0])  # [t0 of the ramp (NaN: not started), c0]
        self.q_hold = np.zeros(6)
        self.hold_gain = np.zeros(6)
        if hold is not None:
            self.q_hold = check_vec(hold[0], 6, "hold q")
            self.hold_gain = np.broadcast_to(np.asarray(hold[1], float), (6,)).copy()
            if np.any(~np.isfinite(self.hold_gain)) or np.any(self.hold_gain < 0):
                raise ValueError(f"CurlSubtask hold gain must be >= 0, got {hold[1]!r}")
        for name in ("drive", "winv", "q_hold", "hold_gain"):
            object.__setattr__(self, name, read_only(getattr(self, name), len(getattr(self, name)), name))
        self.free.setflags(write=False)
        self.params = np.zeros(SUB_NP)
        self._pack()

    def _pack(self) -> None:
        p = self.params
        nf = len(self.free)
        p[0:6] = self.drive
        p[6] = nf
        p[7 : 7 + nf] = self.free
        p[13 : 13 + nf] = self.winv
        p[19:26] = [self._sec, self._f, self.lead, self.target, self.gain, self.max_rate, np.nan]
        if self.ramp is not None:
            p[25] = self.ramp
        p[26:32] = self.q_hold
        p[32:38] = self.hold_gain

    def __setattr__(self, name: str, value: Any) -> None:
        # After construction, the target, gains, ramp and hold may be set (e.g. the hold
        # posture at the end of a wrap): checked, then repacked into ``params`` in place,
        # so they reach the compiled kernel. The rest is fixed.
        if "params" in self.__dict__:
            refuse_rebinding(self, name, _CURL_FIXED)
            value = _checked_curl(name, value)
        object.__setattr__(self, name, value)
        if name in _CURL_PARAMS and "params" in self.__dict__:
            self._pack()

    def direction(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unit-rate null-space direction n (6,) and its time derivative (6,)."""
        out = np.empty((2, 6))
        _curl_kernel(
            np.asarray(q, float),
            np.asarray(qd, float),
            self._sec,
            self._f,
            self.drive,
            self.free,
            self.winv,
            out,
        )
        return out[0], out[1]

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out = np.empty((2, 6))
        curl_kernel(self.params, self.state, float(t), np.asarray(q, float), np.asarray(qd, float), out)
        return out[0], out[1]


class WeightedSubtask:
    """Unit-consistent redundancy resolution as a sub-task.

        g = J_W^# xdot_d + (I - J_W^# J) K (q* - q),   J_W^# = W^-1 J^T (J W^-1 J^T)^-1

    The paper's J+ (eq. (27)) and its projector P = I - J+ J are Euclidean in q, which
    mixes metres and 1/m: on the OctArm, J+ moves the tip mostly by shifting length between
    sections, and a posture term K (q* - q) projected by P trades length deviations for
    curvature ones (it can even push the lengths away from q*). With this g, both parts of
    g lie where eq. (11) passes them unchanged (J J_W^# = I, so P J_W^# v = J_W^# v - J+ v;
    and I - J_W^# J maps into the null space of J), and the closed loop with e_N -> 0 moves
    as qd = J_W^# xdot_d + P_W K (q* - q), P_W = I - J_W^# J: the W-weighted resolution,
    with the W-norm of q - q* non-increasing through the null space. g_dot is exact along
    the motion (from J and Jdot).

    With a moving target q*(t) (a :class:`ConfigPath`), the posture term becomes
    P_W (q*_dot + K (q* - q)); when x_d(t) is the image of q*(t) (J q*_dot = xdot_d),
    g = q*_dot + P_W K (q* - q): the arm follows the configuration path itself.

    Args:
        trajectory: x_d(t) -> (x_d, xd_dot, xd_ddot) (the controller's), or None for
            a pure posture term.
        u: task point (material coordinate).
        q_target: q* (6,), or a :class:`ConfigPath`. gain: K [1/s] (scalar or (6,)).
        weights: (6,) W (large = move less); default lengths 100, curvatures 1
            (a 1 cm length change costs as much as a 0.1 1/m curvature change).
    """

    def __init__(
        self,
        trajectory,
        u: float,
        q_target,
        *,
        gain=1.0,
        weights=(100.0, 100.0, 100.0, 1.0, 1.0, 1.0),
    ) -> None:
        from octarm_mj.util.validation import check_u

        check_u(u)
        self.trajectory = trajectory
        self.u = float(u)
        self.path = q_target if isinstance(q_target, ConfigPath) else None
        self.q_target = np.asarray(self.path.q_b, float) if self.path else check_vec(q_target, 6, "q_target")
        self.gain = np.broadcast_to(np.asarray(gain, float), (6,)).copy()
        if np.any(~np.isfinite(self.gain)) or np.any(self.gain < 0):
            raise ValueError(f"WeightedSubtask.gain must be >= 0, got {gain!r}")
        w = check_vec(weights, 6, "weights")
        if np.any(w <= 0):
            raise ValueError(f"WeightedSubtask.weights must be > 0, got {w.tolist()}")
        self.winv = 1.0 / w
        self._sec, self._f = split_u(self.u)
        for name in ("q_target", "gain", "winv"):
            object.__setattr__(self, name, read_only(getattr(self, name), 6, name))
        self.params = np.zeros(SUB_NP)
        self._pack()

    def _pack(self) -> None:
        p = self.params
        p[0:2] = self._sec, self._f
        p[2:8] = self.winv
        p[8:14] = self.gain
        p[14:20] = self.q_target
        p[20] = 0.0 if self.path is None else 1.0
        p[21] = -2.0  # no trajectory
        self.__dict__["shift"] = NO_SHIFT  # the trajectory's live shift (copied into p[38:44])
        if self.trajectory is not None:
            spec = trajectory_spec(self.trajectory)
            p[21] = -1.0 if spec is None else spec[0]
            if spec is not None:
                p[22 : 22 + TRAJ_NP] = spec[1]
                self.__dict__["shift"] = spec[2]
        if self.path is not None:
            p[44 : 44 + TRAJ_NP] = self.path.params

    def __setattr__(self, name: str, value: Any) -> None:
        # As CurlSubtask: q_target and gain may be set after construction (checked and
        # repacked); the trajectory, path, task point and weights are fixed.
        if "params" in self.__dict__:
            refuse_rebinding(self, name, _WEIGHTED_FIXED)
            if name == "q_target":
                value = read_only(value, 6, "q_target")
            elif name == "gain":
                value = read_only(np.broadcast_to(np.asarray(value, float), (6,)), 6, "gain")
                if np.any(value < 0):
                    raise ValueError(f"WeightedSubtask.gain must be >= 0, got {value.tolist()}")
        object.__setattr__(self, name, value)
        if name in _WEIGHTED_PARAMS and "params" in self.__dict__:
            self._pack()

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.trajectory is not None:
            _, v, a = self.trajectory(t)
        else:
            v, a = np.zeros(3), np.zeros(3)
        out = np.empty((2, 6))
        weighted_rest_kernel(
            self.params,
            float(t),
            np.asarray(q, float),
            np.asarray(qd, float),
            np.ascontiguousarray(v, float),
            np.ascontiguousarray(a, float),
            out,
        )
        return out[0], out[1]


class SumSubtask:
    """The sum of sub-tasks: g = sum g_i, g_dot = sum g_dot_i (e.g. a curl plus the
    weighted resolution of a moving task point, :class:`WeightedSubtask` with gain 0)."""

    def __init__(self, *parts) -> None:
        if not parts:
            raise ValueError("SumSubtask needs at least one sub-task")
        self._parts = tuple(parts)

    @property
    def parts(self) -> tuple:
        """The summed sub-tasks, in order (fixed once built)."""
        return self._parts

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        g, gd = np.zeros(6), np.zeros(6)
        for p in self.parts:
            a, b = p(t, q, qd)
            g += a
            gd += b
        return g, gd


def subtask_spec(sub: Any) -> list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] | None:
    """The parts of a sub-task defined in this module as (kind, parameters (SUB_NP,),
    live state (2,), live trajectory shift (6,)), a :class:`SumSubtask` flattened in
    order; None if any part is another callable or there are more than MAX_PARTS."""
    tp = type(sub)
    if tp is ZeroSubtask:
        return []
    if tp is PostureSubtask:
        return [(SUB_POSTURE, sub.params, _NO_STATE, NO_SHIFT)]
    if tp is CurlSubtask:
        return [(SUB_CURL, sub.params, sub.state, NO_SHIFT)]
    if tp is WeightedSubtask:
        if sub.params[21] == -1.0:  # a trajectory evaluated in Python
            return None
        return [(SUB_WEIGHTED, sub.params, _NO_STATE, sub.shift)]
    if tp is SumSubtask:
        parts: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = []
        for k, p in enumerate(sub.parts):
            if k > 0 and type(p) is SumSubtask:
                return None  # a + (b + c) is not (a + b) + c to the last bit
            more = subtask_spec(p)
            if more is None:
                return None
            parts += more
        return parts if len(parts) <= MAX_PARTS else None
    return None


_NO_STATE = np.zeros(2)
_CURL_PARAMS = frozenset(("target", "gain", "max_rate", "ramp", "q_hold", "hold_gain"))  # settable
_WEIGHTED_PARAMS = frozenset(("q_target", "gain"))
_CURL_FIXED = frozenset(("u", "drive", "lead", "free", "winv", "_sec", "_f", "state", "params"))
_WEIGHTED_FIXED = frozenset(("trajectory", "path", "u", "winv", "_sec", "_f", "shift", "params"))


def _checked_curl(name: str, value: Any) -> Any:
    """A CurlSubtask parameter set after construction, checked as the constructor does."""
    if name in ("q_hold", "hold_gain"):
        v = read_only(np.broadcast_to(np.asarray(value, float), (6,)), 6, name)
        if name == "hold_gain" and np.any(v < 0):
            raise ValueError(f"CurlSubtask hold gain must be >= 0, got {v.tolist()}")
        return v
    if name in ("target", "gain", "max_rate", "ramp") and value is not None:
        x, need = float(value), "finite" if name == "target" else "> 0"
        if not math.isfinite(x) or (name != "target" and x <= 0):
            raise ValueError(f"CurlSubtask.{name} must be {need}, got {value!r}")
        return x
    return value
