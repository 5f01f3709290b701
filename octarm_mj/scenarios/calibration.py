"""Stiffness calibration before a task: identify the arm's stiffness in free space.

A planned grasp may start strongly bent (several J of bending energy). The online
identification (:mod:`octarm_mj.control.adaptation`) starts from a model believed softer than
the plant (``AdaptationGains.prior``, 0.8), and in a bent pose the missing fraction of
the elastic force is a large load: before the estimate converges, it throws the MuJoCo
arm off its path, into the object it is about to grasp. :func:`calibrate_stiffness`
runs the identification first, on the arm alone (the object not yet on the table): the
arm moves from rest to the task's start configuration along a minimum-jerk path in
configuration space under the same controller and noise, holds there, and the estimate
it ends with starts the task (:meth:`StiffnessAdaptation.start_from`).

Only the directions the move excites are identified: the bending of a section that stays
straight (e.g. the tip section of a planned start, k3 = 0) keeps the prior. A grasp
therefore calibrates on the way through its touching configuration (``via``): a start
that barely bends a section its approach then bends strongly would otherwise leave that
section's estimate at the prior, and the approach, short of that bending moment, lags
its planned path in the null space (the lengths drifting by several cm to keep the task
point on its path) into a wrap that starts from the wrong shape.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any

import mujoco
import numpy as np

__all__ = ["Calibration", "calibrate_stiffness"]


@dataclass(frozen=True)
class Calibration:
    """Result of :func:`calibrate_stiffness`.

    Attributes:
        rho: (2, 3) stiffness estimate relative to the model, rows (EI/L0, K_a), per
            section [-].
        status: how the calibration run ended ("ok", or the loop's status).
        sim_s: simulated time [s]. wall_s: its wall time [s].
    """

    rho: np.ndarray
    status: str
    sim_s: float
    wall_s: float

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready form (for ``metrics.json``), without the wall time."""
        return {
            "bending": self.rho[0].tolist(),
            "axial": self.rho[1].tolist(),
            "status": self.status,
            "sim_s": self.sim_s,
        }


def calibrate_stiffness(
    cfg: Any,
    q_target: np.ndarray,
    *,
    gains: Any,
    mass_prior: float | tuple = 1.0,
    posture_gain: float = 30.0,
    move_s: float = 2.0,
    hold_s: float = 3.0,
    rate: float | None = None,
    via: np.ndarray | None = None,
    via_hold_s: float = 1.5,
    via_move_s: float = 1.5,
) -> Calibration:
    """Identify the stiffness of ``cfg``'s MuJoCo arm on a free move from rest to
    ``q_target`` (6,) [m, m, m, 1/m, 1/m, 1/m].

    Args:
        cfg: the episode (:class:`~octarm_mj.scenarios.config.EpisodeConfig`): plant, model, N,
            timing, noise (seeded from ``cfg.seed``, offset so the task's noise differs).
        gains: the task-space law's :class:`~octarm_mj.control.gains.Gains`.
        mass_prior: factor on the model's masses, as in the task [-].
        posture_gain: gain [1/s] of the null-space configuration-path sub-task.
        move_s: duration of the move [s]. hold_s: time held at ``q_target`` [s].
        rate: the identification's rate gamma [1/s] during the calibration (default
            ``CALIBRATION_RATE``; the task's own rate is unchanged).
        via: a configuration (6,) visited on the way: rest -> ``via`` in ``move_s``,
            held ``via_hold_s`` [s], then -> ``q_target`` in ``via_move_s`` [s] and held
            ``hold_s``. A grasp passes its touching configuration, so that the bends its
            approach will make are identified too, not only those of its start.

    Returns a :class:`Calibration` whose ``rho`` is the identification's estimate at the end.
    """
    from octarm_mj.control.trajectory import ConfigPath
    from octarm_mj.plant.mujoco.loop import run_mujoco
    from octarm_mj.scenarios.base import path_controller, timing

    ad = cfg.adaptation_gains()
    if ad is None:
        raise ValueError("calibrate_stiffness needs the stiffness identification on (controller.adaptation)")
    if not (move_s > 0 and hold_s >= 0 and via_move_s > 0 and via_hold_s >= 0):
        raise ValueError(
            f"need move_s, via_move_s > 0 and hold_s, via_hold_s >= 0, got {move_s!r}, "
            f"{via_move_s!r}, {hold_s!r}, {via_hold_s!r}"
        )
    ad = replace(ad, rate=CALIBRATION_RATE if rate is None else rate)
    t0 = time.perf_counter()
    tm = timing(cfg)
    model, data = _arm_at_rest(cfg, tm.timestep)
    q_rest = cfg.plant.arm.q_rest  # the arm at rest: its own (the plant's) rest shape
    q_goal = tuple(np.asarray(q_target, float))
    first = q_goal if via is None else tuple(np.asarray(via, float))
    path = ConfigPath(tuple(q_rest), first, 0.0, move_s)
    ctrl = path_controller(cfg, gains, path, mass_prior=mass_prior, posture_gain=posture_gain, adaptation=ad)
    duration, on_step = move_s + hold_s, None
    if via is not None:
        t_switch = move_s + via_hold_s
        duration = t_switch + via_move_s + hold_s
        leg = ConfigPath(first, q_goal, t_switch, via_move_s)
        on_step = _SecondLeg(leg, t_switch - 1e-9, posture_gain)

    log = run_mujoco(
        model,
        data,
        ctrl,
        duration=duration,
        on_step=on_step,
        control_dt=tm.control_dt,
        delay_steps=tm.delay_steps,
        snr_db=cfg.noise.snr_db,
        seed=cfg.seed + CALIBRATION_SEED_OFFSET,
    )
    assert ctrl.adaptation is not None
    return Calibration(
        rho=ctrl.adaptation.rho.copy(),
        status=log.status,
        sim_s=float(log.t[-1]) if len(log.t) else 0.0,
        wall_s=time.perf_counter() - t0,
    )


def _arm_at_rest(cfg: Any, timestep: float) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """The MuJoCo arm of ``cfg`` alone (no scene) at the plant's rest shape."""
    from octarm_mj.plant.mujoco.hardware import qpos_from_q
    from octarm_mj.plant.mujoco.mjcf import build_mjcf

    xml = build_mjcf(
        cfg.plant.arm,
        cfg.plant.segments,
        "arm",
        timestep=timestep,
        limit_timeconst=cfg.plant.joint_limit_timeconst,
    )
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    data.qpos[:] = qpos_from_q(model, cfg.plant.arm.q_rest, qpos=data.qpos)
    mujoco.mj_forward(model, data)
    return model, data


class _SecondLeg:
    """The calibration's ``on_step`` hook: at ``t_switch`` [s] the controller takes the
    second leg of its path; quiet before and after (:class:`~octarm_mj.plant.mujoco.stretches.QuietHook`)."""

    def __init__(self, leg: Any, t_switch: float, posture_gain: float) -> None:
        self.leg, self.t_switch, self.posture_gain = leg, t_switch, posture_gain

    def __call__(self, t: float, model: Any, data: Any, c: Any) -> None:
        if c.trajectory is not self.leg and t >= self.t_switch:
            from octarm_mj.scenarios.base import follow_path

            follow_path(c, self.leg, posture_gain=self.posture_gain)

    def quiet_until(self, t: float) -> float:
        return self.t_switch if t < self.t_switch else math.inf


CALIBRATION_SEED_OFFSET = 7919  # noise seed of the calibration run: the task's + this
# The calibration's identification rate [1/s], below the task's (15 1/s): in strongly bent
# starts (|k2| near 10 1/m) the MuJoCo chain's departure from constant curvature reaches
# the residual, and at 15 1/s the estimates there run to their bounds (0.5 or 1.5 with an
# exact model); at 3 1/s over a 3 s hold they settle (docs/planner.md).
CALIBRATION_RATE = 3.0
