"""An arm model's dimensions and the layout of its joint coordinates (:class:`ArmDims`);
:data:`PLANAR`, the planar three-section arm's. See :mod:`octarm_mj.model.arm`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["ArmDims", "MAX_N_Q", "PLANAR"]


@dataclass(frozen=True)
class ArmDims:
    """An arm model's dimensions and the layout of its joint coordinates q.

    Attributes:
        sections: number of sections.
        n_q: number of joint coordinates n (the length of q, qd and tau).
        n_task: task-space dimension m (the length of a pose x; J is (m, n)).
        axial: for each section, the index in q of its length [m]; the lengths come first
            (0, 1, ...), as the compiled step's checks of q read them.
        bending: for each section, the indices in q of its curvatures [1/m].
        task_names: the names of the pose's coordinates, in order.
    """

    sections: int
    n_q: int
    n_task: int
    axial: tuple[int, ...]
    bending: tuple[tuple[int, ...], ...]
    task_names: tuple[str, ...]

    def __post_init__(self) -> None:
        if not 0 < self.n_task <= self.n_q:
            raise ValueError(f"ArmDims needs 0 < n_task <= n_q, got {self.n_task} and {self.n_q}")
        if len(self.axial) != self.sections or len(self.bending) != self.sections:
            raise ValueError(f"ArmDims needs one axial and one bending entry per section ({self.sections})")
        if tuple(self.axial) != tuple(range(self.sections)):
            raise ValueError(
                f"ArmDims: the lengths come first in q (axial = 0..{self.sections - 1}), got {self.axial}"
            )
        idx = sorted([*self.axial, *(i for b in self.bending for i in b)])
        if idx != list(range(self.n_q)):
            raise ValueError(f"ArmDims: the axial and bending indices must cover 0..{self.n_q - 1} once each")
        if len(self.task_names) != self.n_task:
            raise ValueError(f"ArmDims needs {self.n_task} task_names, got {self.task_names!r}")

    @property
    def axial_index(self) -> np.ndarray:
        """The axial coordinates' indices (sections,), as an int array."""
        return np.array(self.axial, dtype=np.int64)

    def zeros_q(self) -> np.ndarray:
        """A zero vector of joint coordinates (n,)."""
        return np.zeros(self.n_q)


PLANAR = ArmDims(
    sections=3, n_q=6, n_task=3, axial=(0, 1, 2), bending=((3,), (4,), (5,)), task_names=("X", "Z", "psi")
)
"""The planar three-section arm: q = [s1, s2, s3, k1, k2, k3], x = [X, Z, psi]."""


MAX_N_Q = PLANAR.n_q
"""The most joint coordinates of any arm model here: the capacity the controller's
fixed-length parameter records (trajectories, sub-tasks) are sized for."""
