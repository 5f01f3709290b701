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

import os
import sys
from typing import Any

from octarm_mj.cli.parser import Parser, add_max_wall, number
from octarm_mj.sweep.design import DESIGNS, MAX_SAMPLES, draw_episodes
from octarm_mj.sweep.runner import run_sweep
from octarm_mj.sweep.store import SweepError, count_rows
from octarm_mj.sweep.summary import summarize

__all__ = ["build_parser", "main"]


def build_parser() -> Parser:
    """The sweep's parser (its errors: one line, exit 2)."""
    from octarm_mj.scenarios import names

    ap = Parser(prog="python -m octarm_mj.sweep", description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--scenario", choices=names(), default="grasp", help="scenario (default grasp)")
    for flag, default, minimum, what in (
        ("--samples", 200, 1, f"episodes to draw (default 200, at most {MAX_SAMPLES})"),
        ("--seed", 0, 0, "design seed of the Latin hypercube (default 0, the tuning set; report on another)"),
        ("--segments", 10, 1, "MuJoCo segments per section N (default 10)"),
    ):
        ap.add_argument(
            flag, type=number(flag, integer=True, minimum=minimum, strict=False), default=default, help=what
        )
    ap.add_argument(
        "--duration",
        type=number("--duration", minimum=0),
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
        type=number("--workers", integer=True, minimum=1, strict=False),
        default=None,
        help="local worker processes (default: one per core)",
    )
    ap.add_argument(
        "--resume", action="store_true", help="continue the sweep in --out: run only its missing episodes"
    )
    ap.add_argument(
        "--overwrite", action="store_true", help="replace the results a finished sweep left in --out"
    )
    add_max_wall(ap, "each episode's simulation")
    return ap


def main(argv: list[str] | None = None) -> int:
    from octarm_mj.util.interrupt import exit_code, interruptible

    ap = build_parser()
    a = ap.parse_args(argv)
    with interruptible():  # (a signal before the episodes are drawn ends the sweep too)
        try:
            return _main(ap, a)
        except KeyboardInterrupt:
            print("sweep interrupted before any episode ran")
            return exit_code()


def _main(ap: Parser, a: Any) -> int:
    from octarm_mj.util.interrupt import exit_code, interruptible, last_signal

    if a.samples > MAX_SAMPLES:
        ap.error(f"--samples must be <= {MAX_SAMPLES}, got {a.samples}")
    if a.resume and a.overwrite:
        ap.error("--resume and --overwrite exclude each other")
    if (a.design == "carry") != (a.scenario == "carry"):
        ap.error(
            f"--design carry goes with --scenario carry (got --design {a.design} --scenario {a.scenario})"
        )
    out = a.out if a.out is not None else os.path.join("renders", f"sweep_{a.scenario}")
    eps: list = []
    try:
        with interruptible():
            eps = _episodes(ap, a)
            path = run_sweep(
                eps, out, scheduler=a.scheduler, workers=a.workers, resume=a.resume,
                overwrite=a.overwrite, design=_design(a), max_wall=a.max_wall,
            )  # fmt: skip
            if last_signal() is not None:
                raise KeyboardInterrupt
    except SweepError as exc:
        ap.error(str(exc))
    except KeyboardInterrupt:
        f = os.path.join(out, "results.csv")
        if not eps:
            print("sweep interrupted before any episode ran")
        else:
            n = count_rows(f)
            print(f"sweep interrupted: {n} of {len(eps)} episodes are in {f}; --resume runs the rest")
        return exit_code()
    s = summarize(path, out, ranges=DESIGNS[a.design], design_seed=a.seed)
    print(
        f"{s['successes']}/{s['episodes']} succeeded ({100 * s['success_rate']:.1f} %, 95 % CI "
        f"{100 * s['wilson95'][0]:.1f}-{100 * s['wilson95'][1]:.1f} %); {out}/summary.md"
    )
    crashed = s["reasons"].get("crashed", 0)
    if crashed and crashed == s["episodes"]:
        print(
            f"{ap.prog}: error: every episode crashed (results.csv's status column says why)", file=sys.stderr
        )
        return 1
    return 0


def _episodes(ap: Parser, a: Any) -> list:
    """The drawn episodes; a design whose episodes the scenario cannot take is refused
    (one line, exit 2) before any runs."""
    from octarm_mj.scenarios.config import EpisodeConfig

    eps = draw_episodes(
        a.samples, scenario=a.scenario, seed=a.seed, segments=a.segments, duration=a.duration, design=a.design
    )
    try:
        EpisodeConfig.from_dict(eps[0]["config"])
    except ValueError as exc:
        ap.error(f"--design {a.design} does not apply to --scenario {a.scenario}: {exc}")
    return eps


def _design(a: Any) -> dict[str, Any]:
    """What defines the sweep's episodes (its manifest)."""
    return {
        "scenario": a.scenario, "samples": a.samples, "seed": a.seed, "design": a.design,
        "segments": a.segments, "duration": a.duration, "ranges": DESIGNS[a.design], "max_wall": a.max_wall,
    }  # fmt: skip


if __name__ == "__main__":
    from octarm_mj.util.interrupt import quiet_main

    quiet_main(main)
