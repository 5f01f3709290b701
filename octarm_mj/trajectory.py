"""Desired task-space trajectories x_d(t) and null-space sub-task signals g(t).

A trajectory is any callable ``traj(t) -> (x_d, xd_d, xdd_d)``, each (3,) [m, m, rad]
and their first two time derivatives. A sub-task is any callable
``sub(t, q, qd) -> (g, g_dot)``, each (6,), the desired configuration velocity of
eq. (9) [m/s, 1/(m s)] and its total time derivative along the motion.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .validation import check_vec

__all__ = [
    "PaperPath",
    "HoldPose",
    "MinJerk",
    "ZeroSubtask",
    "PostureSubtask",
    "TimeSubtask",
]


@dataclass(frozen=True)
class PaperPath:
    """The paper's eq. (25): X = 0.7494 + 0.01 sin(pi t/6), Z = 0.124 + 0.05 sin(pi t/6), psi = 0."""

    x0: float = 0.7494
    z0: float = 0.124
    ax: float = 0.01
    az: float = 0.05
    omega: float = np.pi / 6.0

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        w = self.omega
        s, c = np.sin(w * t), np.cos(w * t)
        x = np.array([self.x0 + self.ax * s, self.z0 + self.az * s, 0.0])
        xd = np.array([self.ax * w * c, self.az * w * c, 0.0])
        xdd = np.array([-self.ax * w * w * s, -self.az * w * w * s, 0.0])
        return x, xd, xdd


@dataclass(frozen=True)
class HoldPose:
    """A constant pose x (3,) [m, m, rad]: regulation."""

    x: tuple

    def __post_init__(self) -> None:
        object.__setattr__(self, "x", tuple(check_vec(self.x, 3, "HoldPose.x")))

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return np.array(self.x), np.zeros(3), np.zeros(3)


@dataclass(frozen=True)
class MinJerk:
    """Minimum-jerk move from x_start to x_end over [t0, t0 + duration], then hold."""

    x_start: tuple
    x_end: tuple
    t0: float
    duration: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "x_start", tuple(check_vec(self.x_start, 3, "x_start")))
        object.__setattr__(self, "x_end", tuple(check_vec(self.x_end, 3, "x_end")))
        if not self.duration > 0:
            raise ValueError(f"MinJerk.duration must be > 0, got {self.duration!r}")

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        a, b = np.array(self.x_start), np.array(self.x_end)
        T = self.duration
        r = min(max((t - self.t0) / T, 0.0), 1.0)
        s = 10 * r**3 - 15 * r**4 + 6 * r**5
        inside = 0.0 < (t - self.t0) < T
        sd = (30 * r**2 - 60 * r**3 + 30 * r**4) / T if inside else 0.0
        sdd = (60 * r - 180 * r**2 + 120 * r**3) / T**2 if inside else 0.0
        d = b - a
        return a + s * d, sd * d, sdd * d


@dataclass(frozen=True)
class ZeroSubtask:
    """g = 0: the null-space velocity is damped to zero (no self-motion)."""

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(6), np.zeros(6)


@dataclass(frozen=True)
class PostureSubtask:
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

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = np.asarray(self.gain)
        lim = np.asarray(self.max_rate)
        raw = k * (np.asarray(self.q_target) - q)
        g = np.clip(raw, -lim, lim)
        gd = np.where(np.abs(raw) < lim, -k * qd, 0.0)
        return g, gd


class TimeSubtask:
    """g given as explicit functions of time: ``g(t)`` and ``g_dot(t)``, each (6,)."""

    def __init__(self, g, g_dot) -> None:
        self._g, self._gd = g, g_dot

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self._g(t), float), np.asarray(self._gd(t), float)
