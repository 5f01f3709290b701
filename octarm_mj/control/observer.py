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

from octarm_mj.model.dims import PLANAR, ArmDims
from octarm_mj.util.validation import refuse_rebinding

__all__ = ["ObserverGains", "MomentumObserver", "observer_slots"]

# Floors of the trust region [N] for lengths, [N m^2] for curvatures: the size of a
# disturbance always believed possible even where the model's forces vanish (straight,
# unstretched sections).
AXIAL_FLOOR, BENDING_FLOOR = 2.0, 0.02


@dataclass(frozen=True)
class ObserverGains:
    """Settings of the momentum observer.

    Attributes:
        gain: K_O [1/s], the observer's bandwidth: one number, or one per row of q (6 for
            the planar arm, lengths first; a row with 0 is not observed). All 0 = observer
            off.
        bound: trust-region factor on the model's conservative and damping forces [-]
            (None = no cap).
    """

    gain: float | tuple = 30.0
    bound: float | None = 0.5

    def __post_init__(self) -> None:
        g = np.asarray(self.gain, dtype=float) if _numeric(self.gain) else None
        if g is None or g.ndim > 1 or g.size == 0:
            raise ValueError(
                f"ObserverGains.gain must be a number or one number per row of q, got {self.gain!r}"
            )
        if not (np.all(np.isfinite(g)) and np.all(g >= 0)):
            raise ValueError(f"ObserverGains.gain must be finite and >= 0 [1/s], got {self.gain!r}")
        if np.ndim(self.gain) > 0:
            object.__setattr__(self, "gain", tuple(float(x) for x in g))
        else:
            object.__setattr__(self, "gain", float(g))
        if self.bound is not None and not (math.isfinite(self.bound) and self.bound >= 0):
            raise ValueError(f"ObserverGains.bound must be >= 0 or None, got {self.bound!r}")

    def per_row(self, n: int) -> np.ndarray:
        """K_O per row of q (n,) [1/s]; a ValueError if ``gain`` has another length."""
        g = np.asarray(self.gain, dtype=float)
        if g.ndim == 1 and g.shape != (n,):
            raise ValueError(
                f"ObserverGains.gain has {g.shape[0]} entries; the arm has {n} joint coordinates"
            )
        return np.broadcast_to(g, (n,)).copy()

    @property
    def active(self) -> bool:
        """Whether any row is observed."""
        return bool(np.any(np.asarray(self.gain, dtype=float) > 0))


def _numeric(v: Any) -> bool:
    try:
        np.asarray(v, dtype=float)
    except (TypeError, ValueError):
        return False
    return not isinstance(v, (str, bytes))


@njit(cache=True)
def observer_slots(n):  # pragma: no cover - compiled
    """Where each quantity sits in the state of :func:`observer_kernel` for n joint
    coordinates: (p0, started, t, integral, h, tau applied, residual, estimate,
    n_capped, size)."""
    return 0, n, n + 1, n + 2, 2 * n + 2, 3 * n + 2, 4 * n + 2, 5 * n + 2, 6 * n + 2, 6 * n + 3


@njit(cache=True, inline="always")
def _observer_step(dt, first, k, p, h, tau, p0, integral, h_prev, r_prev, r):  # pragma: no cover
    """integral += dt (tau + h_prev + r_prev); r = K (p - p0 - integral); h_prev = h."""
    n = p.shape[0]
    for i in range(n):
        if first:
            p0[i] = p[i]
        else:
            integral[i] += dt * ((tau[i] + h_prev[i]) + r_prev[i])
    for i in range(n):
        r[i] = k[i] * ((p[i] - p0[i]) - integral[i])
        h_prev[i] = h[i]


@njit(cache=True)
def observer_kernel(op, s, t, p, h, scale):  # pragma: no cover - compiled
    """MomentumObserver.update for p, h, scale (n,). op = [K_O (n), trust-region floor (n),
    max K_O, bound (NaN: none)]; s = [p0 (n), started, t, integral (n), h (n), tau applied
    (n), residual (n), estimate (n), n_capped] (:func:`observer_slots`). Returns 0, or 1
    (time went backwards) or 2 (K_O T >= 2), before any change."""
    n = p.shape[0]
    kmax = op[2 * n]
    if kmax == 0.0:
        return 0
    _, st, stt, si, sh, stau, sr, se, sc, _ = observer_slots(n)
    first = s[st] == 0.0
    dt = 0.0
    if first:
        for i in range(n):
            s[i] = 0.0
    else:
        dt = t - s[stt]
        if not dt >= 0:
            return 1
        if kmax * dt >= 2.0:
            return 2
    s[st] = 1.0
    s[stt] = t
    r = np.empty(n)
    _observer_step(dt, first, op[0:n], p, h, s[stau : stau + n], s[0:n], s[si : si + n], s[sh : sh + n], s[sr : sr + n], r)  # noqa: E501  # fmt: skip
    b = op[2 * n + 1]
    capped = False
    for i in range(n):
        s[sr + i] = r[i]
        if b == b:
            lim = b * scale[i] + op[n + i]
            d = min(max(r[i], -lim), lim)
            if d != r[i]:
                capped = True
        else:
            d = r[i]
        s[se + i] = d
    if capped:
        s[sc] += 1.0
    return 0


def observer_error(s: np.ndarray, op: np.ndarray, t: float, status: int) -> str:
    """The message of an :func:`observer_kernel` status."""
    n = (op.shape[0] - 2) // 2
    t_last, kmax = s[observer_slots(n)[2]], op[2 * n]
    if status == 1:
        return f"observer time went backwards: {t_last} -> {t} s"
    return f"observer gain {kmax} 1/s is unstable at period {t - t_last} s (need K_O T < 2)"


class MomentumObserver:
    """Discrete generalized-momentum observer of the unmodelled force d (n,).

    The period T is the time between successive updates (the control period). The state
    lives in one array, ``state`` (see :func:`observer_kernel`).

    Args:
        gains: :class:`ObserverGains`.
        dims: the arm's dimensions (its lengths' rows get the axial trust-region floor
            [N], its curvatures' the bending one [N m^2]).
    """

    def __init__(self, gains: ObserverGains, dims: ArmDims = PLANAR) -> None:
        if not isinstance(gains, ObserverGains):
            raise ValueError(f"gains must be an ObserverGains, got {type(gains).__name__}")
        self.gains = gains
        n = dims.n_q
        k = gains.per_row(n)
        floor = np.full(n, BENDING_FLOOR)
        floor[dims.axial_index] = AXIAL_FLOOR
        b = gains.bound
        self.params = np.concatenate([k, floor, [float(k.max()), np.nan if b is None else float(b)]])
        self._slots = observer_slots(n)
        self.state = np.zeros(self._slots[-1])
        self.reset()

    def __setattr__(self, name: str, value: Any) -> None:
        refuse_rebinding(self, name, frozenset(("gains", "params", "state")))
        object.__setattr__(self, name, value)

    def _part(self, k: int) -> np.ndarray:
        a = self._slots[k]
        return self.state[a : a + self._slots[1]]

    def reset(self) -> None:
        """Forget the past (the next update starts a new integral)."""
        self.state[:] = 0.0

    @property
    def residual(self) -> np.ndarray:
        """r (n,) [N, N m^2], uncapped."""
        return self._part(6).copy()

    @property
    def estimate(self) -> np.ndarray:
        """d_hat (n,) [N, N m^2], capped."""
        return self._part(7).copy()

    @property
    def n_capped(self) -> int:
        """Updates at which the trust region capped the estimate."""
        return int(self.state[self._slots[8]])

    def update(self, t: float, p: np.ndarray, h: np.ndarray, scale: np.ndarray) -> np.ndarray:
        """One step at time t [s]: momentum p = M qd (n,), h = V^T qd - G - B - E - D qd
        (n,) and the trust-region scale |G| + |B| + |E| + |D qd| (n,) at the measured state.

        Returns d_hat (n,) [N, N m^2].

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
        """The generalized force actually applied during the coming period (n,)."""
        self._part(5)[:] = tau
