"""Command line: ``python -m octarm_mj.run --scenario {paper,tip,grasp} [options]``.

Scenarios:
    paper  the paper's Section V on the analytic model (Figures 3-8), 40 s.
    tip    the paper's phase 1 (eq. (25), 20 s) on the MuJoCo plant.
    grasp  (default) the MuJoCo arm approaches a cylinder, senses contact, wraps and holds
           it; a hold test pushes the cylinder in 8 directions; writes grasp.mp4.
"""

from __future__ import annotations

import argparse
import math
import sys

__all__ = ["main", "build_parser"]

SCENARIOS = ("paper", "tip", "grasp")


def _positive(name: str, *, integer: bool = False):
    def conv(text: str):
        try:
            v = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number, got {text!r}") from None
        if not (math.isfinite(v) and v > 0):
            raise argparse.ArgumentTypeError(f"{name} must be > 0, got {text!r}")
        return v

    return conv


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m octarm_mj.run",
        description=__doc__.split("\n\n", 1)[0],
        epilog=__doc__.split("\n\n", 1)[1],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--scenario", choices=SCENARIOS, default="grasp", help="what to run (default grasp)")
    ap.add_argument(
        "--gains",
        choices=("default", "paper"),
        default="default",
        help="default: critically damped Kv = 2 sqrt(Kp); paper: Kp = 150, Kv = 0, K_N = 1",
    )
    ap.add_argument("--out", default=None, help="output folder (default renders/<scenario>)")
    ap.add_argument("--seed", type=int, default=0, help="noise seed (default 0)")
    ap.add_argument("--snr", type=_positive("--snr"), default=60.0, help="sensor SNR [dB] (default 60)")
    ap.add_argument("--no-noise", action="store_true", help="no sensor noise")
    ap.add_argument("--duration", type=_positive("--duration"), default=None, help="simulated time [s]")
    ap.add_argument(
        "--switch-at",
        type=_positive("--switch-at"),
        default=None,
        help="switch to the grasping mode at this time [s] instead of on contact",
    )
    ap.add_argument(
        "--segments",
        type=_positive("--segments", integer=True),
        default=None,
        help="MuJoCo segments per section (default: see octarm_mj.mjcf)",
    )
    ap.add_argument("--no-video", action="store_true", help="do not render grasp.mp4")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    return ap


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.no_noise:
        args.snr = None
    if args.scenario == "paper":
        from .paper import main_paper

        if args.duration is None:
            args.duration = 40.0
        return main_paper(args)
    from .scenarios import main_mujoco

    return main_mujoco(args)


if __name__ == "__main__":
    sys.exit(main())
