"""Null-space sub-task signals g(t) of eq. (9), and their registry for the compiled step.

A sub-task is any callable ``sub(t, q, qd) -> (g, g_dot)``, each (6,), the desired
configuration velocity of eq. (9) [m/s, 1/(m s)] and its total time derivative along
the motion. Desired task-space paths are in :mod:`octarm_mj.control.trajectory`.

Each sub-task with a compiled kernel is one module of this package: its kind, its
parameters' named slots, its kernel and its class (whose ``__call__`` runs the kernel and
whose ``compiled_parts()`` hands its arrays to the controller's compiled step):
:mod:`.posture`, :mod:`.curl`, :mod:`.weighted`, :mod:`.limits`. This module registers them: it imports
each, gives its kind a branch of :func:`subtask_kernel` and lists its class in
:data:`COMPILED`. :mod:`.base` holds what they share and the sub-tasks without a kernel
(zero, explicit functions of time, sums).

May import: :mod:`octarm_mj.model`, :mod:`octarm_mj.util`, :mod:`octarm_mj.control.trajectory`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from octarm_mj.control.subtasks import curl, limits, posture, weighted
from octarm_mj.control.subtasks.base import (
    MAX_PARTS,
    SUB_GIVEN,
    SUB_NP,
    SUB_ZERO,
    SumSubtask,
    TimeSubtask,
    ZeroSubtask,
)
from octarm_mj.control.subtasks.curl import CurlSubtask
from octarm_mj.control.subtasks.limits import LimitSubtask
from octarm_mj.control.subtasks.posture import PostureSubtask
from octarm_mj.control.subtasks.weighted import WeightedSubtask

__all__ = [
    "COMPILED",
    "MAX_PARTS",
    "SUB_GIVEN",
    "SUB_NP",
    "SUB_ZERO",
    "CurlSubtask",
    "LimitSubtask",
    "PostureSubtask",
    "SumSubtask",
    "TimeSubtask",
    "WeightedSubtask",
    "ZeroSubtask",
    "subtask_dims",
    "subtask_kernel",
    "subtask_spec",
]

SUB_POSTURE, SUB_CURL, SUB_WEIGHTED, SUB_LIMIT = posture.KIND, curl.KIND, weighted.KIND, limits.KIND

# the sub-tasks whose compiled_parts() the compiled step takes (exactly these classes: a
# subclass may change what a call does)
COMPILED: tuple[type, ...] = (PostureSubtask, CurlSubtask, WeightedSubtask, LimitSubtask)


@njit(cache=True)
def subtask_kernel(kinds, p0, p1, p2, s0, s1, s2, t, q, qd, out):  # pragma: no cover - compiled
    """The sum of up to MAX_PARTS parts (kinds (MAX_PARTS,), SUB_ZERO = unused; p0-p2
    their parameters (SUB_NP,), s0-s2 their states): g, g_dot into out (2, n) for q, qd (n,)."""
    n = q.shape[0]
    for i in range(n):
        out[0, i] = 0.0
        out[1, i] = 0.0
    part = np.empty((2, n))
    for k in range(kinds.shape[0]):
        kind = kinds[k]
        if kind == SUB_ZERO:
            continue
        st = s0 if k == 0 else (s1 if k == 1 else s2)
        pk = p0 if k == 0 else (p1 if k == 1 else p2)
        if kind == SUB_POSTURE:
            posture.posture_kernel(pk, q, qd, part)
        elif kind == SUB_CURL:
            curl.curl_kernel(pk, st, t, q, qd, part)
        elif kind == SUB_LIMIT:
            limits.limit_kernel(pk, q, qd, part)
        else:  # SUB_WEIGHTED
            weighted.weighted_kernel(pk, st, t, q, qd, part)
        for i in range(n):
            out[0, i] += part[0, i]
            out[1, i] += part[1, i]


def subtask_dims(sub: Any) -> set[tuple[int | None, int]]:
    """The (m, n) each part of a sub-task of this package was built for (m None where
    the part does not use the task dimension); empty for any other callable."""
    tp = type(sub)
    if tp is PostureSubtask:
        return {(None, len(sub.q_target))}
    if tp is CurlSubtask:
        return {(sub.m, len(sub.drive))}
    if tp is WeightedSubtask:
        return {(sub.m, len(sub.winv))}
    if tp is LimitSubtask:
        return {(None, len(sub.lower))}
    if tp is SumSubtask:
        return set().union(*(subtask_dims(p) for p in sub.parts))
    return set()


def subtask_spec(sub: Any) -> list[tuple[int, np.ndarray, np.ndarray]] | None:
    """The parts of a sub-task of this package as (kind, parameters (SUB_NP,), live
    state), a :class:`SumSubtask` flattened in order; None if any part is another
    callable (evaluated in Python) or there are more than MAX_PARTS."""
    tp = type(sub)
    if tp is ZeroSubtask:
        return []
    if tp in COMPILED:
        return sub.compiled_parts()
    if tp is SumSubtask:
        parts: list[tuple[int, np.ndarray, np.ndarray]] = []
        for k, p in enumerate(sub.parts):
            if k > 0 and type(p) is SumSubtask:
                return None  # a + (b + c) is not (a + b) + c to the last bit
            more = subtask_spec(p)
            if more is None:
                return None
            parts += more
        return parts if len(parts) <= MAX_PARTS else None
    return None
