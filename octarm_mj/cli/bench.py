"""Benchmark: ``python -m octarm_mj.bench [--quick]`` (docs/performance.md).

Medians over repeated ``timeit`` batches (first calls of compiled kernels excluded) of the
analytic model, the controller step and the MuJoCo steps; the grasp's real-time factor for
N = 5-40; its loop against the same physics replayed open-loop; video and sweep costs."""

from __future__ import annotations

import argparse
import platform
import time
import timeit
from typing import Any

import numpy as np

from octarm_mj.cli.bench_loop import loop_ratios
from octarm_mj.control.adaptation import AdaptationGains
from octarm_mj.control.controller import Gains, TaskSpaceController
from octarm_mj.control.law import law_kernel as _law
from octarm_mj.control.observer import ObserverGains
from octarm_mj.control.subtasks import CurlSubtask, WeightedSubtask, ZeroSubtask
from octarm_mj.control.trajectory import ConfigPath, HoldPose, PaperPath
from octarm_mj.model.dynamics import GAUSS_NODES, GAUSS_WEIGHTS, coriolis, dynamics_terms, mass_matrix
from octarm_mj.model.kinematics import jacobian, pose
from octarm_mj.model.params import ArmParams
from octarm_mj.plant.analytic import rk4_step


def _median_us(fn, number: int = 2000, repeat: int = 7) -> float:
    fn()
    return float(np.median(timeit.repeat(fn, number=number, repeat=repeat)) / number * 1e6)


def analytic_table() -> list[tuple[str, float]]:
    from octarm_mj.planning.planner import GraspObject, plan_grasp

    p = ArmParams()
    q = np.array([0.28, 0.24, 0.25, 0.7, -0.3, -0.5])
    qd = np.array([0.01, -0.02, 0.03, 0.3, -0.2, 0.5])
    tau = np.zeros(6)
    info = np.zeros(23)
    obs = np.zeros(18)
    z3 = np.zeros(3)
    kp, kv, kn = np.full(3, 100.0), np.full(3, 20.0), np.full(6, 10.0)
    rows = [
        ("pose(q, 3.0)", _median_us(lambda: pose(q, 3.0))),
        ("jacobian(q, 3.0)", _median_us(lambda: jacobian(q, 3.0))),
        ("mass_matrix(p, q)", _median_us(lambda: mass_matrix(p, q))),
        ("coriolis(p, q, qd)", _median_us(lambda: coriolis(p, q, qd))),
        ("dynamics_terms (M, V, G, B, E, D)", _median_us(lambda: dynamics_terms(p, q, qd))),
        (
            "control law kernel only (eqs. 9-11 + model terms)",
            _median_us(
                lambda: _law(
                    p.arrays,
                    p.gravity_array,
                    GAUSS_NODES,
                    GAUSS_WEIGHTS,
                    q,
                    qd,
                    2,
                    1.0,
                    z3,
                    z3,
                    z3,
                    kp,
                    kv,
                    kn,
                    qd,
                    qd,
                    0.02,
                    0.05,
                    True,
                    True,
                    np.ones(6),
                    tau,
                    info,
                    obs,
                )
            ),
        ),
        (
            "rk4_step of the analytic plant (4 model evaluations)",
            _median_us(lambda: rk4_step(p, q, qd, tau, 1e-3)),
        ),
        (
            "plan_grasp, R 40 mm at (0.50, 0.10) m, both sides (planner)",
            _median_us(lambda: plan_grasp(p, GraspObject(0.50, 0.10, 0.04)), number=3, repeat=5),
        ),
    ]
    return rows


def _controllers(p: ArmParams, q: np.ndarray) -> dict[str, Any]:
    """Controllers for :func:`torque_table`, by name: builders of fresh instances."""
    x_hold = tuple(pose(q, 2.1))
    path = ConfigPath(tuple(q), tuple(q + [0.01, 0.0, 0.0, 0.2, 0.2, 0.5]), 0.0, 10.0)
    curl = (2.1, (0, 0, 0, 0, 0, 1.0), 8.0)

    def hold() -> TaskSpaceController:
        c = TaskSpaceController(
            p, Gains(), HoldPose(x_hold), CurlSubtask(*curl, fixed=(2,), hold=(q, 2.0)), u=2.1,
            adaptation=AdaptationGains(),
        )  # fmt: skip
        c.set_integral(1.0, limit=0.05, measured=True)
        return c

    return {
        "g = 0": lambda: TaskSpaceController(p, Gains(), PaperPath(), ZeroSubtask()),
        "WeightedSubtask (the paper and tip scenarios)": lambda: TaskSpaceController(
            p, Gains(), PaperPath(), WeightedSubtask(PaperPath(), 3.0, q)
        ),
        "WeightedSubtask + momentum observer": lambda: TaskSpaceController(
            p, Gains(), PaperPath(), WeightedSubtask(PaperPath(), 3.0, q), observer=ObserverGains(100.0)
        ),
        "ConfigPath + WeightedSubtask + identification (the grasp's approach)": lambda: TaskSpaceController(
            p, Gains(), path, WeightedSubtask(path, 3.0, path), adaptation=AdaptationGains()
        ),
        "HoldPose + CurlSubtask + identification + integral (the grasp's hold)": hold,
    }


def torque_table(*, number: int = 1000, repeat: int = 9) -> list[tuple[str, float, float]]:
    """(controller, compiled torque() us, Python-path torque() us) per call: medians of
    ``repeat`` batches of ``number`` calls, the two paths' batches alternating, each on
    its own controller from the same state (the ratio is what this machine's noise
    leaves alone)."""
    p = ArmParams()
    q = np.array([0.28, 0.24, 0.25, 0.7, -0.3, -0.5])
    qd = np.array([0.01, -0.02, 0.03, 0.3, -0.2, 0.5])
    out = []
    for name, make in _controllers(p, q).items():
        steps = []
        for compiled in (True, False):
            c = make()
            c.compiled = compiled
            clock = [0.0]

            def step(c: TaskSpaceController = c, clock: list[float] = clock) -> None:
                clock[0] += 1e-3
                c.torque(clock[0], q, qd)

            step()
            steps.append(step)
        t: list[list[float]] = [[], []]
        for _ in range(repeat):
            for i, fn in enumerate(steps):
                t[i].append(timeit.timeit(fn, number=number) / number * 1e6)
        out.append((name, float(np.median(t[0])), float(np.median(t[1]))))
    return out


def mujoco_table(segments=(5, 10, 20, 40), *, quick: bool = False) -> list[dict]:
    import mujoco

    from octarm_mj.plant.common import awgn
    from octarm_mj.plant.mujoco.hardware import ctrl_from_tau, estimate
    from octarm_mj.plant.mujoco.plant_io import PlantIO
    from octarm_mj.scenarios.config import EpisodeConfig
    from octarm_mj.scenarios.grasp.design import GraspTuning
    from octarm_mj.scenarios.grasp.scenario import build_grasp_model, run_grasp
    from octarm_mj.scenarios.specs import PlantSpec

    out = []
    for n in segments:
        p = ArmParams()
        _, model, _, q0, _ = build_grasp_model(EpisodeConfig(plant=PlantSpec(segments=n)), GraspTuning())
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, 0)
        from octarm_mj.plant.mujoco.hardware import qpos_from_q

        data.qpos[:] = qpos_from_q(model, q0, qpos=data.qpos)
        mujoco.mj_forward(model, data)
        phys = _median_us(lambda m=model, d=data: mujoco.mj_step(m, d), number=200, repeat=5)
        ctrl = TaskSpaceController(p, Gains(), PaperPath(), WeightedSubtask(PaperPath(), 3.0, q0))

        rng = np.random.default_rng(0)
        io = PlantIO(model, snr_db=60.0, seed=0)

        lim = model.actuator_ctrlrange[:6].T.copy()

        def python_step(m=model, d=data, c=ctrl, g=rng, lim=lim) -> None:  # the public functions
            qh, qdh = estimate(m, d)
            tau = c.torque(0.1, awgn(qh, 60.0, g, groups=2), awgn(qdh, 60.0, g, groups=2))
            d.ctrl[:6] = np.clip(ctrl_from_tau(qh, tau), lim[0], lim[1])

        def loop_step(d=data, c=ctrl, io=io) -> None:  # what run_mujoco does
            io.sense(d)
            d.ctrl[:6] = io.actuate(c.torque(0.1, io.qm, io.qdm))

        cstep = _median_us(python_step, number=500, repeat=5)
        lstep = _median_us(loop_step, number=500, repeat=5)
        row = {
            "N": n,
            "nv": model.nv,
            "physics_step_us (free arm)": phys,
            "control_step_us": cstep,
            "loop_control_step_us": lstep,
        }
        if not quick or n <= 10:
            t0 = time.perf_counter()
            log, ev, _, _ = run_grasp(EpisodeConfig(plant=PlantSpec(segments=n)))
            row["grasp_sim_s"] = float(log.t[-1])
            row["grasp_wall_s"] = time.perf_counter() - t0
            row["grasp_rtf"] = row["grasp_sim_s"] / log.wall_s
            row["grasp_outcome"] = (
                f"wrap {ev.wrap_deg:.0f} deg, hold {1e3 * ev.hold_max_disp:.1f} mm"
                if ev.phase >= 2
                else f"phase {ev.phase} ({log.status})"
            )
        out.append(row)
    return out


def video_cost(frames: int = 60) -> float:
    """Seconds of rendering (in this process, EGL/OSMesa, with overlay and encoding) per
    simulated second of a 30 fps grasp video."""
    import tempfile

    import mujoco

    from octarm_mj.render.video import VideoRecorder
    from octarm_mj.scenarios.config import EpisodeConfig
    from octarm_mj.scenarios.grasp.design import GraspTuning
    from octarm_mj.scenarios.grasp.scenario import build_grasp_model

    _, model, _, _, _ = build_grasp_model(EpisodeConfig(scenario="grasp"), GraspTuning())
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with tempfile.TemporaryDirectory() as tmp:
        rec = VideoRecorder(f"{tmp}/v.mp4", background=False)
        rec.add_frame(model, data, ["t"])  # renderer and encoder start-up, not timed
        t0 = time.perf_counter()
        for i in range(frames):
            data.time = i / 30
            rec.add_frame(model, data, [f"t = {data.time:5.2f} s", "phase: bench"])
        rec.close()
        per_frame = (time.perf_counter() - t0) / frames
    return 30 * per_frame


def sweep_throughput(n: int = 8, *, scenario: str = "grasp", workers: int = 2) -> dict[str, float]:
    """Episodes per minute of a small sweep, serially and through Dask (LocalCluster)."""
    import tempfile

    from octarm_mj.sweep import draw_episodes, episode_row, run_sweep

    eps = draw_episodes(n, scenario=scenario, seed=123)
    t0 = time.perf_counter()
    for e in eps:
        episode_row(e)
    serial = time.perf_counter() - t0
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run_sweep(eps, tmp, workers=workers, progress=False)
        dask = time.perf_counter() - t0
    return {
        "episodes": n,
        "serial_per_min": 60 * n / serial,
        "dask_per_min": 60 * n / dask,
        "workers": workers,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m octarm_mj.bench", description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="grasp runs only for N <= 10")
    ap.add_argument("--no-mujoco", action="store_true", help="analytic model only")
    ap.add_argument(
        "--sweep",
        type=int,
        default=0,
        metavar="N",
        help="also time an N-episode grasp sweep, serial against Dask (2 workers)",
    )
    a = ap.parse_args(argv)
    print(
        f"# octarm_mj benchmark, {time.strftime('%Y-%m-%d')}, {platform.processor() or platform.machine()}, "
        f"python {platform.python_version()}"
    )
    print("\n| analytic model / controller | median us per call |\n|---|---|")
    for name, us in analytic_table():
        print(f"| {name} | {us:.1f} |")
    print("\n| torque() step | compiled [us] | given from Python [us] | ratio |\n|---|---|---|---|")
    for name, fast, slow in torque_table():
        print(f"| {name} | {fast:.1f} | {slow:.1f} | {slow / fast:.2f} |", flush=True)
    if not a.no_mujoco:
        print(
            "\n| N | nv | physics step [us] | control step, public functions [us] | "
            "control step, loop kernels [us] | grasp RTF (no video) | grasp outcome |"
        )
        print("|---|---|---|---|---|---|---|")
        for r in mujoco_table(quick=a.quick):
            print(
                f"| {r['N']} | {r['nv']} | {r['physics_step_us (free arm)']:.0f} | "
                f"{r['control_step_us']:.0f} | {r['loop_control_step_us']:.0f} | "
                f"{r.get('grasp_rtf', float('nan')):.2f} | "
                f"{r.get('grasp_outcome', 'not run (--quick)')} |",
                flush=True,
            )
        print(
            "\n| control rate | loop / open-loop replay | Python loop / replay | loop / physics in the "
            "loop | physics us per 1 ms step: approach (free), wrap, hold test, grip test | grasp RTF "
            "| outcome |"
        )
        print("|---|---|---|---|---|---|---|")
        for r in loop_ratios():
            ph = r["physics_us_by_phase"]
            cells = ", ".join(
                f"{ph[k]:.0f}" for k in ("approach", "wrap", "hold test", "grip test") if k in ph
            )
            same = "" if r["replay_identical"] else " (replay differs!)"
            print(
                f"| {r['control_hz']:.0f} Hz | {r['loop_s'] / r['replay_s']:.2f}{same} | "
                f"{r['python_loop_s'] / r['replay_s']:.2f} | {r['loop_s'] / r['physics_in_loop_s']:.2f} | "
                f"{cells} | {r['sim_s'] / r['loop_s']:.2f} | "
                f"{r['outcome']} |",
                flush=True,
            )
        print(f"\nvideo: {video_cost():.2f} s of rendering per simulated second (30 fps, 640x480, one core)")
    if a.sweep:
        r = sweep_throughput(a.sweep)
        print(
            f"\nsweep of {r['episodes']} grasp episodes: {r['serial_per_min']:.1f} episodes/min serial, "
            f"{r['dask_per_min']:.1f} episodes/min on Dask ({r['workers']} workers, incl. cluster start)"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
