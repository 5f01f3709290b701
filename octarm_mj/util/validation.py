"""Input checks that turn bad input into one clear ``ValueError`` naming the value."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

__all__ = [
    "all_finite",
    "bad_state",
    "check_q",
    "check_qd",
    "check_u",
    "check_vec",
    "read_only",
    "refuse_rebinding",
]


def check_vec(x: Any, n: int, name: str) -> np.ndarray:
    """Return ``x`` as a finite float array of shape (n,), or raise ValueError."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be {n} numbers, got {x!r}") from None
    if a.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a.tolist()}")
    return np.ascontiguousarray(a)


def check_q(q: Any, name: str = "q", *, n: int = 6, nsec: int = 3) -> np.ndarray:
    """Configuration, lengths first ([s1, s2, s3, k1, k2, k3] for the planar arm): finite,
    shape (n,), the nsec lengths > 0."""
    a = check_vec(q, n, name)
    if np.any(a[:nsec] <= 0):
        i = int(np.argmax(a[:nsec] <= 0))
        raise ValueError(f"{name}: section length s{i + 1}={a[i]} must be > 0 [m]")
    return a


def check_qd(qd: Any, name: str = "qd") -> np.ndarray:
    return check_vec(qd, 6, name)


def check_u(u: Any) -> tuple[np.ndarray, bool]:
    """Material coordinate(s) in [0, 3]; returns (array (n,), was_scalar)."""
    try:
        a = np.asarray(u, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"u must be a number in [0, 3], got {u!r}") from None
    scalar = a.ndim == 0
    a = np.atleast_1d(a)
    if a.ndim != 1:
        raise ValueError(f"u must be a scalar or a 1-D array, got shape {a.shape}")
    bad = ~np.isfinite(a) | (a < 0.0) | (a > 3.0)
    if np.any(bad):
        raise ValueError(f"u={float(a[bad][0])} is outside [0, 3]")
    return np.ascontiguousarray(a), scalar


@njit(cache=True)
def bad_state(q, qd, nsec):  # pragma: no cover - compiled
    """0: fine; 1: a non-finite entry of q or qd (n,); 2: one of the ``nsec`` section
    lengths (q's first entries) <= 0."""
    for i in range(q.shape[0]):
        if not (math.isfinite(q[i]) and math.isfinite(qd[i])):
            return 1
    for i in range(nsec):
        if q[i] <= 0:
            return 2
    return 0


@njit(cache=True)
def all_finite(a):  # pragma: no cover - compiled
    """Every entry of a finite."""
    for i in range(a.shape[0]):
        if not math.isfinite(a[i]):
            return False
    return True


def refuse_rebinding(obj: Any, name: str, fixed: frozenset[str]) -> None:
    """Raise AttributeError if ``name`` (one of ``fixed``) is already set on ``obj``: an
    array or part the controller's compiled step binds (:mod:`octarm_mj.control.fused`), which an
    assignment would silently detach from it. Writing into such an array in place is fine."""
    if name in fixed and name in obj.__dict__:
        kind = type(obj).__name__
        raise AttributeError(
            f"{kind}.{name} is fixed once built (the compiled control step binds it); "
            f"write into it in place or build a new {kind}"
        )


def read_only(a: Any, n: int, name: str) -> np.ndarray:
    """A finite (n,) float copy of ``a`` that refuses in-place writes (a parameter that
    only reaches a compiled kernel when it is assigned as a whole)."""
    v = check_vec(a, n, name).copy()
    v.setflags(write=False)
    return v
