"""Desired task-space trajectories x_d(t).

A trajectory is any callable ``traj(t) -> (x_d, xd_d, xdd_d)``, each (3,) [m, m, rad]
and their first two time derivatives. Null-space sub-tasks g(t) are in
:mod:`octarm_mj.subtasks`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .validation import check_vec

__all__ = ["PaperPath", "HoldPose", "MinJerk", "ConfigPath"]


def _min_jerk(a: np.ndarray, b: np.ndarray, t: float, t0: float, T: float):
    """Minimum-jerk move a -> b over [t0, t0 + T]: value, rate and acceleration."""
    r = min(max((t - t0) / T, 0.0), 1.0)
    inside = 0.0 < (t - t0) < T
    s = 10 * r**3 - 15 * r**4 + 6 * r**5
    sd = (30 * r**2 - 60 * r**3 + 30 * r**4) / T if inside else 0.0
    sdd = (60 * r - 180 * r**2 + 120 * r**3) / T**2 if inside else 0.0
    d = b - a
    return a + s * d, sd * d, sdd * d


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
        return _min_jerk(np.array(self.x_start), np.array(self.x_end), t, self.t0, self.duration)


@dataclass(frozen=True)
class ConfigPath:
    """A minimum-jerk path in configuration space and the task-space image of point u.

    q*(t) goes from q_a to q_b over [t0, t0 + duration]; as a trajectory it returns
    x_d = pose(q*, u), xdot_d = J q*_dot, xddot_d = J q*_ddot + Jdot q*_dot, so that a
    task-space controller and a configuration sub-task (:class:`WeightedSubtask`) agree.
    """

    q_a: tuple
    q_b: tuple
    t0: float
    duration: float
    u: float = 3.0

    def __post_init__(self) -> None:
        from .validation import check_q, check_u

        object.__setattr__(self, "q_a", tuple(check_q(self.q_a, "q_a")))
        object.__setattr__(self, "q_b", tuple(check_q(self.q_b, "q_b")))
        check_u(self.u)
        if not self.duration > 0:
            raise ValueError(f"ConfigPath.duration must be > 0, got {self.duration!r}")

    def config(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q*(t), q*_dot, q*_ddot (each (6,))."""
        return _min_jerk(np.asarray(self.q_a), np.asarray(self.q_b), t, self.t0, self.duration)

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        from .kinematics import pose_jacobian

        qs, qsd, qsdd = self.config(t)
        x, _, J, Jd = pose_jacobian(qs, qsd, self.u)
        return x, J @ qsd, J @ qsdd + Jd @ qsd
