"""Gains of the task-space law, eqs. (10)-(11)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from octarm_mj.model.dims import PLANAR, ArmDims

__all__ = ["Gains"]


@dataclass(frozen=True)
class Gains:
    """Diagonal gains of eqs. (10)-(11).

    The defaults are this project's: Kp = 100 I, Kv = 2 sqrt(Kp) = 20 I (critically damped
    eq. (16)) and K_N = 10 I (a null-space time constant of 0.1 s). Kv above ~20
    destabilizes the MuJoCo plant at a 1 kHz zero-order hold (its unmodelled fast modes),
    and K_N = 1 lets the null-space velocity error of a 1 kHz hold grow large (README).

    Attributes:
        kp: (m,) Kp [1/s^2]. kv: (m,) Kv [1/s]. kn: (n,) K_N [1/s]; m the task and n the
            joint dimension (3 and 6 for the planar arm). A number is that many copies.
    """

    kp: tuple = (100.0, 100.0, 100.0)
    kv: tuple = (20.0, 20.0, 20.0)
    kn: tuple = (10.0,) * 6

    def __post_init__(self) -> None:
        for name, n in (("kp", PLANAR.n_task), ("kv", PLANAR.n_task), ("kn", PLANAR.n_q)):
            v = getattr(self, name)
            try:
                a = np.asarray(v, dtype=float)
            except (TypeError, ValueError):
                raise ValueError(f"Gains.{name} must be numbers, got {v!r}") from None
            if a.ndim > 1 or a.size == 0:
                raise ValueError(f"Gains.{name} must be a number or a vector, got {v!r}")
            a = np.broadcast_to(a, (n,)) if a.ndim == 0 else a
            if not np.all(np.isfinite(a)) or np.any(a < 0):
                raise ValueError(f"Gains.{name} must be finite and >= 0, got {getattr(self, name)!r}")
            object.__setattr__(self, name, tuple(a.tolist()))
        if any(k <= 0 for k in self.kp):
            raise ValueError(f"Gains.kp must be > 0, got {self.kp!r}")
        if len(self.kv) != len(self.kp):
            raise ValueError(f"Gains.kp and kv must have the same length, got {self.kp!r} and {self.kv!r}")

    def check_dims(self, dims: ArmDims) -> None:
        """Raise ValueError unless kp, kv have the arm's m entries and kn its n."""
        if len(self.kp) != dims.n_task or len(self.kn) != dims.n_q:
            raise ValueError(
                f"Gains for m = {len(self.kp)}, n = {len(self.kn)}; "
                f"the arm has m = {dims.n_task}, n = {dims.n_q}"
            )

    @classmethod
    def paper(cls, dims: ArmDims = PLANAR) -> Gains:
        """The paper's eq. (26): Kp = 150 I, Kv = 0, K_N = I (undamped error dynamics)."""
        m, n = dims.n_task, dims.n_q
        return cls(kp=(150.0,) * m, kv=(0.0,) * m, kn=(1.0,) * n)

    @classmethod
    def critically_damped(cls, kp: float = 100.0, kn: float = 10.0, dims: ArmDims = PLANAR) -> Gains:
        """Kp = kp I, Kv = 2 sqrt(kp) I (critically damped eq. (16)), K_N = kn I."""
        m, n = dims.n_task, dims.n_q
        return cls(kp=(kp,) * m, kv=(2 * math.sqrt(kp),) * m, kn=(kn,) * n)
