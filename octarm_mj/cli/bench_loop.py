"""The benchmark's loop table (``python -m octarm_mj.bench``): the default grasp's loop,
compiled stretches and step by step in Python, against the same physics replayed
open-loop through bare ``mj_step``."""

from __future__ import annotations

import time

import numpy as np

__all__ = ["loop_ratios"]


def loop_ratios(*, control_hz: tuple[float, ...] = (1000.0, 500.0)) -> list[dict]:
    """The default grasp (N = 10, no video, no checkpoints) per control rate: the loop's
    wall time against the same physics replayed open-loop (the logged controls and
    external forces through bare ``mj_step``, which reproduces the run exactly), the
    physics cost per step by phase, and the real-time factor."""
    import mujoco

    from octarm_mj.plant.mujoco import stretches as loop
    from octarm_mj.plant.mujoco.hardware import qpos_from_q
    from octarm_mj.scenarios.config import EpisodeConfig
    from octarm_mj.scenarios.grasp.design import GraspTuning
    from octarm_mj.scenarios.grasp.events import PHASES, GraspEvents
    from octarm_mj.scenarios.grasp.scenario import build_grasp_model, run_grasp
    from octarm_mj.scenarios.specs import TimingSpec

    out = []
    for hz in control_hz:
        cfg = EpisodeConfig(scenario="grasp", timing=TimingSpec(control_hz=hz))
        forces: list[np.ndarray] = []

        class Recorded(GraspEvents):
            forces: list[np.ndarray]

            def __call__(self, t, model, data, ctrl):  # type: ignore[no-untyped-def]
                ph = super().__call__(t, model, data, ctrl)
                self.forces.append(data.xfrc_applied.copy())
                return ph

        Recorded.forces = forces

        def events(model, params, tuning, cyl, c=cfg):  # type: ignore[no-untyped-def]
            return Recorded(model, params, tuning, cyl, switch_at=c.timing.switch_at, grip_test=c.grip_test)

        # The loop as it runs (compiled stretches), then step by step in Python with the
        # hook recording the external forces for the replay: the same run bit for bit.
        log, ev, _, model = run_grasp(cfg)
        make = loop.Blocks.__dict__["make"]
        loop.Blocks.make = staticmethod(lambda *a, **k: None)  # type: ignore[method-assign]
        try:
            log_py, _, _, _ = run_grasp(cfg, events=events)
        finally:
            loop.Blocks.make = make  # type: ignore[method-assign]
        _, _, _, q0, _ = build_grasp_model(cfg, GraspTuning())
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, 0)
        data.qpos[:] = qpos_from_q(model, q0, qpos=data.qpos)
        mujoco.mj_forward(model, data)
        n_sub = int(round(1.0 / hz / model.opt.timestep))
        steps = len(log.t) - 1
        per_step = np.zeros(steps)
        wall0 = time.perf_counter()
        for k in range(steps):
            t0 = time.perf_counter()
            data.ctrl[:] = log.ctrl[k]
            data.xfrc_applied[:] = forces[k]
            mujoco.mj_step(model, data, n_sub)
            per_step[k] = time.perf_counter() - t0
        replay = time.perf_counter() - wall0
        same = bool(np.array_equal(data.qpos, log.qpos[steps]) and np.array_equal(log.qpos, log_py.qpos))
        phase = log.phase[:steps]
        by_phase = {
            PHASES[i]: float(np.median(per_step[phase == i]) / n_sub * 1e6)
            for i in range(len(PHASES))
            if np.any(phase == i)
        }
        out.append(
            {
                "control_hz": hz,
                "sim_s": float(log.t[-1] - log.t[0]),
                "loop_s": log.wall_s,
                "python_loop_s": log_py.wall_s,
                "physics_in_loop_s": log.physics_s,
                "replay_s": replay,
                "replay_identical": same,
                "physics_us_by_phase": by_phase,
                "outcome": f"wrap {ev.wrap_deg:.0f} deg, hold {1e3 * ev.hold_max_disp:.2f} mm, "
                f"penetration {1e3 * ev.max_penetration:.2f} mm",
            }
        )
    return out
