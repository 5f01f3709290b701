"""Gains of the task-space law, eqs. (10)-(11)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Gains"]


@dataclass(frozen=True)
class Gains:
    """Diagonal gains of eqs. (10)-(11).

    The defaults are this project's: Kp = 100 I, Kv = 2 sqrt(Kp) = 20 I (critically damped
    eq. (16)) and K_N = 10 I (a null-space time constant of 0.1 s). Kv above ~20
    destabilizes the MuJoCo plant at a 1 kHz zero-order hold (its unmodelled fast modes),
    and K_N = 1 lets the null-space velocity error of a 1 kHz hold grow large (README).

    Attributes:
        kp: (3,) Kp [1/s^2]. kv: (3,) Kv [1/s]. kn: (6,) K_N [1/s].
    """

    kp: tuple = (100.0, 100.0, 100.0)
    kv: tuple = (20.0, 20.0, 20.0)
    kn: tuple = (10.0,) * 6

    def __post_init__(self) -> None:
        for name, n in (("kp", 3), ("kv", 3), ("kn", 6)):
            a = np.broadcast_to(np.asarray(getattr(self, name), dtype=float), (n,))
            if not np.all(np.isfinite(a)) or np.any(a < 0):
                raise ValueError(f"Gains.{name} must be finite and >= 0, got {getattr(self, name)!r}")
            object.__setattr__(self, name, tuple(a.tolist()))
        if any(k <= 0 for k in self.kp):
            raise ValueError(f"Gains.kp must be > 0, got {self.kp!r}")

    @classmethod
    def paper(cls) -> Gains:
        """The paper's eq. (26): Kp = 150 I, Kv = 0, K_N = I (undamped error dynamics)."""
        return cls(kp=(150.0,) * 3, kv=(0.0,) * 3, kn=(1.0,) * 6)

    @classmethod
    def critically_damped(cls, kp: float = 100.0, kn: float = 10.0) -> Gains:
        """Kp = kp I, Kv = 2 sqrt(kp) I (critically damped eq. (16)), K_N = kn I."""
        return cls(kp=(kp,) * 3, kv=(2 * math.sqrt(kp),) * 3, kn=(kn,) * 6)
