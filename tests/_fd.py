"""Finite-difference helpers shared by the tests (4th-order central stencils)."""

from __future__ import annotations

import numpy as np


def fd4(fun, x: np.ndarray, h: np.ndarray) -> np.ndarray:
    """4th-order central difference d fun / d x_j, stacked on the last axis."""
    cols = []
    for j in range(x.size):
        e = np.zeros_like(x)
        e[j] = h[j]
        cols.append((-fun(x + 2 * e) + 8 * fun(x + e) - 8 * fun(x - e) + fun(x - 2 * e)) / (12 * h[j]))
    return np.stack(cols, axis=-1)


def fd4_scalar(fun, h: float):
    """4th-order central difference of fun(t) at t = 0."""
    return (-fun(2 * h) + 8 * fun(h) - 8 * fun(-h) + fun(-2 * h)) / (12 * h)
