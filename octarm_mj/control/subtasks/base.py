"""What every sub-task shares: the compiled step's layout of a part, and the sub-tasks
that have no kernel of their own (zero, explicit functions of time, sums)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from octarm_mj.model.dims import MAX_N_Q, ArmDims

__all__ = [
    "MAX_PARTS",
    "NO_STATE",
    "SUB_GIVEN",
    "SUB_NP",
    "SUB_ZERO",
    "SumSubtask",
    "TimeSubtask",
    "ZeroSubtask",
    "default_weights",
    "gain_and_rate",
]

SUB_ZERO = 0  # an unused part of the compiled step's sum
SUB_GIVEN = -1  # g given by the controller's caller (a sub-task evaluated in Python)
SUB_NP = 8 * MAX_N_Q + 16  # length of a part's parameter array (each kind names its slots)
MAX_PARTS = 3  # parts of a sum the compiled step evaluates
NO_STATE = np.zeros(2)  # the state of a part that keeps none


def gain_and_rate(owner: str, gain: object, max_rate: object, n: int) -> tuple[np.ndarray, np.ndarray]:
    """A clipped proportional sub-task's gain K_g [1/s] and clip [m/s, 1/(m s)], each a
    number or n numbers, as (n,) arrays; ValueError naming ``owner`` unless every gain is
    finite and >= 0 and every clip > 0."""
    try:
        g = np.broadcast_to(np.asarray(gain, float), (n,))
        r = np.broadcast_to(np.asarray(max_rate, float), (n,))
    except ValueError:
        raise ValueError(f"{owner}.gain and max_rate must be numbers or {n} numbers") from None
    if np.any(~np.isfinite(g)) or np.any(g < 0):
        raise ValueError(f"{owner}.gain must be finite and >= 0, got {gain!r}")
    if np.any(np.isnan(r)) or np.any(r <= 0):
        raise ValueError(f"{owner}.max_rate must be > 0, got {max_rate!r}")
    return g, r


@dataclass(frozen=True)
class ZeroSubtask:
    """g = 0: the null-space velocity is damped to zero (no self-motion)."""

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.zeros(len(qd)), np.zeros(len(qd))


class TimeSubtask:
    """g given as explicit functions of time: ``g(t)`` and ``g_dot(t)``, each (6,)."""

    def __init__(self, g, g_dot) -> None:
        self._g, self._gd = g, g_dot

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return np.asarray(self._g(t), float), np.asarray(self._gd(t), float)


class SumSubtask:
    """The sum of sub-tasks: g = sum g_i, g_dot = sum g_dot_i (e.g. a curl plus the
    weighted resolution of a moving task point, a ``WeightedSubtask`` with gain 0)."""

    def __init__(self, *parts) -> None:
        if not parts:
            raise ValueError("SumSubtask needs at least one sub-task")
        self._parts = tuple(parts)

    @property
    def parts(self) -> tuple:
        """The summed sub-tasks, in order (fixed once built)."""
        return self._parts

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        g, gd = np.zeros(len(qd)), np.zeros(len(qd))
        for p in self.parts:
            a, b = p(t, q, qd)
            g += a
            gd += b
        return g, gd


def default_weights(dims: ArmDims) -> np.ndarray:
    """The metric W of the curl and the weighted sub-task by default: 100 on the lengths,
    1 on the curvatures (a 1 cm length change costs as much as a 0.1 1/m curvature change)."""
    w = np.ones(dims.n_q)
    w[dims.axial_index] = 100.0
    return w
