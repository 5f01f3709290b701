"""Venting a section: its generalized forces ramp to zero (not in the paper; README,
"Deviations"). Used through :meth:`TaskSpaceController.set_vent`."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["SectionVent"]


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
        self.t0: float | None = None
        self.tau0 = np.zeros(2)  # (axial force, bending moment) at t0

    def apply(self, t: float, tau: np.ndarray) -> None:
        """Overwrite the section's entries of tau (6,) in place for time t [s]."""
        i = self.section
        if self.t0 is None:
            self.t0 = float(t)
            self.tau0[:] = tau[i], tau[3 + i]
        dt = t - self.t0
        tau[3 + i] = max(0.0, 1.0 - dt / self.bend_s) * self.tau0[1]
        tau[i] = min(1.0, max(0.0, 1.0 - (dt - self.bend_s) / self.axial_s)) * self.tau0[0]
