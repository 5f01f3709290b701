"""Integral action on the task-space error of eq. (10) (not in the paper; README,
"Deviations"). Used through :meth:`TaskSpaceController.set_integral`."""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["TaskIntegral"]


class TaskIntegral:
    """z = integral of e dt, applied as the set-point shift K_p^-1 K_I z.

    The law's acceleration command then gains K_I z, which removes the steady error a
    constant external load leaves (the grasp's hold); eq. (10) itself is unchanged. z
    starts at zero and is clipped so that the shift stays within ``limit``.

    Args:
        ki: K_I (3,) or scalar [1/s^3]; with the law's K_p, K_v the linearized loop per
            axis is s^3 + K_v s^2 + K_p s + K_I, stable for K_I < K_v K_p (refused
            otherwise). 0 on every axis: inactive.
        limit: largest set-point shift (3,) or scalar [m, m, rad] (anti-windup).
        kp, kv: (3,) the law's gains [1/s^2, 1/s].
        measured: integrate the error of a *measured* pose of the task point instead of
            the model's: each step the loop gives :meth:`measure` the offset
            x_model - x_measured (3,) [m, m, rad], and the integral adds its change since
            the first measurement to the law's error. It then holds the measured point
            where it was (relative to the trajectory) when the integral began, which also
            removes the model's own error under load: the MuJoCo arm deforms within a
            section under contact forces, which the constant-curvature pose cannot see.
    """

    def __init__(
        self, ki: Any, limit: Any, kp: np.ndarray, kv: np.ndarray, *, measured: bool = False
    ) -> None:
        k = np.broadcast_to(np.asarray(ki, float), (3,)).copy()
        lim = np.broadcast_to(np.asarray(limit, float), (3,)).copy()
        if not (np.all(np.isfinite(k)) and np.all(k >= 0)):
            raise ValueError(f"ki must be finite and >= 0, got {ki!r}")
        if not (np.all(np.isfinite(lim)) and np.all(lim > 0)):
            raise ValueError(f"limit must be finite and > 0, got {limit!r}")
        if np.any(k >= kv * kp):
            raise ValueError(f"ki {k.tolist()} must be below kv kp {(kv * kp).tolist()} (stability)")
        self.active = bool(np.any(k > 0))
        self._gain = k / kp  # K_p^-1 K_I
        self.z = np.zeros(3)
        self._z_max = np.where(k > 0, lim / np.where(k > 0, self._gain, 1.0), 0.0)
        self._t: float | None = None
        self.measured = bool(measured)
        self.offset: np.ndarray | None = None  # x_model - x_measured, latest (3,)
        self.offset0: np.ndarray | None = None  # ... at the first measurement (3,)

    @property
    def shift(self) -> np.ndarray:
        """The set-point shift K_p^-1 K_I z (3,) [m, m, rad]."""
        return self._gain * self.z

    def measure(self, offset: np.ndarray) -> None:
        """The measured pose's offset x_model - x_measured (3,) [m, m, rad] (``measured``)."""
        o = np.array(offset, float)
        if o.shape != (3,) or not np.all(np.isfinite(o)):
            raise ValueError(f"offset must be 3 finite numbers, got {offset!r}")
        if self.offset0 is None:
            self.offset0 = o.copy()
        self.offset = o

    def update(self, t: float, e: np.ndarray) -> None:
        """Integrate the error e (3,) of the call at time t [s] (the step since the last);
        with ``measured``, e plus the offset's change since the first :meth:`measure`."""
        if self.offset is not None and self.offset0 is not None:
            e = e + (self.offset - self.offset0)
        if self._t is not None and t > self._t:
            self.z = np.clip(self.z + (t - self._t) * e, -self._z_max, self._z_max)
        self._t = float(t)
