"""The objects the grasp planner takes: a cylinder on the table, the ranges of size, mass
and friction it supports, and the table's extent. May import nothing of the package."""

from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = [
    "FRICTION_RANGE", "MASS_RANGE", "R_RANGE", "SUPPORTED", "TABLE_X", "TABLE_Y", "GraspObject",
    "check_supported",
]  # fmt: skip

R_RANGE = (0.025, 0.055)  # [m] supported cylinder radii
MASS_RANGE = (0.05, 0.30)  # [kg]
FRICTION_RANGE = (0.3, 0.8)  # [-] with the table
SUPPORTED = {"radius": (R_RANGE, "m"), "mass": (MASS_RANGE, "kg"), "friction": (FRICTION_RANGE, "")}
TABLE_X = (-0.15, 1.05)  # [m] the table top's extent in the world frame
TABLE_Y = (-0.6, 0.6)


def check_supported(name: str, value: float, where: str) -> None:
    """Raise ValueError (one line, naming the object's field as ``where``) where ``value``
    of its ``name`` ("radius" [m], "mass" [kg], "friction" [-]) is outside the range the
    planner supports (:data:`SUPPORTED`)."""
    (lo, hi), unit = SUPPORTED[name]
    if not lo <= value <= hi:
        u = f" {unit}" if unit else ""
        raise ValueError(f"{where} {value:g}{u} is outside the supported [{lo:g}, {hi:g}]{u}")


@dataclass(frozen=True)
class GraspObject:
    """A cylinder standing on the table.

    Attributes: x, y: its axis [m] in the world frame (= paper X, Z; the arm's base at
    the origin, rest direction +x). radius [m] in ``R_RANGE``, mass [kg] in
    ``MASS_RANGE``, friction [-] with the table in ``FRICTION_RANGE``.
    """

    x: float
    y: float
    radius: float = 0.035
    mass: float = 0.10
    friction: float = 0.5

    def __post_init__(self) -> None:
        for name in ("x", "y", "radius", "mass", "friction"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"object {name} must be a finite number, got {v!r}")
        for name in SUPPORTED:
            check_supported(name, getattr(self, name), f"object {name}")
        if not (TABLE_X[0] + self.radius <= self.x <= TABLE_X[1] - self.radius) or not (
            TABLE_Y[0] + self.radius <= self.y <= TABLE_Y[1] - self.radius
        ):
            raise ValueError(f"object at ({self.x:g}, {self.y:g}) m is off the table")
