"""Online identification of the arm's stiffness (an addition to the paper's eq. (10)).

Eq. (10) cancels the model's elastic forces B(q) + E(q). Both are linear in the
stiffness parameters of each section i (``params`` module):

    B_s,i = c_i s_i k_i^2,  B_k,i = c_i s_i^2 k_i,  E_s,i = K_a,i (s_i - L0_i),  c_i = EI_i/L0_i,

so with relative parameters rho = (c_i / c_i^model, K_a,i / K_a,i^model) the model's
elastic force is Y(q) rho, Y (per section, rows s_i and k_i; columns c_i, K_a,i):

    Y_i = [[c^m s k^2, K_a^m (s - L0)],
           [c^m s^2 k, 0             ]].

A generalized-momentum residual r (:class:`~octarm_mj.control.observer.MomentumObserver`,
computed with the current estimate, *not* fed back) estimates d = Y (rho_hat - rho) at
low frequency. A normalized gradient law drives the estimate toward the plant's:

    rho_hat_dot = -gamma Y^T W r / (eps + tr(Y^T W Y)),  rho_hat in [lo, hi],

with W = diag(1/F_s^2, 1/F_k^2) making the rows dimensionless. Only the slow estimate
reaches the torque, through the model's B + E: unlike a disturbance observer fed back
directly, its loop gain falls off as gamma/omega at the frequencies where the
discretized MuJoCo arm departs from the constant-curvature model (README, Robustness).

The estimate starts at ``prior`` (< 1: a model believed *softer* than it is). A model
stiffer than the plant leaves a negative spring that the null space of eq. (11) cannot
hold (the paper's law diverges on its own model at a 1 % over-estimate); one that is
softer leaves a positive spring, which is stable, and the law raises it from there.
That spring is still a load of (1 - prior) x the elastic force: in strongly bent poses
(planned grasps starting with several J of bending energy) it throws the MuJoCo arm off
its path before the estimate converges (docs/planner.md). :meth:`freeze` stops the
update of chosen parameters (e.g. in contact, where contact forces read as stiffness).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

from octarm_mj.control.observer import (
    MomentumObserver,
    ObserverGains,
    observer_error,
    observer_kernel,
    observer_slots,
)  # fmt: skip
from octarm_mj.model.arm import stiffness_regressor
from octarm_mj.model.dims import PLANAR, ArmDims
from octarm_mj.util.validation import refuse_rebinding

__all__ = ["AdaptationGains", "StiffnessAdaptation"]


@dataclass(frozen=True)
class AdaptationGains:
    """Settings of the stiffness identification.

    Attributes:
        rate: gamma [1/s], the convergence rate in an excited direction (15: converges
            within ~0.2 s, slow against the MuJoCo arm's fast modes, see README).
        observer_gain: K_O [1/s] of the momentum residual it reads.
        prior: initial relative stiffness rho_hat(0) [-] (same for all six).
        lo, hi: bounds of rho_hat [-].
        force_scale: (F_s [N], F_k [N m^2]) normalizing the length and curvature rows.
        eps: regularization of the normalization [-] (a row excited at sqrt(eps) of its
            scale adapts at half the rate).
    """

    rate: float = 15.0
    observer_gain: float = 50.0
    prior: float = 0.8
    lo: float = 0.5
    hi: float = 1.5
    force_scale: tuple = (10.0, 0.1)
    eps: float = 0.01

    def __post_init__(self) -> None:
        for name in ("rate", "observer_gain", "prior", "lo", "hi", "eps"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"AdaptationGains.{name} must be a finite number >= 0, got {v!r}")
        if not 0 < self.lo <= self.prior <= self.hi:
            raise ValueError(
                f"AdaptationGains needs 0 < lo <= prior <= hi, got {self.lo}, {self.prior}, {self.hi}"
            )
        fs = tuple(float(x) for x in self.force_scale)
        if len(fs) != 2 or not all(math.isfinite(x) and x > 0 for x in fs):
            raise ValueError(f"AdaptationGains.force_scale must be 2 numbers > 0, got {self.force_scale!r}")
        object.__setattr__(self, "force_scale", fs)


@njit(cache=True, inline="always")
def _adapt_step(b, q, r, w, eps, gain, frozen, lo, hi, rho):  # pragma: no cover - compiled
    """rho -= gain Y^T W r / (eps + tr(Y^T W Y)) per section, clipped to [lo, hi]."""
    nsec = rho.shape[1]
    for i in range(nsec):
        # Y entries: rows (s_i, k_i), columns (c_i, K_a,i)
        y_sc, y_sa, y_kc = stiffness_regressor(b, q, i)
        num0 = w[0] * y_sc * r[i] + w[1] * y_kc * r[nsec + i]  # Y^T W r
        num1 = w[0] * y_sa * r[i]
        den = eps + w[0] * (y_sc * y_sc + y_sa * y_sa) + w[1] * y_kc * y_kc  # tr(Y^T W Y)
        for row, num in ((0, num0), (1, num1)):
            step = 0.0 if frozen[row, i] else gain * num / den
            rho[row, i] = min(max(rho[row, i] - step, lo), hi)


@njit(cache=True)
def adapted_arrays_kernel(base, rho, out):  # pragma: no cover - compiled
    """The packed model arrays (8, sections) with the stiffness estimate rho (2, sections)
    into out."""
    for r in range(base.shape[0]):
        for c in range(base.shape[1]):
            out[r, c] = base[r, c]
    for c in range(base.shape[1]):
        out[2, c] *= rho[0, c]
        out[3, c] *= rho[1, c]


@njit(cache=True)
def adaptation_kernel(base, ap, s, rho, frozen, op, os, t, q, obs):  # pragma: no cover - compiled
    """StiffnessAdaptation.update: ap = [w (2), eps, rate, lo, hi]; s = [t of the last
    update (NaN: none)]; rho, frozen (2, sections); op, os its observer's
    (observer_kernel); q (n,), obs (3 n,). Returns the observer's status (0: fine)."""
    n = q.shape[0]
    status = observer_kernel(op, os, t, obs[0:n], obs[n : 2 * n], obs[2 * n : 3 * n])
    if status:
        return status
    dt = 0.0 if s[0] != s[0] else t - s[0]
    s[0] = t
    if dt <= 0.0 or frozen.all():
        return 0
    r = observer_slots(n)[6]
    _adapt_step(base, q, os[r : r + n], ap[0:2], ap[2], dt * ap[3], frozen, ap[4], ap[5], rho)
    return 0


class StiffnessAdaptation:
    """Estimate rho_hat (2, sections): rows (EI/L0, K_a) relative to the model, per section.

    Args:
        model_arrays: the controller model's packed (8, sections) arrays (``ArmParams.arrays``).
        gains: :class:`AdaptationGains`.
        dims: the arm's dimensions.
    """

    def __init__(self, model_arrays: np.ndarray, gains: AdaptationGains, dims: ArmDims = PLANAR) -> None:
        if not isinstance(gains, AdaptationGains):
            raise ValueError(f"gains must be an AdaptationGains, got {type(gains).__name__}")
        self.gains = gains
        self._base = np.array(model_arrays, float)
        self.observer = MomentumObserver(ObserverGains(gains.observer_gain, None), dims)
        self.rho = np.full((2, dims.sections), gains.prior)
        self.frozen = np.zeros((2, dims.sections), dtype=bool)  # rows (EI/L0, K_a), per section
        w = [1.0 / gains.force_scale[0] ** 2, 1.0 / gains.force_scale[1] ** 2]
        self.params = np.array(w + [gains.eps, gains.rate, gains.lo, gains.hi], float)
        self.state = np.full(1, np.nan)  # [t of the last update]

    def __setattr__(self, name: str, value: Any) -> None:
        refuse_rebinding(
            self, name, frozenset(("gains", "_base", "observer", "rho", "frozen", "params", "state"))
        )
        object.__setattr__(self, name, value)

    def arrays(self) -> np.ndarray:
        """The model's packed arrays with the current stiffness estimate (8, sections)."""
        a = np.empty_like(self._base)
        adapted_arrays_kernel(self._base, self.rho, a)
        return a

    def update(self, t: float, q: np.ndarray, obs: np.ndarray) -> None:
        """One step with the measured q (n,) and the law's observer inputs obs (3 n,)
        (momentum, h, scale), computed with :meth:`arrays`."""
        ob = self.observer
        status = adaptation_kernel(
            self._base, self.params, self.state, self.rho, self.frozen, ob.params, ob.state,
            float(t), np.ascontiguousarray(q, float), np.ascontiguousarray(obs, float),
        )  # fmt: skip
        if status:
            raise ValueError(observer_error(ob.state, ob.params, t, status))

    def start_from(self, rho: np.ndarray) -> None:
        """Continue from the estimate ``rho`` (2, sections) (e.g. a calibration's,
        :mod:`octarm_mj.scenarios.calibration`), clipped to [lo, hi]."""
        r = np.asarray(rho, float)
        if r.shape != self.rho.shape or not np.all(np.isfinite(r)):
            raise ValueError(f"rho must be a finite {self.rho.shape} array, got {rho!r}")
        self.rho[:] = np.clip(r, self.gains.lo, self.gains.hi)

    def freeze(self, *, keep: tuple[tuple[int, int], ...] = ()) -> None:
        """Stop the update of every parameter except ``keep`` ((row, section) pairs; row 0
        = EI/L0, 1 = K_a)."""
        self.frozen[:] = True
        for r, i in keep:
            self.frozen[r, i] = False

    def applied(self, tau: np.ndarray) -> None:
        """The generalized force applied during the coming period (n,)."""
        self.observer.applied(tau)
