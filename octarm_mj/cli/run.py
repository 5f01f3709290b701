"""Command line: ``python -m octarm_mj.run --scenario NAME [options]``.

Scenarios (the registry, octarm_mj.scenarios):
    paper  the paper's Section V on the analytic model (Figures 3-8), 40 s.
    tip    the paper's phase 1 (eq. (25), 20 s) on the MuJoCo plant.
    grasp  (default) the MuJoCo arm approaches a cylinder, senses contact, wraps and holds
           it; a hold test pushes the cylinder in 8 directions; writes grasp.mp4.
           --object X,Y,R plans the grasp of a cylinder placed there.
    carry  grasp a cylinder (--object), carry it to --goal, release it, retract;
           writes carry.mp4.

An episode can also come from a TOML file (``--config FILE``, see octarm_mj.scenarios.config); the
options given on the command line override its fields. Every run writes the
configuration it used as config.toml next to its outputs.

Exit status: 0 if the run succeeded, 1 if it ran but failed (diverged, no grasp, ...,
or its outputs could not be written), 2 for bad input (one line on stderr naming the
value; nothing ran), 3 if the run succeeded and its results are written but the video
failed, 128 + N if signal N interrupted it (its outputs so far are written).

The output folder holds one run: a run removes the files the folder's earlier run wrote
(and nothing else; ``.octarm_outputs.json`` lists them) and refuses a folder another live
run is writing into (``.octarm_run.lock``).
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from typing import Any

from octarm_mj.cli.parser import Parser, add_max_wall, floats_arg, number
from octarm_mj.scenarios import get, info, names

EXIT_NO_VIDEO = 3  # the run succeeded and its results are written; the video failed

__all__ = ["main", "build_parser"]


# The numeric options in --help's order: flag, number()'s keywords, help (argparse
# takes the options as they come, so this table is also the order --help lists them in).
_NUMERIC: tuple[tuple[str, dict[str, Any], str], ...] = (
    ("--kp", {"minimum": 0}, "Kp [1/s^2]"),
    ("--kv", {"minimum": 0, "strict": False}, "Kv [1/s]"),
    ("--kn", {"minimum": 0, "strict": False}, "K_N [1/s]"),
)
_NUMERIC_RUN: tuple[tuple[str, dict[str, Any], str], ...] = (
    ("--seed", {"integer": True, "minimum": 0, "strict": False}, "noise seed (default 0)"),
    ("--snr", {"minimum": 0}, "sensor SNR [dB] (default 60)"),
)
_NUMERIC_TIMING: tuple[tuple[str, dict[str, Any], str], ...] = (
    ("--duration", {"minimum": 0}, "simulated time [s]"),
    ("--switch-at", {"minimum": 0}, "switch to the grasping mode at this time [s] instead of on contact"),
    (
        "--segments",
        {"integer": True, "minimum": 1, "strict": False},
        "MuJoCo segments per section N (default 10)",
    ),
    ("--control-hz", {"minimum": 0}, "control rate [Hz] (default 1000)"),
    ("--delay", {"minimum": 0, "strict": False}, "actuator delay [s] (default 0)"),
    ("--cylinder-radius", {"minimum": 0}, "cylinder radius [m] (default 0.035)"),
)
_NUMERIC_OBJECT: tuple[tuple[str, dict[str, Any], str], ...] = (
    ("--cylinder-friction", {"minimum": 0}, "cylinder-table friction coefficient (default 0.5)"),
    ("--cylinder-mass", {"minimum": 0}, "cylinder mass [kg] (default 0.1)"),
    (
        "--observer",
        {"minimum": 0, "strict": False},
        "momentum disturbance observer bandwidth K_O [1/s] (default 0 = off, the paper's law)",
    ),
)


def _numbers(ap: argparse.ArgumentParser, table: tuple[tuple[str, dict[str, Any], str], ...]) -> None:
    for flag, kw, what in table:
        ap.add_argument(flag, type=number(flag, **kw), default=None, help=what)


def build_parser() -> Parser:
    """The command line's parser (its errors: one line, exit 2)."""
    doc = __doc__ or ""
    ap = Parser(
        prog="python -m octarm_mj.run",
        description=doc.split("\n\n", 1)[0],
        epilog=doc.split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--scenario", choices=names(), default=None, help="what to run (default grasp)")
    ap.add_argument("--config", default=None, help="episode configuration (TOML)")
    ap.add_argument(
        "--gains",
        choices=("default", "paper"),
        default=None,
        help="default: the scenario's; paper: Kp = 150, Kv = 0, K_N = 1",
    )
    _numbers(ap, _NUMERIC)
    ap.add_argument("--out", default=None, help="output folder (default renders/<scenario>)")
    _numbers(ap, _NUMERIC_RUN)
    ap.add_argument("--no-noise", action="store_true", help="no sensor noise")
    _numbers(ap, _NUMERIC_TIMING)
    ap.add_argument(
        "--object",
        type=floats_arg("--object", "X,Y,R"),
        default=None,
        metavar="X,Y,R",
        help="grasp: plan for a cylinder at (X, Y) [m] of radius R [m] "
        "(default: the demonstration placement)",
    )
    ap.add_argument(
        "--goal",
        type=floats_arg("--goal", "GX,GY"),
        default=None,
        metavar="GX,GY",
        help="carry: where to put the object [m] (10-25 cm from it)",
    )
    _numbers(ap, _NUMERIC_OBJECT)
    _flags(ap)
    return ap


def _flags(ap: argparse.ArgumentParser) -> None:
    """The on/off options."""
    ad = ap.add_mutually_exclusive_group()
    ad.add_argument(
        "--adapt",
        dest="adapt",
        action="store_const",
        const=True,
        default=None,
        help="identify the arm's stiffness online (default for grasp)",
    )
    ad.add_argument(
        "--no-adapt",
        dest="adapt",
        action="store_const",
        const=False,
        help="the paper's law as printed, no stiffness identification (default for tip)",
    )
    ap.add_argument(
        "--no-grip-test",
        action="store_true",
        help="grasp: skip the grip test after the hold test (no success without it)",
    )
    ap.add_argument("--no-video", action="store_true", help="do not render grasp.mp4")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    add_max_wall(ap, "the simulation")


def config_from_args(args: Any):
    """The :class:`~octarm_mj.scenarios.config.EpisodeConfig` of a parsed command line."""
    from octarm_mj.scenarios.config import EpisodeConfig, load_config

    cfg = load_config(args.config) if args.config else EpisodeConfig(scenario=args.scenario or "grasp")
    over: dict[str, Any] = {
        "scenario": args.scenario,
        "seed": args.seed,
        "duration": args.duration,
        "switch_at": args.switch_at,
        "kp": args.kp,
        "kv": args.kv,
        "kn": args.kn,
        "segments": args.segments,
        "snr_db": args.snr,
        "control_hz": args.control_hz,
        "actuator_delay_s": args.delay,
        "cylinder_radius": args.cylinder_radius,
        "cylinder_mass": args.cylinder_mass,
        "cylinder_friction": args.cylinder_friction,
        "observer_gain": args.observer,
        "adaptation": args.adapt,
    }
    if args.object is not None and args.cylinder_radius is not None:
        raise ValueError(
            "--object X,Y,R gives the radius; --cylinder-radius goes with the default placement only"
        )
    if args.object is not None:
        over.update(object_x=args.object[0], object_y=args.object[1], cylinder_radius=args.object[2])
    if args.goal is not None:
        over.update(goal_x=args.goal[0], goal_y=args.goal[1])
    if args.gains == "paper":
        over.update(kp=150.0, kv=0.0, kn=1.0)
    cfg = cfg.with_overrides(**over)
    # Flags that set a field to a value None cannot stand for in with_overrides:
    flags: dict[str, Any] = {}
    if args.no_grip_test:
        flags["grip_test"] = False
    if args.no_noise:
        flags["snr_db"] = None
    if flags:
        cfg = cfg.updated(**flags)
    return cfg


def summary_lines(m: dict[str, Any], out: str) -> list[str]:
    """The lines printed after a run: outcome, the scenario's own lines, speed and outputs."""
    head = "succeeded" if m.get("success") else f"failed: {m.get('reason', m['status'])}"
    how = ""
    if m["status"] not in ("ok", "stopped") and m.get("message"):
        how = f" ({m['message']})" if m["status"] in head else f" ({m['status']}: {m['message']})"
    lines = [f"{m['scenario']}: {head}{how}"]
    lines += get(m["scenario"]).summary_lines(m, out)
    rtf = m.get("realtime_factor")
    finite = isinstance(rtf, float) and math.isfinite(rtf)
    speed = f"{rtf:.1f}x real time (the simulation loop); " if finite else ""
    lines.append(f"  {speed}outputs in {out}")
    return lines


def _precompile(cfg: Any, *, say: bool) -> None:
    """Run the scenario for 0.05 s without output (switching to its grasping mode at
    0.02 s where it has one), so that numba compiles every kernel its loop uses before
    the run's progress bar and timing start; with ``say``, a line is printed if that
    takes over a second (a cold cache after an install)."""
    import threading

    from octarm_mj.scenarios.base import run_episode

    short = cfg.updated(duration=0.05, switch_at=0.02 if info(cfg.scenario).switch else None)
    msg = "compiling the numba kernels (once after an install; cached afterwards) ..."
    timer = threading.Timer(1.0, lambda: print(msg, flush=True)) if say else None
    if timer is not None:
        timer.start()
    try:
        m = run_episode(short, out=None, video=False, progress=False)
        if m.get("status") == "interrupted":  # a signal during the compilation ends the run
            raise KeyboardInterrupt
    except (ValueError, RuntimeError, FloatingPointError, ArithmeticError):
        pass  # the real run meets and reports the same problem
    finally:
        if timer is not None:
            timer.cancel()


def main(argv: list[str] | None = None) -> int:
    from octarm_mj.util import outputs
    from octarm_mj.util.interrupt import exit_code, interruptible, run_held

    ap = build_parser()
    args = ap.parse_args(argv)
    with interruptible():  # a signal at any moment ends the run: here, before anything is written
        try:
            cfg, out, removed = _prepare(ap, args)
        except KeyboardInterrupt:
            print("interrupted before the run started; nothing was written")
            return exit_code()
    if removed and not args.quiet:
        print(f"replacing the earlier run's {len(removed)} output files in {out}", flush=True)
    late: list[int] = []
    try:
        with interruptible():  # (the run's own interruptions are handled in _run)
            code = _run(ap, args, cfg, out)
    except KeyboardInterrupt:  # while its outcome was printed: the outputs are complete
        late.append(exit_code() - 128)
    finally:  # the manifest of what this run wrote, the lock released: never cut short
        late += run_held(lambda: outputs.finish(out))
    if late:
        print(f"interrupted (signal {late[0]}) after the run; its outputs are complete")
        return 128 + late[0]
    return code


def _prepare(ap: Parser, args: Any) -> tuple[Any, str, list[str]]:
    """The configuration, the output folder (locked for this run) and the earlier run's
    files removed from it; bad input is one line and exit 2 (``ap.error``)."""
    try:
        cfg = config_from_args(args)
        from octarm_mj.util import gl

        if gl.INVALID_MUJOCO_GL is not None and not args.no_video and info(cfg.scenario).scene:
            raise ValueError(
                f"MUJOCO_GL={gl.INVALID_MUJOCO_GL!r} is not a rendering backend; "
                "set MUJOCO_GL=egl (or osmesa) or use --no-video"
            )
        check = getattr(get(cfg.scenario), "check", None)
        if check is not None:
            check(cfg)  # e.g. a placement the planner cannot grasp, before simulating
        if not args.no_video and info(cfg.scenario).scene:
            from octarm_mj.render.video import probe_rendering

            why = probe_rendering()
            if why is not None:
                raise ValueError(f"no video can be rendered here: {why}")
        from octarm_mj.scenarios.base import prepare_out

        out = args.out if args.out is not None else os.path.join("renders", cfg.scenario)
        return cfg, out, prepare_out(out, config_path=args.config)
    except ValueError as exc:
        ap.error(str(exc))


def _run(ap: Any, args: Any, cfg: Any, out: str) -> int:
    """Run the configured episode into the prepared ``out``; returns the exit code."""
    from octarm_mj.scenarios.base import CHUNK_GLOB, run_episode, write_metrics
    from octarm_mj.util.interrupt import exit_code, interruptible, last_signal, wall_limit

    try:
        with interruptible():
            _precompile(cfg, say=not args.quiet)
            with wall_limit(args.max_wall):
                m = run_episode(cfg, out=out, video=not args.no_video, progress=not args.quiet)
    except KeyboardInterrupt:
        # Interrupted outside the simulation loop (start-up, compilation): nothing was
        # simulated, or the loop's checkpoint chunks hold what was.
        m = {"scenario": cfg.scenario, "status": "interrupted", "reason": "interrupted", "success": False}
        m["message"] = f"interrupted outside the simulation loop; {CHUNK_GLOB} hold its checkpoints, if any"
        write_metrics(out, m)
        print(f"{cfg.scenario}: interrupted; outputs so far in {out}")
        return exit_code()
    except OSError as exc:  # e.g. a full disk: every file written is whole (atomic), the rest missing
        print(f"{ap.prog}: error: cannot write the outputs in {out}: {exc.strerror or exc}", file=sys.stderr)
        return 1
    if m.get("status") != "interrupted" and last_signal() is not None:
        # The signal landed where Python swallows the exception (e.g. a fork's callbacks)
        # and the run went on to its end: its outputs are complete, but it was interrupted.
        m.update(status="interrupted", reason="interrupted", success=False)
        m["message"] = f"interrupted (signal {last_signal()}) after the simulation; its outputs are complete"
        write_metrics(out, m)
    if m.get("status") == "interrupted":
        print(f"{cfg.scenario}: {m.get('message') or 'interrupted'}; the log so far is in {out}")
        return exit_code()
    for line in summary_lines(m, out):
        print(line)
    if m.get("video_error"):
        # The simulation's results are written; only the video is missing or cut short.
        print(f"{ap.prog}: error: no video: {m['video_error']}", file=sys.stderr)
        return EXIT_NO_VIDEO if m.get("success") else 1
    return 0 if m.get("success") else 1


if __name__ == "__main__":
    from octarm_mj.util.interrupt import quiet_main

    quiet_main(main)
