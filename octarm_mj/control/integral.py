"""Integral action on the task-space error of eq. (10) (not in the paper; README,
"Deviations"). Used through :meth:`TaskSpaceController.set_integral`."""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

from octarm_mj.util.validation import refuse_rebinding

__all__ = ["TaskIntegral"]


@njit(cache=True, inline="always")
def integral_slots(m):  # pragma: no cover - compiled
    """Where each quantity sits in a TaskIntegral's state for an m-coordinate task pose,
    after z (m) at 0: (t of the last update, offset, offset0, has offset, motors clipped,
    size). The motors' flag is the state's last entry (the plant writes it there)."""
    return m, m + 1, 2 * m + 1, 3 * m + 1, 3 * m + 2, 3 * m + 3


@njit(cache=True)
def integral_measure_kernel(s, o):  # pragma: no cover - compiled
    """TaskIntegral.measure on its state s: the offset o (m,); the first also sets offset0."""
    m = o.shape[0]
    _, so, so0, sh, _, _ = integral_slots(m)
    if s[sh] == 0.0:
        for i in range(m):
            s[so0 + i] = o[i]
        s[sh] = 1.0
    for i in range(m):
        s[so + i] = o[i]


@njit(cache=True)
def integral_update_kernel(p, s, t, e):  # pragma: no cover - compiled
    """TaskIntegral.update: p = [K_p^-1 K_I (m), z_max (m), anti-windup]; s = [z (m), t of
    the last update (NaN: none), offset (m), offset0 (m), has offset, motors clipped];
    e (m,) the call's error. With anti-windup, while the motors were clipped no
    component of z grows in magnitude (it may shrink)."""
    m = e.shape[0]
    st, so, so0, sh, sc, _ = integral_slots(m)
    ee = np.empty(m)
    for i in range(m):
        ee[i] = e[i] + (s[so + i] - s[so0 + i]) if s[sh] != 0.0 else e[i]
    if p[2 * m] != 0.0 and s[sc] != 0.0:
        for i in range(m):
            if ee[i] * s[i] > 0.0:
                ee[i] = 0.0
    if s[st] == s[st] and t > s[st]:
        dt = t - s[st]
        for i in range(m):
            s[i] = min(max(s[i] + dt * ee[i], -p[m + i]), p[m + i])
    s[st] = t


class TaskIntegral:
    """z = integral of e dt, applied as the set-point shift K_p^-1 K_I z.

    The law's acceleration command then gains K_I z, which removes the steady error a
    constant external load leaves (the grasp's hold); eq. (10) itself is unchanged. z
    starts at zero and is clipped so that the shift stays within ``limit``.

    Args:
        ki: K_I (m,) or scalar [1/s^3], m the task dimension (3 for the planar arm);
            with the law's K_p, K_v the linearized loop per axis is
            s^3 + K_v s^2 + K_p s + K_I, stable for K_I < K_v K_p (refused
            otherwise). 0 on every axis: inactive.
        limit: largest set-point shift (m,) or scalar [m, m, rad] (a bound on windup).
        kp, kv: (m,) the law's gains [1/s^2, 1/s].
        measured: integrate the error of a *measured* pose of the task point instead of
            the model's: each step the loop gives :meth:`measure` the offset
            x_model - x_measured (m,) [m, m, rad], and the integral adds its change since
            the first measurement to the law's error. It then holds the measured point
            where it was (relative to the trajectory) when the integral began, which also
            removes the model's own error under load: the MuJoCo arm deforms within a
            section under contact forces, which the constant-curvature pose cannot see.
        anti_windup: conditional integration: on a step after which the plant reported
            a motor clipped at its limit (:meth:`motors_clipped`), no component of z
            grows in magnitude; it integrates as usual otherwise and may always
            shrink. The actuators cannot give more while clipped, so a growing z would
            only be released as overshoot once they leave the limit.
    """

    def __init__(
        self,
        ki: Any,
        limit: Any,
        kp: np.ndarray,
        kv: np.ndarray,
        *,
        measured: bool = False,
        anti_windup: bool = False,
    ) -> None:
        m = np.asarray(kp).shape[0]
        k = np.broadcast_to(np.asarray(ki, float), (m,)).copy()
        lim = np.broadcast_to(np.asarray(limit, float), (m,)).copy()
        if not (np.all(np.isfinite(k)) and np.all(k >= 0)):
            raise ValueError(f"ki must be finite and >= 0, got {ki!r}")
        if not (np.all(np.isfinite(lim)) and np.all(lim > 0)):
            raise ValueError(f"limit must be finite and > 0, got {limit!r}")
        if np.any(k >= kv * kp):
            raise ValueError(f"ki {k.tolist()} must be below kv kp {(kv * kp).tolist()} (stability)")
        self.active = bool(np.any(k > 0))
        gain = k / kp  # K_p^-1 K_I
        z_max = np.where(k > 0, lim / np.where(k > 0, gain, 1.0), 0.0)
        self.params = np.concatenate([gain, z_max, [1.0 if anti_windup else 0.0]])
        self.m = m
        # (t, offset, offset0, has offset, motors clipped, size) after z (m)
        self._slots = integral_slots(m)
        self.state = np.zeros(self._slots[5])
        self.state[self._slots[0]] = np.nan
        self.measured = bool(measured)

    def __setattr__(self, name: str, value: Any) -> None:
        refuse_rebinding(self, name, frozenset(("params", "state", "m")))
        object.__setattr__(self, name, value)

    @property
    def z(self) -> np.ndarray:
        """The integral of the error (m,) [m s, m s, rad s] (a view of ``state``)."""
        return self.state[0 : self.m]

    @property
    def offset(self) -> np.ndarray | None:
        """x_model - x_measured (m,) at the latest :meth:`measure`, or None."""
        _, so, _, sh, _, _ = self._slots
        return self.state[so : so + self.m].copy() if self.state[sh] else None

    @property
    def offset0(self) -> np.ndarray | None:
        """... at the first :meth:`measure`, or None."""
        _, _, so0, sh, _, _ = self._slots
        return self.state[so0 : so0 + self.m].copy() if self.state[sh] else None

    @property
    def shift(self) -> np.ndarray:
        """The set-point shift K_p^-1 K_I z (m,) [m, m, rad]."""
        return self.params[0 : self.m] * self.state[0 : self.m]

    @property
    def anti_windup(self) -> bool:
        """Whether z is kept from growing while the motors are clipped (``params``' flag)."""
        return bool(self.params[2 * self.m])

    @property
    def clipped(self) -> bool:
        """Whether the plant reported a motor clipped after the latest command."""
        return bool(self.state[self._slots[4]])

    def motors_clipped(self, clipped: bool) -> None:
        """The plant's report on the command just given: was a motor clipped at its limit
        (``anti_windup`` reads it at the next :meth:`update`)."""
        self.state[self._slots[4]] = 1.0 if clipped else 0.0

    def measure(self, offset: np.ndarray) -> None:
        """The measured pose's offset x_model - x_measured (m,) [m, m, rad] (``measured``)."""
        m = self.m
        o = np.array(offset, float)
        if o.shape != (m,) or not np.all(np.isfinite(o)):
            raise ValueError(f"offset must be {m} finite numbers, got {offset!r}")
        integral_measure_kernel(self.state, o)

    def update(self, t: float, e: np.ndarray) -> None:
        """Integrate the error e (m,) of the call at time t [s] (the step since the last);
        with ``measured``, e plus the offset's change since the first :meth:`measure`."""
        integral_update_kernel(self.params, self.state, float(t), np.ascontiguousarray(e, float))
