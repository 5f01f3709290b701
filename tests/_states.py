"""Random arm states shared by the tests, drawn from the caller's seeded generator, inside
the default arm's limits (``ArmParams().q_lower()`` .. ``q_upper()``)."""

from __future__ import annotations

import numpy as np

from octarm_mj.model.kinematics import jacobian
from octarm_mj.model.params import ArmParams

_P = ArmParams()
LO, HI = _P.q_lower(), _P.q_upper()


def random_q(rng: np.random.Generator, kind: str = "random") -> np.ndarray:
    """A configuration (6,) [m, 1/m]; ``kind`` overrides the curvatures: "zero", "tiny"
    (+-1e-8 1/m), "max" (lengths and |k| at their upper limits) or "mixed" (one k zero)."""
    q = rng.uniform(LO, HI)
    if kind == "zero":
        q[3:] = 0.0
    elif kind == "tiny":
        q[3:] = 1e-8 * rng.choice([-1.0, 1.0], size=3)
    elif kind == "max":
        q[:3] = HI[:3]
        q[3:] = HI[3:] * rng.choice([-1.0, 1.0], size=3)
    elif kind == "mixed":
        q[3 + rng.integers(3)] = 0.0
    return q


def regular_q(rng: np.random.Generator, u: float = 3.0, smin: float = 0.05) -> np.ndarray:
    """A configuration (6,) with sigma_min(J(q, u)) > smin (away from damped least squares)."""
    while True:
        q = rng.uniform(LO, HI)
        if np.linalg.svd(jacobian(q, u), compute_uv=False)[-1] > smin:
            return q


def random_qd(rng: np.random.Generator) -> np.ndarray:
    """Rates typical of the arm: ~0.1 m/s extension, ~5 (1/m)/s bending."""
    return np.r_[rng.normal(0, 0.1, 3), rng.normal(0, 5.0, 3)]
