"""The MuJoCo loop's record: :class:`MjLog`, one row per control step (allocated by
:func:`log_arrays`), MuJoCo's warning counters by name (:func:`mujoco_warnings`) and what
in them ends a run (:func:`step_trouble`)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import mujoco
import numpy as np

from octarm_mj.model.dims import ArmDims
from octarm_mj.plant.common import save_log
from octarm_mj.util.validation import all_finite

__all__ = ["LOG_COLUMNS", "MjLog", "log_arrays", "mujoco_warnings", "step_trouble"]

# MjLog's arrays with one row per control step that the loop's compiled stretches write.
LOG_COLUMNS = (
    "qpos",
    "qvel",
    "ctrl",
    "q_hat",
    "qd_hat",
    "q_meas",
    "tau",
    "x",
    "x_d",
    "e",
    "e_N",
    "x_mj",
    "u",
    "singular",
)


def mujoco_warnings(data: mujoco.MjData) -> dict[str, int]:
    """Non-zero MuJoCo warning counters by name."""
    out = {}
    for i in range(len(data.warning)):
        n = int(data.warning[i].number)
        if n:
            out[mujoco.mjtWarning(i).name] = n
    return out


@dataclass
class MjLog:
    """Time series of one MuJoCo run, one row per control step.

    Attributes:
        t: (n,) [s]. qpos, qvel: (n, nq), (n, nv) MuJoCo state. ctrl: (n, nu) motor controls
        [N, N m]. q_hat, qd_hat: (n, n_q) estimator (noise-free); q_meas: (n, n_q) what the
        controller saw. tau: (n, n_q). x, x_d, e: (n, n_task) the controller's task point pose,
        desired pose, error. x_mj: (n, n_task) MuJoCo's pose of the task point. u: (n,) task
        point. e_N: (n, n_q). singular: (n,) bool. phase: (n,) int (scenario-defined).
        status, message, wall_s, warnings: how it ended. physics_s: wall time [s] spent in
        ``mj_step`` (so wall_s / physics_s is the loop's cost over its own physics).
    """

    t: np.ndarray
    qpos: np.ndarray
    qvel: np.ndarray
    ctrl: np.ndarray
    q_hat: np.ndarray
    qd_hat: np.ndarray
    q_meas: np.ndarray
    tau: np.ndarray
    x: np.ndarray
    x_d: np.ndarray
    e: np.ndarray
    x_mj: np.ndarray
    u: np.ndarray
    e_N: np.ndarray
    singular: np.ndarray
    phase: np.ndarray
    status: str = "ok"
    message: str = ""
    wall_s: float = 0.0
    physics_s: float = 0.0
    warnings: dict[str, int] = field(default_factory=dict)
    extra: dict[str, Any] = field(default_factory=dict)

    def save(self, path: str, *, compressed: bool = True) -> None:
        """Write every array (plus ``time``, status and message) to an ``.npz`` file."""
        save_log(self, path, compressed=compressed, time=self.t)


def log_arrays(model: mujoco.MjModel, n: int, dims: ArmDims) -> dict[str, np.ndarray]:
    """The log's n + 1 rows of each array, NaN until written; the arm's joint-space
    columns are ``dims.n_q`` wide, its task-space ones ``dims.n_task``."""
    L: dict[str, np.ndarray] = {
        "qpos": np.full((n + 1, model.nq), np.nan),
        "qvel": np.full((n + 1, model.nv), np.nan),
        "ctrl": np.full((n + 1, model.nu), np.nan),
    }
    for kq in ("q_hat", "qd_hat", "q_meas", "tau", "e_N"):
        L[kq] = np.full((n + 1, dims.n_q), np.nan)
    for kx in ("x", "x_d", "e", "x_mj"):
        L[kx] = np.full((n + 1, dims.n_task), np.nan)
    return L


def step_trouble(
    data: mujoco.MjData, base: dict[int, int], texts: list[str], r: int, t_row: float, t_expect: float
) -> str | None:
    """Why the physics step after row r (at MuJoCo time t_row [s], expected to end at
    t_expect) ends a run, or None: a warning counter above ``base`` (the run's start;
    ``texts`` MuJoCo's warning texts) or a non-finite state. MuJoCo resets the state
    (time too) on a bad acceleration; the counters are read every 50 steps and at any sign
    of trouble (they are slow to read)."""
    reset = abs(data.time - t_expect) > 1e-6
    new_warn = {}
    if reset or r % 50 == 0:
        new_warn = {
            mujoco.mjtWarning(i).name: int(data.warning[i].number) - base[i]
            for i in range(len(data.warning))
            if int(data.warning[i].number) > base[i]
        }
    if new_warn or reset:
        # (MuJoCo has reset data.time on a bad acceleration: report the row's time.)
        msg = f"t={t_row:.4f} s: MuJoCo warning {new_warn or 'state reset'}"
        if texts:
            msg += f" ({texts[-1].split('. The simulation')[0]})"
        return msg
    if not (all_finite(data.qpos) and all_finite(data.qvel)):
        return f"t={data.time:.4f} s: non-finite state"
    return None
