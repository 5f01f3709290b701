"""Venting a section: its generalized forces ramp to zero (not in the paper; README,
"Deviations"). Used through :meth:`TaskSpaceController.set_vent`."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from octarm_mj.model.dims import PLANAR, ArmDims
from octarm_mj.util.validation import refuse_rebinding

__all__ = ["SectionVent"]


@njit(cache=True)
def vent_kernel(p, s, t, tau):  # pragma: no cover - compiled
    """SectionVent.apply: p = [bend_s, axial_s, axial_after_s, the section's axial index
    in q, its bending indices (k)]; s = [t0 (NaN: not started), axial force at t0, bending
    moments at t0 (k)]; tau (n,) overwritten in place."""
    i = int(p[3])
    nb = p.shape[0] - 4
    if s[0] != s[0]:
        s[0] = t
        s[1] = tau[i]
        for b in range(nb):
            s[2 + b] = tau[int(p[4 + b])]
    dt = t - s[0]
    for b in range(nb):
        tau[int(p[4 + b])] = max(0.0, 1.0 - dt / p[0]) * s[2 + b]
    tau[i] = min(1.0, max(0.0, 1.0 - (dt - p[2]) / p[1])) * s[1]


class SectionVent:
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
            dims: the arm's dimensions.
    """

    def __init__(
        self,
        section: int,
        *,
        bend_s: float,
        axial_s: float,
        axial_after_s: float | None = None,
        dims: ArmDims = PLANAR,
    ) -> None:
        if isinstance(section, bool) or section not in range(dims.sections):
            choices = ", ".join(str(i) for i in range(dims.sections))
            raise ValueError(f"section must be {choices} or None, got {section!r}")
        after = bend_s if axial_after_s is None else axial_after_s
        for name, v, zero_ok in (
            ("bend_s", bend_s, False),
            ("axial_s", axial_s, False),
            ("axial_after_s", after, True),
        ):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and (v > 0 or (zero_ok and v == 0))):
                raise ValueError(f"{name} must be {'>= 0' if zero_ok else '> 0'} [s], got {v!r}")
        self.section = int(section)
        self.bend_s, self.axial_s, self.axial_after_s = float(bend_s), float(axial_s), float(after)
        bend = dims.bending[self.section]
        self.params = np.array(
            [self.bend_s, self.axial_s, self.axial_after_s, dims.axial[self.section], *bend], float
        )
        self.state = np.zeros(2 + len(bend))  # [t0, axial force, bending moments at t0]
        self.state[0] = np.nan

    def __setattr__(self, name: str, value: Any) -> None:
        refuse_rebinding(
            self, name, frozenset(("section", "bend_s", "axial_s", "axial_after_s", "params", "state"))
        )
        object.__setattr__(self, name, value)

    @property
    def t0(self) -> float | None:
        """The time of the first :meth:`apply` [s], or None."""
        return None if np.isnan(self.state[0]) else float(self.state[0])

    @property
    def tau0(self) -> np.ndarray:
        """(axial force [N], bending moment(s) [N m^2]) at t0."""
        return self.state[1:].copy()

    def apply(self, t: float, tau: np.ndarray) -> None:
        """Overwrite the section's entries of tau (n,) in place for time t [s]."""
        vent_kernel(self.params, self.state, float(t), tau)
