"""The posture sub-task: drift toward a posture, g = K_g (q* - q), clipped."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from octarm_mj.control.subtasks.base import NO_STATE, SUB_NP, gain_and_rate
from octarm_mj.control.trajectory import Packed
from octarm_mj.model.dims import PLANAR
from octarm_mj.util.validation import check_vec

__all__ = ["KIND", "PostureSubtask", "posture_kernel"]

KIND = 1  # its kind in the compiled step


@njit(cache=True, inline="always")
def posture_slots(n):  # pragma: no cover - compiled
    """The parameter slots for n joint coordinates: q* (n), K_g (n), clip (n)."""
    return 0, n, 2 * n


@njit(cache=True, inline="always")
def posture_kernel(p, q, qd, out):  # pragma: no cover - compiled
    """g, g_dot into out (2, n) for the parameters p (:func:`posture_slots`) at q, qd (n,)."""
    n = q.shape[0]
    target, gain, max_rate = posture_slots(n)
    for i in range(n):
        k = p[gain + i]
        lim = p[max_rate + i]
        raw = k * (p[target + i] - q[i])
        out[0, i] = min(max(raw, -lim), lim)
        out[1, i] = -k * qd[i] if abs(raw) < lim else 0.0


@dataclass(frozen=True)
class PostureSubtask(Packed):
    """g = K_g (q* - q), each component clipped to +-max_rate: drift toward a posture.

    Used for joint-limit avoidance while tracking (q* = a mid-range posture) and, in the
    grasping mode, to bend the free part of the arm (q* with a larger tip curvature and the
    lengths held). g_dot is the exact time derivative along the motion, -K_g qd where the
    clip is inactive and 0 where it saturates.

    Attributes:
        q_target: (n,) target posture [m, 1/m].
        gain: (n,) or scalar K_g [1/s].
        max_rate: (n,) or scalar clip on |g| [m/s, 1/(m s)].
    """

    q_target: tuple
    gain: tuple
    max_rate: tuple | float = field(default=np.inf)

    def __post_init__(self) -> None:
        n = int(np.size(self.q_target)) if np.ndim(self.q_target) == 1 else PLANAR.n_q
        object.__setattr__(self, "q_target", tuple(check_vec(self.q_target, n, "q_target")))
        g, r = gain_and_rate("PostureSubtask", self.gain, self.max_rate, n)
        object.__setattr__(self, "gain", tuple(g.tolist()))
        object.__setattr__(self, "max_rate", tuple(r.tolist()))
        p = np.zeros(SUB_NP)
        a, b, c = posture_slots(n)
        p[a : a + n], p[b : b + n], p[c : c + n] = self.q_target, g, r
        object.__setattr__(self, "_params", p)

    def compiled_parts(self) -> list[tuple[int, np.ndarray, np.ndarray]]:
        """Its part of the compiled step: (kind, parameters, state)."""
        return [(KIND, self.params, NO_STATE)]

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out = np.empty((2, len(self.q_target)))
        posture_kernel(self.params, np.asarray(q, float), np.asarray(qd, float), out)
        return out[0], out[1]
