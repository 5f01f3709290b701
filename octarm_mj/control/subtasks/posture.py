"""The posture sub-task: drift toward a posture, g = K_g (q* - q), clipped."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from octarm_mj.control.subtasks.base import NO_STATE, SUB_NP
from octarm_mj.control.trajectory import Packed
from octarm_mj.util.validation import check_vec

__all__ = ["KIND", "PostureSubtask", "posture_kernel"]

KIND = 1  # its kind in the compiled step
TARGET, GAIN, MAX_RATE = 0, 6, 12  # parameter slots: q* (6), K_g (6), clip (6)


@njit(cache=True, inline="always")
def posture_kernel(p, q, qd, out):  # pragma: no cover - compiled
    """g, g_dot into out (2, 6) for the parameters p (slots ``TARGET``, ``GAIN``,
    ``MAX_RATE``) at q, qd (6,)."""
    for i in range(6):
        k = p[GAIN + i]
        lim = p[MAX_RATE + i]
        raw = k * (p[TARGET + i] - q[i])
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
        p[TARGET : TARGET + 6], p[GAIN : GAIN + 6], p[MAX_RATE : MAX_RATE + 6] = self.q_target, g, r
        object.__setattr__(self, "_params", p)

    def compiled_parts(self) -> list[tuple[int, np.ndarray, np.ndarray]]:
        """Its part of the compiled step: (kind, parameters, state)."""
        return [(KIND, self.params, NO_STATE)]

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out = np.empty((2, 6))
        posture_kernel(self.params, np.asarray(q, float), np.asarray(qd, float), out)
        return out[0], out[1]
