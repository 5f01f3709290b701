"""The MuJoCo loop's per-step input and output as compiled kernels.

:class:`PlantIO` does, for one control step, what :func:`~octarm_mj.plant.mujoco.hardware.estimate`,
:func:`~octarm_mj.plant.common.awgn`, :func:`~octarm_mj.plant.mujoco.hardware.ctrl_from_tau` (with the
motors' clip) and :func:`~octarm_mj.plant.mujoco.hardware.tau_from_ctrl` do, through the same
kernels (:mod:`octarm_mj.plant.mujoco.hardware`'s and :func:`~octarm_mj.plant.common.awgn_kernel`).
The arguments are checked once, at construction; per step there is one compiled call each
way and no allocation.

Sensor noise is drawn in blocks from the same generator: a block of k x 2n standard
normals is the same sequence as k pairs of n-vectors drawn one call at a time (n the
arm's joint coordinates).
"""

from __future__ import annotations

import math

import mujoco
import numpy as np
from numba import njit

from octarm_mj.plant.common import awgn_kernel
from octarm_mj.plant.mujoco.hardware import (
    applied_kernel,
    arm_index,
    ctrl_kernel,
    estimate_kernel,
    estimator_indices,
)
from octarm_mj.util.validation import all_finite

__all__ = ["PlantIO"]

_BLOCK = 1024  # control steps of noise drawn at once


@njit(cache=True)
def _sense(qpos, qvel, hq, sq, hd, sd, L0, noise, ratio, z, q, qd, qm, qdm):  # pragma: no cover
    """The estimate (:func:`~octarm_mj.plant.mujoco.hardware.estimate_kernel`) and, with
    ``noise``, the measured state."""
    estimate_kernel(qpos, qvel, hq, sq, hd, sd, L0, q, qd)
    n = q.shape[0]
    if noise:
        awgn_kernel(q, 2, ratio, z[:n], qm)
        awgn_kernel(qd, 2, ratio, z[n:], qdm)
    else:
        for i in range(n):  # element by element: no broadcasting (and its error path) to compile
            qm[i] = q[i]
            qdm[i] = qd[i]


@njit(cache=True)
def _actuate(q, tau, lo, hi, c):  # pragma: no cover - compiled
    """Motor controls of tau at q (:func:`~octarm_mj.plant.mujoco.hardware.ctrl_kernel`),
    clipped to [lo, hi]; returns whether any was clipped."""
    ctrl_kernel(q, tau, c)
    clipped = False
    for i in range(c.shape[0]):
        if c[i] < lo[i] or c[i] > hi[i]:
            clipped = True
        c[i] = min(max(c[i], lo[i]), hi[i])
    return clipped


class PlantIO:
    """Estimator, sensor noise and actuator map of one MuJoCo run.

    Args:
        model: a compiled octarm model.
        snr_db: sensor SNR [dB] or None (no noise). seed: the noise generator's seed.

    After :meth:`sense`: ``q``, ``qd`` (the estimate, noise-free, (n,) each [m, 1/m] and
    rates) and ``qm``, ``qdm`` (what the controller sees). Buffers are reused: copy them
    to keep them.
    """

    def __init__(self, model: mujoco.MjModel, *, snr_db: float | None, seed: int) -> None:
        ix = arm_index(model)
        self.dims = ix.dims
        n = ix.dims.n_q
        *idx, self._L0 = estimator_indices(model)
        self._idx = tuple(idx)
        self.act = ix.act
        self.lo = np.ascontiguousarray(model.actuator_ctrlrange[ix.act, 0], dtype=float)
        self.hi = np.ascontiguousarray(model.actuator_ctrlrange[ix.act, 1], dtype=float)
        self.noise = snr_db is not None and snr_db != math.inf
        self._ratio = 10.0 ** (-snr_db / 10.0) if self.noise and snr_db is not None else 0.0
        self._rng = np.random.default_rng(seed)
        self._z = np.zeros((0, 2 * n))
        self._z_none = np.zeros((1, 2 * n))
        self._k = 0
        self.q, self.qd, self.qm, self.qdm = (np.zeros(n) for _ in range(4))
        self.ctrl = np.zeros(n)
        self.clipped = False  # whether the latest actuate clipped a motor
        self.tau_applied = np.zeros(n)

    def sense(self, data: mujoco.MjData) -> None:
        """Estimate (and, with noise, measure) the state of ``data``."""
        z = self._z
        if self.noise:
            if self._k >= len(z):
                self._z = z = self._rng.standard_normal((_BLOCK, 2 * self.dims.n_q))
                self._k = 0
            row = z[self._k]
            self._k += 1
        else:
            row = self.q  # unused
        hq, sq, hd, sd = self._idx
        _sense(
            data.qpos,
            data.qvel,
            hq,
            sq,
            hd,
            sd,
            self._L0,
            self.noise,
            self._ratio,
            row,
            self.q,
            self.qd,
            self.qm,
            self.qdm,
        )

    def noise_rows(self) -> tuple[np.ndarray, int, int]:
        """For a compiled stretch of steps: the noise block (k, 2 n), the index of the next
        row and how many rows are left (drawing the next block first if none is). The
        caller advances ``consume`` by the rows it used."""
        if self.noise and self._k >= len(self._z):
            self._z = self._rng.standard_normal((_BLOCK, 2 * self.dims.n_q))
            self._k = 0
        if not self.noise:
            return self._z_none, 0, 1 << 30
        return self._z, self._k, len(self._z) - self._k

    def consume(self, rows: int) -> None:
        """Mark ``rows`` noise rows of :meth:`noise_rows` as used."""
        if self.noise:
            self._k += rows

    def actuate(self, tau: np.ndarray) -> np.ndarray:
        """Clipped motor controls (n,) [N, N m] of tau (n,) at the measured q (a reused
        buffer).

        Raises:
            ValueError: tau not finite (as :func:`~octarm_mj.plant.mujoco.hardware.ctrl_from_tau`).
        """
        if not all_finite(tau):
            raise ValueError(f"tau must be finite, got {np.asarray(tau).tolist()}")
        self.clipped = bool(_actuate(self.qm, tau, self.lo, self.hi, self.ctrl))
        return self.ctrl

    def applied(self, ctrl: np.ndarray) -> np.ndarray:
        """The generalized force (n,) that ``ctrl`` applies at the measured q (reused)."""
        applied_kernel(self.qm, ctrl, self.tau_applied)
        return self.tau_applied
