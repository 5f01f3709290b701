"""Venting a section: its generalized forces ramp to zero (not in the paper; README,
"Deviations"). Used through :meth:`TaskSpaceController.set_vent`."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from octarm_mj.util.validation import refuse_rebinding

__all__ = ["SectionVent"]


@njit(cache=True)
def vent_kernel(p, s, t, tau):  # pragma: no cover - compiled
    """SectionVent.apply: p = [section, bend_s, axial_s]; s = [t0 (NaN: not started),
    axial force at t0, bending moment at t0]; tau (6,) overwritten in place."""
    i = int(p[0])
    if s[0] != s[0]:
        s[0] = t
        s[1], s[2] = tau[i], tau[3 + i]
    dt = t - s[0]
    tau[3 + i] = max(0.0, 1.0 - dt / p[1]) * s[2]
    tau[i] = min(1.0, max(0.0, 1.0 - (dt - p[1]) / p[2])) * s[1]


class SectionVent:
    """Let a section go limp, as a pneumatic section does when it is vented.

    From the first :meth:`apply` (time t0), the bending moment [N m^2] of ``section``
    ramps linearly from its value at t0 to zero over ``bend_s`` [s] while the axial force
    [N] stays at its t0 value; then the axial force ramps to zero over ``axial_s`` [s];
    both stay zero. The section relaxes to its rest shape on its own elasticity: first it
    uncurls (its length not held: the generalized axial force is, so the actuators' own
    axial force and the length change as it straightens), then it shortens.

    Args:
        section: 0, 1 or 2. bend_s, axial_s: ramp durations [s], > 0.
    """

    def __init__(self, section: int, *, bend_s: float, axial_s: float) -> None:
        if isinstance(section, bool) or section not in (0, 1, 2):
            raise ValueError(f"section must be 0, 1, 2 or None, got {section!r}")
        for name, v in (("bend_s", bend_s), ("axial_s", axial_s)):
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be > 0 [s], got {v!r}")
        self.section = int(section)
        self.bend_s, self.axial_s = float(bend_s), float(axial_s)
        self.params = np.array([self.section, self.bend_s, self.axial_s], float)
        self.state = np.array([np.nan, 0.0, 0.0])  # [t0, axial force, bending moment at t0]

    def __setattr__(self, name: str, value: Any) -> None:
        refuse_rebinding(self, name, frozenset(("section", "bend_s", "axial_s", "params", "state")))
        object.__setattr__(self, name, value)

    @property
    def t0(self) -> float | None:
        """The time of the first :meth:`apply` [s], or None."""
        return None if np.isnan(self.state[0]) else float(self.state[0])

    @property
    def tau0(self) -> np.ndarray:
        """(axial force [N], bending moment [N m^2]) at t0."""
        return self.state[1:3].copy()

    def apply(self, t: float, tau: np.ndarray) -> None:
        """Overwrite the section's entries of tau (6,) in place for time t [s]."""
        vent_kernel(self.params, self.state, float(t), tau)
