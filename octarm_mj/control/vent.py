"""Overriding a section's forces after the law (not in the paper; README, "Deviations"):
venting it (its generalized forces ramp to zero, :class:`SectionVent`, used through
:meth:`TaskSpaceController.set_vent`) or holding its bending motor at a set moment
(:class:`SectionGrip`, through :meth:`TaskSpaceController.set_grip`). One compiled kernel
does both."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from octarm_mj.model.dims import PLANAR, ArmDims
from octarm_mj.util.validation import refuse_rebinding

__all__ = ["SectionGrip", "SectionVent"]

_NP = 7  # parameters before the bending indices


@njit(cache=True)
def vent_kernel(p, s, t, q, tau):  # pragma: no cover - compiled
    """SectionVent.apply / SectionGrip.apply: p = [bend_s, axial_s, axial_after_s, the
    section's axial index in q, the motor moment m* [N m] its first bending coordinate
    goes to, axial ramp (1: to zero; 0: the law's), the motor moment m0 [N m] the first
    bending coordinate starts from (NaN: the law's value at t0), its bending indices (k)];
    s = [t0 (NaN: not started), axial force at t0, bending forces at t0 (k)]; q (n,) the
    law's configuration; tau (n,) overwritten in place. A bending force goes linearly
    from its t0 value (m0 s for the first, with m0) to m* s (the conjugate of the motor
    moment m*, s the section's length; 0 for the others) over bend_s."""
    i = int(p[3])
    nb = p.shape[0] - _NP
    if s[0] != s[0]:
        s[0] = t
        s[1] = tau[i]
        for b in range(nb):
            s[2 + b] = p[6] * q[i] if b == 0 and p[6] == p[6] else tau[int(p[_NP + b])]
    dt = t - s[0]
    a = max(0.0, 1.0 - dt / p[0])
    for b in range(nb):
        target = p[4] * q[i] if b == 0 else 0.0
        tau[int(p[_NP + b])] = a * s[2 + b] + (1.0 - a) * target
    if p[5] != 0.0:
        tau[i] = min(1.0, max(0.0, 1.0 - (dt - p[2]) / p[1])) * s[1]


class _SectionOverride:
    """What a vent and a grip share: the section (validated against ``dims``), the
    kernel's parameters (:meth:`_pack`) and state, the time of the first :meth:`apply`."""

    _FIXED: frozenset = frozenset(("section", "params", "state"))
    params: np.ndarray

    def __init__(self, section: int, dims: ArmDims) -> None:
        if isinstance(section, bool) or section not in range(dims.sections):
            choices = ", ".join(str(i) for i in range(dims.sections))
            raise ValueError(f"section must be {choices} or None, got {section!r}")
        self.section = int(section)
        # [t0 (NaN: not started), axial force at t0, bending forces at t0]
        self.state = np.zeros(2 + len(dims.bending[self.section]))
        self.state[0] = np.nan

    def _pack(
        self,
        dims: ArmDims,
        *,
        bend_s: float,
        axial_s: float,
        axial_after_s: float,
        target: float,
        axial_ramp: bool,
        from_moment: float | None,
    ) -> None:
        """The kernel's parameters (:func:`vent_kernel`)."""
        self.params = np.array(
            [bend_s, axial_s, axial_after_s, dims.axial[self.section], target, 1.0 if axial_ramp else 0.0,
             np.nan if from_moment is None else from_moment, *dims.bending[self.section]],
            float,
        )  # fmt: skip

    def __setattr__(self, name: str, value: Any) -> None:
        refuse_rebinding(self, name, self._FIXED)
        object.__setattr__(self, name, value)

    @property
    def t0(self) -> float | None:
        """The time of the first :meth:`apply` [s], or None."""
        return None if np.isnan(self.state[0]) else float(self.state[0])

    def apply(self, t: float, q: np.ndarray, tau: np.ndarray) -> None:
        """Overwrite the section's entries of tau (n,) in place for time t [s] at q (n,)."""
        vent_kernel(self.params, self.state, float(t), np.ascontiguousarray(q, float), tau)


def _finite_number(name: str, v: object) -> float:
    """``v`` as a float; ValueError naming ``name`` unless it is a finite number."""
    if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v)):
        raise ValueError(f"{name} must be a finite number, got {v!r}")
    return float(v)


class SectionVent(_SectionOverride):
    """Let a section go limp, as a pneumatic section does when it is vented.

    From the first :meth:`apply` (time t0), the bending moment [N m^2] of ``section``
    ramps linearly from its value at t0 to zero over ``bend_s`` [s]; the axial force [N]
    stays at its t0 value for ``axial_after_s`` [s] (default ``bend_s``), then ramps to
    zero over ``axial_s`` [s]; both stay zero. The section relaxes to its rest shape on
    its own elasticity. With the default it first uncurls (its length not held: the
    generalized axial force is, so the actuators' own axial force and the length change
    as it straightens), then shortens; with ``axial_after_s`` = 0 both ramps start at t0.

    Args:
        section: the section's index (0, 1 or 2 on the planar arm). bend_s, axial_s: ramp
            durations [s], > 0. axial_after_s: the axial ramp's start after t0 [s], >= 0.
            from_moment: the bending motor moment [N m] the ramp starts from (a planar
            section held by a :class:`SectionGrip`), None: the law's value at t0.
            dims: the arm's dimensions.
    """

    _FIXED = _SectionOverride._FIXED | {"bend_s", "axial_s", "axial_after_s"}

    def __init__(
        self,
        section: int,
        *,
        bend_s: float,
        axial_s: float,
        axial_after_s: float | None = None,
        from_moment: float | None = None,
        dims: ArmDims = PLANAR,
    ) -> None:
        super().__init__(section, dims)
        after = bend_s if axial_after_s is None else axial_after_s
        for name, v, zero_ok in (
            ("bend_s", bend_s, False),
            ("axial_s", axial_s, False),
            ("axial_after_s", after, True),
        ):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and (v > 0 or (zero_ok and v == 0))):
                raise ValueError(f"{name} must be {'>= 0' if zero_ok else '> 0'} [s], got {v!r}")
        start = None if from_moment is None else _finite_number("from_moment", from_moment)
        self.bend_s, self.axial_s, self.axial_after_s = float(bend_s), float(axial_s), float(after)
        self._pack(
            dims, bend_s=self.bend_s, axial_s=self.axial_s, axial_after_s=self.axial_after_s, target=0.0,
            axial_ramp=True, from_moment=start,
        )  # fmt: skip

    @property
    def tau0(self) -> np.ndarray:
        """(axial force [N], bending moment(s) [N m^2]) at t0."""
        return self.state[1:].copy()


class SectionGrip(_SectionOverride):
    """Hold a planar section's bending motor at a set moment: a grip of stated force.

    From the first :meth:`apply` (time t0) the section's bending force goes linearly from
    the law's value at t0 to m* s over ``ramp_s`` [s] and stays there: the motor's moment
    is then m* (tau_k = m s, :func:`~octarm_mj.plant.mujoco.hardware.ctrl_from_tau`), s the
    section's length at each step. Its axial force stays the law's. Where the section
    is wrapped around an object and blocked by it, the moment beyond what holds the
    section's own curvature presses it onto the object, whatever the model's errors.

    Args:
        section: the section's index (0, 1 or 2). moment: m* [N m], signed as the
            curvature it drives (inside the motor's capacity: the caller's to choose).
        ramp_s: the ramp's duration [s], > 0. dims: the arm's dimensions (one bending
            coordinate per section).
    """

    _FIXED = _SectionOverride._FIXED | {"moment", "ramp_s"}

    def __init__(self, section: int, *, moment: float, ramp_s: float, dims: ArmDims = PLANAR) -> None:
        super().__init__(section, dims)
        if len(dims.bending[self.section]) != 1:
            raise ValueError("SectionGrip needs one bending coordinate per section (a planar arm)")
        self.moment = _finite_number("moment", moment)
        self.ramp_s = _finite_number("ramp_s", ramp_s)
        if self.ramp_s <= 0:
            raise ValueError(f"ramp_s must be > 0 [s], got {ramp_s!r}")
        self._pack(
            dims, bend_s=self.ramp_s, axial_s=1.0, axial_after_s=0.0, target=self.moment, axial_ramp=False,
            from_moment=None,
        )  # fmt: skip
