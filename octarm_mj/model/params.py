"""Physical parameters of the 3-section planar OctArm.

The sources behind the paper's models (Tatlicioglu et al. dynamics, Jones & Walker
kinematics, the OctArm hardware papers) could not be read for this project, so every
default below is an *assumption*: a physically plausible value for a pneumatic,
tapering, three-section trunk of about 0.85 m, chosen so that the paper's desired path
(eq. (25): X ~ 0.75 m, Z ~ 0.12 m, psi = 0) lies well inside the workspace and is reached
without touching a limit.

Elastic and dissipative model (per section i, theta_i = s_i k_i is the total bend angle):

* bending energy   U_b = EI_i / (2 L0_i) * theta_i**2        [J]
  (equals the Euler-Bernoulli energy EI L0 k**2 / 2 at rest length; the bend angle, not
  the curvature, is what the chambers' stiffness resists, so extension at constant angle
  costs no bending energy. This is exactly what a chain of hinges with constant spring
  stiffness N EI / L0 stores, see :mod:`octarm_mj.plant.mujoco.mjcf`.)
* extension energy U_e = K_a,i / 2 * (s_i - L0_i)**2            [J]
* Rayleigh dissipation R = b_i / 2 * theta_dot_i**2 + a_i / 2 * s_dot_i**2   [W]

Units: lengths [m], masses [kg], EI [N m^2], K_a [N/m], b [N m s], a [N s/m],
curvatures [1/m], gravity [m/s^2] expressed in the paper's (X, Z) plane.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from functools import cached_property
from typing import Any

import numpy as np

from octarm_mj.model.dims import PLANAR, ArmDims

__all__ = ["ArmParams", "NSEC"]

NSEC = 3  # number of sections


def _check_triple(name: str, value: Any, *, positive: bool, nonneg: bool = False) -> tuple:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"ArmParams.{name} must be 3 numbers, got {value!r}") from None
    if arr.shape != (NSEC,):
        raise ValueError(f"ArmParams.{name} must have shape (3,), got {value!r}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"ArmParams.{name} must be finite, got {value!r}")
    if positive and np.any(arr <= 0):
        raise ValueError(f"ArmParams.{name} must be > 0, got {value!r}")
    if nonneg and np.any(arr < 0):
        raise ValueError(f"ArmParams.{name} must be >= 0, got {value!r}")
    return tuple(float(x) for x in arr)


@dataclass(frozen=True)
class ArmParams:
    """Parameters of a 3-section planar extensible continuum arm (assumed OctArm-like).

    Attributes (each a 3-tuple, base section first unless noted):
        rest_length: L0, section length at zero axial force [m].
        mass: section mass, spread uniformly along the section [kg].
        radius: outer radius of the section's cross-section [m] (tapers to the tip).
        bending_stiffness: EI, bending energy EI/(2 L0) (s k)^2 [N m^2].
        axial_stiffness: K_a, extension energy K_a/2 (s - L0)^2 [N/m].
        bending_damping: b, dissipation b/2 (d(s k)/dt)^2 [N m s].
        axial_damping: a, dissipation a/2 (ds/dt)^2 [N s/m].
        min_length, max_length: section length limits [m].
        max_curvature: |k_i| limit [1/m].
        gravity: (g_X, g_Z) in the arm's plane [m/s^2]; (0, 0) in the paper's set-up
            (motion in the plane orthogonal to gravity).
    """

    rest_length: tuple = (0.30, 0.28, 0.26)
    mass: tuple = (0.90, 0.60, 0.35)
    radius: tuple = (0.045, 0.035, 0.025)
    bending_stiffness: tuple = (0.60, 0.30, 0.12)
    axial_stiffness: tuple = (600.0, 450.0, 300.0)
    bending_damping: tuple = (0.20, 0.10, 0.04)
    axial_damping: tuple = (20.0, 14.0, 8.0)
    min_length: tuple = (0.22, 0.21, 0.20)
    max_length: tuple = (0.40, 0.38, 0.36)
    max_curvature: tuple = (8.0, 12.0, 20.0)
    gravity: tuple = field(default=(0.0, 0.0))

    def __post_init__(self) -> None:
        positive = {
            "rest_length",
            "mass",
            "radius",
            "bending_stiffness",
            "axial_stiffness",
            "min_length",
            "max_length",
            "max_curvature",
        }
        for f in fields(self):
            if f.name == "gravity":
                continue
            val = _check_triple(f.name, getattr(self, f.name), positive=f.name in positive, nonneg=True)
            object.__setattr__(self, f.name, val)
        try:
            g = np.asarray(self.gravity, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"ArmParams.gravity must be 2 numbers, got {self.gravity!r}") from None
        if g.shape != (2,) or not np.all(np.isfinite(g)):
            raise ValueError(f"ArmParams.gravity must be 2 finite numbers, got {self.gravity!r}")
        object.__setattr__(self, "gravity", (float(g[0]), float(g[1])))
        for i in range(NSEC):
            lo, l0, hi = self.min_length[i], self.rest_length[i], self.max_length[i]
            if not lo < l0 < hi:
                raise ValueError(
                    f"ArmParams section {i}: need min_length < rest_length < max_length, "
                    f"got {lo} < {l0} < {hi}"
                )
            if self.radius[i] >= l0:
                raise ValueError(f"ArmParams.radius[{i}]={self.radius[i]} must be < rest_length")

    # --- derived arrays (cached; the dataclass itself stays immutable) ---------------
    def __getstate__(self) -> dict:
        # A copy or unpickled instance recomputes its cached arrays: a copied array would
        # come back writable, a different type to the compiled kernels (one more compile).
        return {k: v for k, v in self.__dict__.items() if k not in ("arrays", "gravity_array")}

    @cached_property
    def arrays(self) -> np.ndarray:
        """Packed (8, 3) float array used by the compiled kernels.

        Rows: mass, rotational inertia per unit mass r^2/4 [m^2], EI/L0 [N m],
        K_a [N/m], L0 [m], b [N m s], a [N s/m], unused.
        """
        out = np.zeros((8, NSEC))
        out[0] = self.mass
        out[1] = np.asarray(self.radius) ** 2 / 4.0
        out[2] = np.asarray(self.bending_stiffness) / np.asarray(self.rest_length)
        out[3] = self.axial_stiffness
        out[4] = self.rest_length
        out[5] = self.bending_damping
        out[6] = self.axial_damping
        out.setflags(write=False)
        return out

    @cached_property
    def gravity_array(self) -> np.ndarray:
        g = np.asarray(self.gravity, dtype=float)
        g.setflags(write=False)
        return g

    @property
    def dims(self) -> ArmDims:
        """The arm's dimensions and the layout of q (:data:`~octarm_mj.model.dims.PLANAR`)."""
        return PLANAR

    @property
    def q_rest(self) -> np.ndarray:
        """Straight arm at rest length, q = [L0_1, L0_2, L0_3, 0, 0, 0]."""
        return np.array([*self.rest_length, 0.0, 0.0, 0.0])

    def q_lower(self) -> np.ndarray:
        """Lower configuration limits [m, m, m, 1/m, 1/m, 1/m]."""
        return np.array([*self.min_length, *(-np.asarray(self.max_curvature))])

    def q_upper(self) -> np.ndarray:
        """Upper configuration limits [m, m, m, 1/m, 1/m, 1/m]."""
        return np.array([*self.max_length, *self.max_curvature])

    def scaled(self, **factors: Any) -> ArmParams:
        """A copy with fields multiplied by factors: a number or one per section.

        Example: ``p.scaled(mass=1.2, bending_stiffness=(0.8, 1.0, 1.2))``.
        """
        names = {f.name for f in fields(self)} - {"gravity"}
        kw: dict[str, Any] = {}
        for name, fac in factors.items():
            if name not in names:
                raise ValueError(f"ArmParams has no per-section field {name!r}")
            try:
                arr = np.broadcast_to(np.asarray(fac, dtype=float), (NSEC,))
            except (TypeError, ValueError):
                raise ValueError(
                    f"scale factor for {name} must be a number or 3 numbers, got {fac!r}"
                ) from None
            if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
                raise ValueError(f"scale factor for {name} must be > 0, got {fac!r}")
            kw[name] = tuple(float(x) * float(a) for x, a in zip(getattr(self, name), arr, strict=True))
        return _replace(self, **kw)


def _replace(p: ArmParams, **kw: Any) -> ArmParams:
    d = {f.name: getattr(p, f.name) for f in fields(p)}
    d.update(kw)
    return ArmParams(**d)
