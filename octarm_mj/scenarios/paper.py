"""Scenario ``paper``: the paper's Section V on the analytic model.

Phase 1 (0 - 20 s): the tip (u = 3) tracks eq. (25). The arm starts at rest, off the path
(the configuration that reaches x_d(0) with curvatures offset by ``Q0_OFFSET``: an initial
tip error of about 2.5 cm and 0.08 rad). The null-space sub-task is
:class:`~octarm_mj.control.subtasks.WeightedSubtask`: a unit-consistent (lengths weighted 100x)
redundancy resolution of x_d's velocity plus a posture drift (K = 1/s) toward q_nom, the
least-squares inverse kinematics solution of x_d(0). With the paper's plain J+ and a
Euclidean posture term the lengths swing by +-17 cm and leave their limits (measured).

Phase 2, the grasping mode (t >= 20 s): the task point jumps to the mid-point of the tip
section (u = 2.5), whose desired pose is the pose it had at the switch (a hold); gains and
structure unchanged. The sub-task g = K_g (q* - q) (clipped at ``GRASP_RATE``) has
q* = the configuration at the switch with k3 raised by ``GRASP_DK3`` [1/m]: it asks for
the section lengths and the first two curvatures to stay, and for the tip section to curl.
Projected into the null space of the u = 2.5 Jacobian (eq. (11)), the curl of the free
distal half is realised while the contact point holds (the paper's Figures 4, 7 and 8).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from octarm_mj.control.controller import Gains, TaskSpaceController
from octarm_mj.control.subtasks import CurlSubtask, WeightedSubtask
from octarm_mj.control.trajectory import HoldPose, PaperPath
from octarm_mj.model.kinematics import pose
from octarm_mj.model.params import ArmParams
from octarm_mj.plant.analytic import SimLog, simulate
from octarm_mj.scenarios.base import ScenarioResult, duration_of, gains_name, gains_of, timing
from octarm_mj.scenarios.config import EpisodeConfig
from octarm_mj.scenarios.criteria import judge
from octarm_mj.scenarios.metrics import TIP_WINDOW_S, error_stats

__all__ = ["PaperScenario", "nominal_posture", "run_paper", "paper_metrics", "run", "summary_lines"]

Q0_OFFSET = np.array([0.0, 0.0, 0.0, 0.2, -0.2, 0.3])
GRASP_DK3 = 8.0  # [1/m] extra tip curvature asked for in the grasping mode
GRASP_GAIN = 1.0  # K_g [1/s] of the curl rate
GRASP_RATE = 2.0  # clip on the curl rate [1/(m s)]
HOLD_GAIN = (2.0, 2.0, 2.0, 0.0, 0.0, 0.0)  # [1/s] keep the section lengths (Fig. 8)
POSTURE_GAIN = 1.0  # [1/s] phase-1 null-space drift toward q_nom
SWITCH_AT = 20.0  # [s] the paper's switch to the grasping mode
DEFAULT_GAINS = Gains()  # Kp = 100, Kv = 20, K_N = 10 (the paper's gains diverge: docs/controller.md)


def nominal_posture(params: ArmParams, x: np.ndarray, *, u: float = 3.0) -> np.ndarray:
    """Configuration reaching pose x (3,) at u, closest to the rest posture (least squares).

    The 3 redundant directions are fixed by a small penalty on the distance to the straight
    rest configuration (lengths weighted 10x, per metre vs per 1/m), inside the limits.
    """
    qr = params.q_rest
    w = np.array([1.0, 1.0, 1.0, 0.1, 0.1, 0.1]) * 0.05

    def res(q: np.ndarray) -> np.ndarray:
        return np.r_[10.0 * (pose(q, u) - x), w * (q - qr)]

    lo, hi = params.q_lower(), params.q_upper()
    start = np.clip(qr + np.array([0, 0, 0, 0.5, 0.5, -0.5]), lo, hi)
    sol = least_squares(res, start, bounds=(lo, hi), xtol=1e-14, ftol=1e-14, gtol=1e-14)
    err = np.linalg.norm(pose(sol.x, u)[:2] - x[:2])
    if err > 5e-3:
        raise ValueError(f"target {np.round(x, 4).tolist()} is outside the workspace (miss {err:.3f} m)")
    return sol.x


@dataclass
class PaperScenario:
    """Phase switching of the `paper` scenario (the ``on_step`` hook of simulate)."""

    params: ArmParams
    switch_at: float = 20.0
    switched: bool = False
    x_hold: np.ndarray | None = None
    q_switch: np.ndarray | None = None

    def __call__(self, t: float, q: np.ndarray, qd: np.ndarray, ctrl: TaskSpaceController) -> None:
        if self.switched or t < self.switch_at - 1e-12:
            return
        self.switched = True
        self.q_switch = q.copy()
        ctrl.set_task_point(2.5)
        self.x_hold = pose(q, 2.5)
        ctrl.trajectory = HoldPose(tuple(self.x_hold))
        k3_target = min(q[5] + GRASP_DK3, 0.95 * self.params.max_curvature[2])
        ctrl.subtask = CurlSubtask(
            2.5,
            (0, 0, 0, 0, 0, 1.0),
            k3_target,
            gain=GRASP_GAIN,
            max_rate=GRASP_RATE,
            fixed=(2,),
            hold=(tuple(q), HOLD_GAIN),
        )


def run_paper(cfg: EpisodeConfig, *, progress: bool = False) -> tuple[SimLog, PaperScenario]:
    """Simulate the paper's two phases for ``cfg``; returns the log and the scenario state.

    ``cfg.plant.arm`` is the plant; the controller uses ``cfg.model_params()`` and, if
    ``cfg.controller.observer_gain`` > 0, a momentum disturbance observer (not in the paper).
    """
    p = cfg.plant.arm
    xd0 = PaperPath()(0.0)[0]
    q_nom = nominal_posture(p, xd0)
    q0 = q_nom + Q0_OFFSET
    ctrl = TaskSpaceController(
        cfg.model_params(),
        gains_of(cfg, DEFAULT_GAINS),
        PaperPath(),
        WeightedSubtask(PaperPath(), 3.0, q_nom, gain=POSTURE_GAIN),
        observer=cfg.observer(),
    )
    scen = PaperScenario(p, switch_at=cfg.timing.switch_at if cfg.timing.switch_at is not None else SWITCH_AT)
    duration = duration_of(cfg)
    assert duration is not None
    log = simulate(
        p,
        ctrl,
        q0,
        duration=duration,
        dt=timing(cfg).control_dt,
        snr_db=cfg.noise.snr_db,
        seed=cfg.seed,
        on_step=scen,
        progress=progress,
    )
    log.extra["n_singular"] = ctrl.n_singular
    return log, scen


def run(cfg: EpisodeConfig, *, out: str | None = None, video: bool = False, progress: bool = False):
    """The registry's entry: simulate ``cfg`` and measure it (``out`` and ``video`` unused)."""
    log, scen = run_paper(cfg, progress=progress)
    gains = gains_of(cfg, DEFAULT_GAINS)
    m = paper_metrics(
        log, scen, gains=gains, seed=cfg.seed, snr_db=cfg.noise.snr_db, duration=duration_of(cfg)
    )
    return ScenarioResult(m, log, figures=lambda o: figures(o, log, scen))


def paper_metrics(
    log: SimLog,
    scen: PaperScenario,
    *,
    gains: Gains,
    seed: int,
    snr_db: float | None,
    duration: float | None,
) -> dict[str, Any]:
    """Tracking, grasping-mode and input metrics, of the true positions (not the noisy
    estimates): tip RMS / max error over 5 s to the switch, the error at the switch, the
    drift of the u = 2.5 point after it, the curl of k3, limit margins, peak inputs.

    ``success``: the run stayed finite and in range (status "ok") and every metric it
    reports is finite; otherwise ``reason`` names what failed.
    """
    t = log.t
    w = (t >= TIP_WINDOW_S) & (t <= scen.switch_at)
    en = np.linalg.norm(log.e_true[:, :2], axis=1)
    k20 = int(np.argmin(np.abs(t - scen.switch_at)))
    # Metrics of the grasping mode exist only for a run planned past the switch (None
    # otherwise); a planned one that stopped early (diverged) fails on its status.
    planned_switch = duration is None or duration > scen.switch_at
    drift: float | None = None
    if planned_switch:
        drift = float("nan")
        if scen.switched and t[-1] > scen.switch_at:
            p2 = t >= scen.switch_at
            drift = float(np.max(np.linalg.norm(log.x_mid[p2, :2] - log.x_mid[k20, :2], axis=1)))
    at_switch = len(t) > 0 and abs(t[k20] - scen.switch_at) < 1e-6
    sim_t = float(t[-1]) if len(t) else 0.0
    m: dict[str, Any] = {
        "scenario": "paper",
        "status": log.status,
        "message": log.message,
        "gains": gains_name(gains),
        "kp": list(gains.kp),
        "kv": list(gains.kv),
        "kn": list(gains.kn),
        "seed": seed,
        "snr_db": snr_db,
        "duration_s": duration,
        "switch_at_s": scen.switch_at,
        "simulated_s": sim_t,
        "wall_s": log.wall_s,
        "realtime_factor": sim_t / log.wall_s if log.wall_s > 0 else float("nan"),
        **error_stats(en, w),
        "tip_error_at_switch_m": float(en[k20]) if at_switch else None,
        "psi_rms_error_rad": float(np.sqrt(np.mean(log.e_true[w, 2] ** 2))) if w.any() else float("nan"),
        "grasp_point_drift_m": drift,
        "k3_at_switch": float(log.q[k20, 5]) if scen.switched else None,
        "k3_final": float(log.q[-1, 5]),
        "lengths_change_after_switch_m": (
            float(np.max(np.abs(log.q[t >= scen.switch_at, :3] - log.q[k20, :3]))) if scen.switched else None
        ),
        "e_N_final": float(np.linalg.norm(log.e_N[-1])),
        "peak_tau": float(np.max(np.abs(log.tau))),
        "peak_tau_per_input": np.max(np.abs(log.tau), axis=0).tolist(),
        "n_singular_steps": int(log.singular.sum()),
        "min_limit_margin": _limit_margin(log.q, scen.params),
    }
    keys = ("tip_rms_error_m", "tip_max_error_m", "psi_rms_error_rad", "grasp_point_drift_m", "k3_final")
    judge(
        m,
        ended=log.status == "ok" and bool(w.any()),
        end_reason=(
            log.status if log.status != "ok" else f"run shorter than the {TIP_WINDOW_S:g} s error window"
        ),
        required={k: m[k] for k in keys if m[k] is not None},
        criteria=[],
    )
    return m


def _limit_margin(q: np.ndarray, p: ArmParams) -> dict[str, float]:
    """Smallest distance to the length [m] and curvature [1/m] limits (negative = violated)."""
    s, k = q[:, :3], q[:, 3:]
    ms = np.minimum(s - np.asarray(p.min_length), np.asarray(p.max_length) - s)
    mk = np.asarray(p.max_curvature) - np.abs(k)
    return {"length_m": float(ms.min()), "curvature_1_per_m": float(mk.min())}


def figures(out: str, log: SimLog, scen: PaperScenario) -> list[str]:
    """The paper's Figures 3-8 and backbone snapshots into ``out``."""
    from octarm_mj.render import plots

    files = plots.paper_figures(out, log, t_switch=scen.switch_at)
    t_end = float(log.t[-1])
    times = [0.0, 5.0, 12.0, min(20.0, t_end), 25.0, 30.0, 40.0]
    files.append(
        plots.arm_shapes(
            os.path.join(out, "arm_shapes.png"),
            log.q,
            log.t,
            times=[x for x in times if x <= t_end + 1e-9],
            target=np.array([PaperPath()(tt)[0] for tt in np.linspace(0.0, 12.0, 100)]),
            title="paper scenario: backbone snapshots",
        )
    )
    return files


def summary_lines(m: dict[str, Any], out: str) -> list[str]:
    """What the command line prints after a paper run."""
    from octarm_mj.scenarios.metrics import fmt_mm

    return [
        f"  tip RMS error 5-{m['switch_at_s']:g} s: {fmt_mm(m['tip_rms_error_m'], 3)}, "
        f"max {fmt_mm(m['tip_max_error_m'], 3)}",
        f"  grasp-point drift after the switch: {fmt_mm(m['grasp_point_drift_m'], 3)}",
    ]
