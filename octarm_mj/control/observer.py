"""Generalized-momentum disturbance observer (an addition to the paper's eq. (10)).

Why: eq. (10) cancels the *model's* elastic terms B + E. When the plant's stiffness
differs by dK, the closed loop keeps a spring of -dK that the task-space PD holds only
if Kp exceeds dK/M, and that nothing holds in the null space of eq. (11) (README,
"Robustness"). A model-based controller on real hardware needs some estimate of what
its model gets wrong; this module gives one that needs no acceleration.

With the model eq. (4), M qdd + V qd + G + B + E + D qd = tau + d, and Mdot = V + V^T
(Property 2), the generalized momentum p = M qd obeys

    p_dot = tau + d + V^T qd - G - B - E - D qd.

The observer (De Luca & Mattone's residual)

    r(t) = K_O ( p(t) - p(0) - int_0^t (tau + V^T qd - G - B - E - D qd + r) dt )

obeys r_dot = K_O (d - r): a first-order low-pass estimate of the unmodelled
generalized force d (6,) [N, N m^2] with time constant 1/K_O. The controller then
applies tau = tau_(10) - d_hat, so the closed loop behaves as the nominal model the
paper's Theorems 1-2 assume, for every disturbance slower than 1/K_O: stiffness, mass
and damping mismatch alike.

Contact is a disturbance too. Where the arm presses on an object the observer would
integrate the controller's push without end (the object does not move, so the residual
keeps growing with the squeeze); ``bound`` caps d_hat to a trust region around the
model, |d_hat_j| <= bound (|B_j| + |E_j| + |D_j qd| + |G_j|) + floor_j: the model is
believed to within a factor ``bound`` of its own conservative forces, so the squeeze
can grow by at most that much beyond the nominal controller's.

Discrete form (at the control rate, forward Euler on the integral, with the torque that
was actually applied during the last period when the plant reports it):

    I_k = I_{k-1} + T (tau_{k-1} + h_{k-1} + r_{k-1}),  r_k = K_O (p_k - p_0 - I_k),

which gives r_k = (1 - K_O T) r_{k-1} + K_O T d: stable for K_O T < 2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from octarm_mj.util.validation import refuse_rebinding

__all__ = ["ObserverGains", "MomentumObserver"]

# Floors of the trust region [N] for lengths, [N m^2] for curvatures: the size of a
# disturbance always believed possible even where the model's forces vanish (straight,
# unstretched sections).
_FLOOR = np.array([2.0, 2.0, 2.0, 0.02, 0.02, 0.02])


@dataclass(frozen=True)
class ObserverGains:
    """Settings of the momentum observer.

    Attributes:
        gain: K_O [1/s], the observer's bandwidth: one number, or 6 (one per row of q,
            lengths first; a row with 0 is not observed). All 0 = observer off.
        bound: trust-region factor on the model's conservative and damping forces [-]
            (None = no cap).
    """

    gain: float | tuple = 30.0
    bound: float | None = 0.5

    def __post_init__(self) -> None:
        try:
            g = np.broadcast_to(np.asarray(self.gain, dtype=float), (6,))
        except (TypeError, ValueError):
            raise ValueError(f"ObserverGains.gain must be a number or 6 numbers, got {self.gain!r}") from None
        if not (np.all(np.isfinite(g)) and np.all(g >= 0)):
            raise ValueError(f"ObserverGains.gain must be finite and >= 0 [1/s], got {self.gain!r}")
        if np.ndim(self.gain) > 0:
            object.__setattr__(self, "gain", tuple(float(x) for x in g))
        else:
            object.__setattr__(self, "gain", float(g[0]))
        if self.bound is not None and not (math.isfinite(self.bound) and self.bound >= 0):
            raise ValueError(f"ObserverGains.bound must be >= 0 or None, got {self.bound!r}")

    @property
    def gains6(self) -> np.ndarray:
        """K_O per row (6,) [1/s]."""
        return np.broadcast_to(np.asarray(self.gain, dtype=float), (6,)).copy()

    @property
    def active(self) -> bool:
        """Whether any row is observed."""
        return bool(np.any(self.gains6 > 0))


@njit(cache=True, inline="always")
def _observer_step(dt, first, k, p, h, tau, p0, integral, h_prev, r_prev, r):  # pragma: no cover
    """integral += dt (tau + h_prev + r_prev); r = K (p - p0 - integral); h_prev = h."""
    for i in range(6):
        if first:
            p0[i] = p[i]
        else:
            integral[i] += dt * ((tau[i] + h_prev[i]) + r_prev[i])
    for i in range(6):
        r[i] = k[i] * ((p[i] - p0[i]) - integral[i])
        h_prev[i] = h[i]


@njit(cache=True)
def observer_kernel(op, s, t, p, h, scale):  # pragma: no cover - compiled
    """MomentumObserver.update. op = [K_O (6), max K_O, bound (NaN: none)]; s = [p0 (6),
    started, t, integral (6), h (6), tau applied (6), residual (6), estimate (6),
    n_capped]. Returns 0, or 1 (time went backwards) or 2 (K_O T >= 2), before any change."""
    kmax = op[6]
    if kmax == 0.0:
        return 0
    first = s[6] == 0.0
    dt = 0.0
    if first:
        for i in range(6):
            s[i] = 0.0
    else:
        dt = t - s[7]
        if not dt >= 0:
            return 1
        if kmax * dt >= 2.0:
            return 2
    s[6] = 1.0
    s[7] = t
    r = np.empty(6)
    _observer_step(dt, first, op[0:6], p, h, s[20:26], s[0:6], s[8:14], s[14:20], s[26:32], r)
    b = op[7]
    capped = False
    for i in range(6):
        s[26 + i] = r[i]
        if b == b:
            lim = b * scale[i] + _FLOOR[i]
            d = min(max(r[i], -lim), lim)
            if d != r[i]:
                capped = True
        else:
            d = r[i]
        s[32 + i] = d
    if capped:
        s[38] += 1.0
    return 0


def observer_error(s: np.ndarray, op: np.ndarray, t: float, status: int) -> str:
    """The message of an :func:`observer_kernel` status."""
    if status == 1:
        return f"observer time went backwards: {s[7]} -> {t} s"
    return f"observer gain {op[6]} 1/s is unstable at period {t - s[7]} s (need K_O T < 2)"


class MomentumObserver:
    """Discrete generalized-momentum observer of the unmodelled force d (6,).

    The period T is the time between successive updates (the control period). The state
    lives in one array, ``state`` (see :func:`observer_kernel`).

    Args:
        gains: :class:`ObserverGains`.
    """

    def __init__(self, gains: ObserverGains) -> None:
        if not isinstance(gains, ObserverGains):
            raise ValueError(f"gains must be an ObserverGains, got {type(gains).__name__}")
        self.gains = gains
        k = gains.gains6
        b = gains.bound
        self.params = np.concatenate([k, [float(k.max()), np.nan if b is None else float(b)]])
        self.state = np.zeros(39)
        self.reset()

    def __setattr__(self, name: str, value: Any) -> None:
        refuse_rebinding(self, name, frozenset(("gains", "params", "state")))
        object.__setattr__(self, name, value)

    def reset(self) -> None:
        """Forget the past (the next update starts a new integral)."""
        self.state[:] = 0.0

    @property
    def residual(self) -> np.ndarray:
        """r (6,) [N, N m^2], uncapped."""
        return self.state[26:32].copy()

    @property
    def estimate(self) -> np.ndarray:
        """d_hat (6,) [N, N m^2], capped."""
        return self.state[32:38].copy()

    @property
    def n_capped(self) -> int:
        """Updates at which the trust region capped the estimate."""
        return int(self.state[38])

    def update(self, t: float, p: np.ndarray, h: np.ndarray, scale: np.ndarray) -> np.ndarray:
        """One step at time t [s]: momentum p = M qd (6,), h = V^T qd - G - B - E - D qd
        (6,) and the trust-region scale |G| + |B| + |E| + |D qd| (6,) at the measured state.

        Returns d_hat (6,) [N, N m^2].

        Raises:
            ValueError: time went backwards, or K_O T >= 2 (the discrete observer would be
                unstable).
        """
        c = np.ascontiguousarray
        status = observer_kernel(self.params, self.state, float(t), c(p, float), c(h, float), c(scale, float))
        if status:
            raise ValueError(observer_error(self.state, self.params, t, status))
        return self.estimate

    def applied(self, tau: np.ndarray) -> None:
        """The generalized force actually applied during the coming period (6,)."""
        self.state[20:26] = tau
