"""Seeded robustness sweeps on Dask: ``python -m octarm_mj.sweep --scenario grasp --samples 200``.

Episodes are drawn by a Latin hypercube (scipy.stats.qmc, seeded) over the ranges in
``RANGES``: the controller's model against the plant, per section, mass, bending
stiffness and axial stiffness each scaled by a factor in [0.8, 1.2], and the sensor SNR
in [40, 60] dB; episode i of design seed d uses noise seed i + 1 000 000 d. They run in
parallel on Dask distributed (a ``LocalCluster``, one single-threaded worker process per
core, or ``--scheduler ADDRESS``). Each episode's row is appended to ``results.csv`` as it
finishes: an interrupted sweep keeps every finished row, ``--resume`` runs the missing.
At the end: ``summary.md`` / ``summary.json`` (success rate with a 95 % Wilson interval,
how many episodes failed each success criterion, the distribution of each metric over
the episodes where it is defined, outcomes against each knob) and ``summary.png``.

Evaluation protocol (docs/robustness.md): design seed 0 is the tuning set, on which the
controller's choices were made; a rate is reported on a held-out design seed.
"""

from __future__ import annotations

import json
import math
import os
import sys
import time
from typing import Any

import numpy as np

from .cluster import close_quietly, start_local_cluster
from .sweep_store import ResultsStore, SweepError, count_rows
from .sweep_summary import summarize, wilson_interval

__all__ = [
    "DESIGNS",
    "OBJECT_RANGES",
    "RANGES",
    "draw_episodes",
    "episode_row",
    "run_sweep",
    "summarize",
    "wilson_interval",
    "main",
]

SCHEDULER_TIMEOUT_S = 5.0  # [s] to reach a --scheduler before giving up
MAX_SAMPLES = 100_000
NOISE_SEED_STRIDE = 1_000_000  # noise seed of episode i in design d: i + NOISE_SEED_STRIDE * d

# knob -> (low, high); the *_s{i} knobs are per-section scale factors of the model.
RANGES: dict[str, tuple[float, float]] = {
    **{f"mass_s{i}": (0.8, 1.2) for i in (1, 2, 3)},
    **{f"bending_s{i}": (0.8, 1.2) for i in (1, 2, 3)},
    **{f"axial_s{i}": (0.8, 1.2) for i in (1, 2, 3)},
    "snr_db": (40.0, 60.0),
}
# The object knobs (grasp planned for a cylinder the sweep places): its radius, distance and
# bearing from the arm's base (uniform over the annular sector's area), mass, friction.
OBJECT_RANGES: dict[str, tuple[float, float]] = {
    "radius_m": (0.025, 0.055),
    "range_m": (0.38, 0.58),
    "bearing_deg": (-50.0, 50.0),
    "mass_kg": (0.05, 0.30),
    "friction": (0.3, 0.8),
}
# The carry's goal: its distance from the object and its direction (world frame).
GOAL_RANGES: dict[str, tuple[float, float]] = {
    "goal_dist_m": (0.10, 0.25),
    "goal_dir_deg": (-180.0, 180.0),
}
GOAL_TRIES = 12  # directions tried (30 deg apart) until the carry's pre-checks accept the goal
DESIGNS: dict[str, dict[str, tuple[float, float]]] = {
    "mismatch": RANGES,
    "objects": OBJECT_RANGES,
    "objects+mismatch": {**OBJECT_RANGES, **RANGES},
    "carry": {**OBJECT_RANGES, **GOAL_RANGES},
}
FIELDS = [
    "episode",
    *RANGES,
    *OBJECT_RANGES,
    "object_x",
    "object_y",
    *GOAL_RANGES,
    "goal_x",
    "goal_y",
    "success",
    "reason",
    "status",
    "ran_to_end",
    "failed_criteria",
    "wrap_angle_deg",
    "wrap_inner_gap_deg",
    "wrap_touch_deg",
    "hold_test_max_displacement_m",
    "grip_min_net_force_N",
    "object_moved_before_wrap_m",
    "contact_u",
    "contact_time_s",
    "tip_rms_error_m",
    "max_penetration_m",
    "length_limit_ratio",
    "carry_path_rms_m",
    "slip_during_carry_m",
    "centre_estimate_error_m",
    "placement_error_m",
    "tilt_max_deg",
    "release_motion_m",
    "release_duration_s",
    "arm_clearance_m",
    "realtime_factor",
    "wall_s",
]


def draw_episodes(
    n: int,
    *,
    scenario: str = "grasp",
    seed: int = 0,
    segments: int = 10,
    duration: float | None = None,
    design: str = "mismatch",
) -> list[dict[str, Any]]:
    """n episode configurations (as dicts for :class:`~octarm_mj.config.EpisodeConfig`).

    ``design``: "mismatch" (the model against the plant and the SNR, the demonstration
    placement), "objects" (planned grasps of cylinders drawn over the supported region,
    exact model, 60 dB, no grip test), "objects+mismatch" (both) or "carry" (the objects
    with a goal 10-25 cm away in a drawn direction, for ``scenario="carry"``).
    """
    from scipy.stats import qmc

    if n < 1:
        raise ValueError(f"samples must be >= 1, got {n}")
    ranges = DESIGNS[design]
    keys = list(ranges)
    u = qmc.LatinHypercube(d=len(keys), seed=seed).random(n)
    lo = np.array([ranges[k][0] for k in keys])
    hi = np.array([ranges[k][1] for k in keys])
    x = lo + u * (hi - lo)
    eps = []
    for i in range(n):
        k = dict(zip(keys, x[i].tolist(), strict=True))
        cfg: dict[str, Any] = {
            "scenario": scenario,
            "seed": i + NOISE_SEED_STRIDE * seed,
            "segments": segments,
            "duration": duration,
        }
        if "mass_s1" in k:
            cfg.update(
                snr_db=k["snr_db"],
                model_mass_scale=[k["mass_s1"], k["mass_s2"], k["mass_s3"]],
                model_bending_scale=[k["bending_s1"], k["bending_s2"], k["bending_s3"]],
                model_axial_scale=[k["axial_s1"], k["axial_s2"], k["axial_s3"]],
            )
        if "radius_m" in k:
            r0, r1 = OBJECT_RANGES["range_m"]
            j = keys.index("range_m")
            k["range_m"] = float(np.sqrt(r0**2 + u[i, j] * (r1**2 - r0**2)))  # uniform in area
            b = np.radians(k["bearing_deg"])
            k["object_x"], k["object_y"] = k["range_m"] * float(np.cos(b)), k["range_m"] * float(np.sin(b))
            cfg.update(
                object_x=k["object_x"],
                object_y=k["object_y"],
                cylinder_radius=k["radius_m"],
                cylinder_mass=k["mass_kg"],
                cylinder_friction=k["friction"],
                grip_test=False,
            )
        if "goal_dist_m" in k:
            _place_goal(k, cfg)
        eps.append({"episode": i, "knobs": k, "config": cfg})
    return eps


def _place_goal(k: dict[str, Any], cfg: dict[str, Any]) -> None:
    """Put the carry's goal at the drawn distance and direction from the object; where
    the carry's pre-checks refuse it, turn the direction by 30 deg, up to GOAL_TRIES
    times (``goal_dir_deg`` records the direction used). A goal no direction makes
    feasible stays as drawn and the episode reports it infeasible."""
    from .config import EpisodeConfig
    from .scenarios.carry import check

    d, a0 = k["goal_dist_m"], k["goal_dir_deg"]

    def goal_at(a: float) -> dict[str, float]:
        r = math.radians(a)
        return {"goal_x": cfg["object_x"] + d * math.cos(r), "goal_y": cfg["object_y"] + d * math.sin(r)}

    for j in range(GOAL_TRIES):
        a = (a0 + 30.0 * j + 180.0) % 360.0 - 180.0
        g = goal_at(a)
        try:
            check(EpisodeConfig(**{**cfg, **g}))
        except ValueError:
            continue
        k.update(goal_dir_deg=a, **g)
        cfg.update(g)
        return
    g = goal_at(a0)
    k.update(g)
    cfg.update(g)


def episode_row(ep: dict[str, Any]) -> dict[str, Any]:
    """Run one drawn episode and return its results row (never raises)."""
    import octarm_mj  # noqa: F401  (sets MUJOCO_GL before mujoco in a fresh worker)

    from .scenarios.base import run_episode

    t0 = time.perf_counter()
    try:
        m = run_episode(ep["config"])
    except Exception as exc:  # noqa: BLE001 - a crash is a result too
        m = {"success": False, "reason": "crashed", "status": f"crashed: {type(exc).__name__}: {exc}"}
    row: dict[str, Any] = {"episode": ep["episode"], **ep["knobs"]}
    if "success" not in m:
        m["success"] = m.get("reason") == "ok"
    crit = m.get("criteria") or {}
    failed = [k for k, c in crit.items() if not c.get("passed")]
    m["failed_criteria"] = ";".join(failed) if m.get("ran_to_end") else ""
    for k in FIELDS:
        if k not in row:
            row[k] = m.get(k, "")
    row["wall_s"] = time.perf_counter() - t0
    return row


def run_sweep(
    eps: list[dict[str, Any]],
    out: str,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = True,
    design: dict[str, Any] | None = None,
) -> str:
    """Run the episodes on Dask, appending rows to ``out/results.csv``; returns its path.

    The folder's safety (lock, manifest, refusals, atomic rows) is
    :class:`~octarm_mj.sweep_store.ResultsStore`'s; ``design`` is what its manifest
    records (default: the episodes themselves). Raises SweepError for a sweep that must
    not start, before any episode runs.
    """
    from distributed import Client, as_completed

    store = ResultsStore(out, design or {"episodes": eps}, FIELDS, resume=resume, overwrite=overwrite)
    cluster = client = None
    try:
        done = store.done()
        todo = [e for e in eps if e["episode"] not in done]
        with open(os.path.join(out, "episodes.json"), "w") as f:
            json.dump(eps, f)
        if not todo:
            return store.path
        if progress:
            print(
                f"starting {workers or os.cpu_count() or 1} Dask workers for {len(todo)} episodes ...",
                flush=True,
            )
        if scheduler:
            try:
                client = Client(scheduler, timeout=SCHEDULER_TIMEOUT_S)
            except (OSError, TimeoutError, ValueError, TypeError) as exc:
                store.discard_if_empty("episodes.json")
                raise SweepError(
                    f"cannot reach the Dask scheduler {scheduler!r} within {SCHEDULER_TIMEOUT_S:g} s "
                    f"({type(exc).__name__})"
                ) from None
        else:
            cluster, client = start_local_cluster(workers or os.cpu_count() or 1)
        t0 = time.perf_counter()
        futures = [
            client.submit(episode_row, e, key=f"episode-{e['episode']}-{time.time_ns()}", pure=False)
            for e in todo
        ]
        for i, fut in enumerate(as_completed(futures), 1):
            row = fut.result()
            store.append(row)
            if progress:
                el = time.perf_counter() - t0
                print(
                    f"[{i}/{len(todo)}] episode {row['episode']}: {row['reason']} "
                    f"({el / i * (len(todo) - i):.0f} s left)",
                    flush=True,
                )
    finally:
        try:
            close_quietly(client, cluster)
        finally:
            store.close()
    return store.path


def main(argv: list[str] | None = None) -> int:
    from .interrupt import exit_code, interruptible
    from .run import _number, _Parser
    from .scenarios import names

    ap = _Parser(prog="python -m octarm_mj.sweep", description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--scenario", choices=names(), default="grasp", help="scenario (default grasp)")
    for flag, default, minimum, what in (
        ("--samples", 200, 1, f"episodes to draw (default 200, at most {MAX_SAMPLES})"),
        ("--seed", 0, 0, "design seed of the Latin hypercube (default 0, the tuning set; report on another)"),
        ("--segments", 10, 1, "MuJoCo segments per section N (default 10)"),
    ):
        ap.add_argument(
            flag, type=_number(flag, integer=True, minimum=minimum, strict=False), default=default, help=what
        )
    ap.add_argument(
        "--duration",
        type=_number("--duration", minimum=0),
        default=None,
        help="simulated time per episode [s] (default: the scenario's)",
    )
    ap.add_argument(
        "--design",
        choices=tuple(DESIGNS),
        default="mismatch",
        help="mismatch: model errors and noise (default); objects: planned grasps of drawn cylinders; "
        "objects+mismatch: both; carry: drawn cylinders and goals (with --scenario carry)",
    )
    ap.add_argument("--out", default=None, help="output folder (default renders/sweep_<scenario>)")
    ap.add_argument(
        "--scheduler", default=None, help="address of an existing Dask scheduler (default: a local cluster)"
    )
    ap.add_argument(
        "--workers",
        type=_number("--workers", integer=True, minimum=1, strict=False),
        default=None,
        help="local worker processes (default: one per core)",
    )
    ap.add_argument(
        "--resume", action="store_true", help="continue the sweep in --out: run only its missing episodes"
    )
    ap.add_argument(
        "--overwrite", action="store_true", help="replace the results a finished sweep left in --out"
    )
    a = ap.parse_args(argv)
    if a.samples > MAX_SAMPLES:
        ap.error(f"--samples must be <= {MAX_SAMPLES}, got {a.samples}")
    if a.resume and a.overwrite:
        ap.error("--resume and --overwrite exclude each other")
    if (a.design == "carry") != (a.scenario == "carry"):
        ap.error(
            f"--design carry goes with --scenario carry (got --design {a.design} --scenario {a.scenario})"
        )
    out = a.out if a.out is not None else os.path.join("renders", f"sweep_{a.scenario}")
    try:
        eps = draw_episodes(
            a.samples,
            scenario=a.scenario,
            seed=a.seed,
            segments=a.segments,
            duration=a.duration,
            design=a.design,
        )
        design = {
            "scenario": a.scenario,
            "samples": a.samples,
            "seed": a.seed,
            "design": a.design,
            "segments": a.segments,
            "duration": a.duration,
            "ranges": DESIGNS[a.design],
        }
        with interruptible():
            path = run_sweep(
                eps,
                out,
                scheduler=a.scheduler,
                workers=a.workers,
                resume=a.resume,
                overwrite=a.overwrite,
                design=design,
            )
    except SweepError as exc:
        ap.error(str(exc))
    except KeyboardInterrupt:
        f = os.path.join(out, "results.csv")
        print(f"sweep interrupted: {count_rows(f)} of {len(eps)} episodes are in {f}; --resume runs the rest")
        return exit_code()
    s = summarize(path, out, ranges=DESIGNS[a.design], design_seed=a.seed)
    print(
        f"{s['successes']}/{s['episodes']} succeeded ({100 * s['success_rate']:.1f} %, 95 % CI "
        f"{100 * s['wilson95'][0]:.1f}-{100 * s['wilson95'][1]:.1f} %); {out}/summary.md"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
