"""The limit sub-task: joint-limit avoidance in the null space (the paper names it as a use
of g(t) in eq. (9)): inside a band below each limit, g pushes the coordinate back."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numba import njit

from octarm_mj.control.subtasks.base import NO_STATE, SUB_NP, gain_and_rate
from octarm_mj.control.trajectory import Packed
from octarm_mj.model.params import ArmParams
from octarm_mj.util.validation import check_vec

__all__ = ["KIND", "LimitSubtask", "limit_kernel"]

KIND = 4  # its kind in the compiled step


@njit(cache=True, inline="always")
def limit_slots(n):  # pragma: no cover - compiled
    """The parameter slots for n joint coordinates: lower and upper activation
    thresholds (n each), K_g (n), clip (n)."""
    return 0, n, 2 * n, 3 * n


@njit(cache=True, inline="always")
def limit_kernel(p, q, qd, out):  # pragma: no cover - compiled
    """g, g_dot into out (2, n) for the parameters p (:func:`limit_slots`) at q, qd (n,)."""
    n = q.shape[0]
    lo, hi, gain, max_rate = limit_slots(n)
    for i in range(n):
        k = p[gain + i]
        lim = p[max_rate + i]
        if q[i] > p[hi + i]:
            raw = k * (p[hi + i] - q[i])
        elif q[i] < p[lo + i]:
            raw = k * (p[lo + i] - q[i])
        else:
            out[0, i] = 0.0
            out[1, i] = 0.0
            continue
        out[0, i] = min(max(raw, -lim), lim)
        out[1, i] = -k * qd[i] if abs(raw) < lim else 0.0


@dataclass(frozen=True)
class LimitSubtask(Packed):
    """Joint-limit avoidance: g_i = K_g (a_i - q_i) where q_i is beyond its activation
    threshold a_i (``upper`` below the upper limit, ``lower`` above the lower one), 0
    between them; each component clipped to +-max_rate. g_dot is the exact time
    derivative along the motion (-K_g qd_i where active and unclipped, else 0).

    Summed with another sub-task (:class:`~octarm_mj.control.subtasks.base.SumSubtask`)
    it adds a one-sided spring at each limit to the null-space motion of eq. (9): the task
    is untouched where J's null space can give the coordinate back, and a coordinate the
    task itself drives to its limit is not held (the task comes first).

    Attributes:
        lower, upper: (n,) activation thresholds [m, 1/m], lower < upper.
        gain: (n,) or scalar K_g [1/s].
        max_rate: (n,) or scalar clip on |g| [m/s, 1/(m s)].
    """

    lower: tuple
    upper: tuple
    gain: tuple | float = 10.0
    max_rate: tuple | float = field(default=np.inf)

    @classmethod
    def of(cls, params: ArmParams, *, band: float = 0.1, **kw: object) -> LimitSubtask:
        """The arm's limits (``ArmParams.q_lower`` / ``q_upper``) with each activation
        threshold ``band`` x its coordinate's range inside its limit (0 < band < 0.5)."""
        if not (isinstance(band, (int, float)) and 0.0 < band < 0.5):
            raise ValueError(f"LimitSubtask band must be in (0, 0.5), got {band!r}")
        lo, hi = np.asarray(params.q_lower(), float), np.asarray(params.q_upper(), float)
        w = band * (hi - lo)
        return cls(tuple(lo + w), tuple(hi - w), **kw)  # type: ignore[arg-type]

    def __post_init__(self) -> None:
        n = int(np.size(self.lower))
        lo = check_vec(self.lower, n, "lower")
        hi = check_vec(self.upper, n, "upper")
        if np.any(lo >= hi):
            raise ValueError(
                f"LimitSubtask needs lower < upper in every coordinate, got {self.lower!r}, {self.upper!r}"
            )
        g, r = gain_and_rate("LimitSubtask", self.gain, self.max_rate, n)
        object.__setattr__(self, "lower", tuple(lo.tolist()))
        object.__setattr__(self, "upper", tuple(hi.tolist()))
        object.__setattr__(self, "gain", tuple(g.tolist()))
        object.__setattr__(self, "max_rate", tuple(r.tolist()))
        p = np.zeros(SUB_NP)
        a, b, c, d = limit_slots(n)
        p[a : a + n], p[b : b + n], p[c : c + n], p[d : d + n] = lo, hi, g, r
        object.__setattr__(self, "_params", p)

    def compiled_parts(self) -> list[tuple[int, np.ndarray, np.ndarray]]:
        """Its part of the compiled step: (kind, parameters, state)."""
        return [(KIND, self.params, NO_STATE)]

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        out = np.empty((2, len(self.lower)))
        limit_kernel(self.params, np.asarray(q, float), np.asarray(qd, float), out)
        return out[0], out[1]
