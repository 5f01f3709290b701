"""Gains -> outcome table of the ``paper`` scenario: ``python -m octarm_mj.gains_table``.

Runs the paper's two phases (analytic model, 60 dB noise, seed 0) for the paper's gains
and variants and prints a Markdown table: RMS and max tip error over 5-20 s, the error
at 20 s, the peak |tau| and the grasp-point drift over 20-40 s. ``--mujoco`` adds the
``tip`` scenario on the MuJoCo plant for the same gain sets.
"""

from __future__ import annotations

import argparse
import math

from octarm_mj.scenarios.base import run_episode
from octarm_mj.scenarios.config import EpisodeConfig
from octarm_mj.scenarios.specs import ControllerSpec, NoiseSpec

# name -> (Kp [1/s^2], Kv [1/s], K_N [1/s])
GAIN_SETS = {
    "paper: Kp=150, Kv=0, K_N=1": (150.0, 0.0, 1.0),
    "Kp=150, Kv=0, K_N=10": (150.0, 0.0, 10.0),
    "Kp=150, Kv=2sqrt(Kp)=24.5, K_N=1": (150.0, 2 * math.sqrt(150), 1.0),
    "Kp=150, Kv=24.5, K_N=10": (150.0, 2 * math.sqrt(150), 10.0),
    "default: Kp=100, Kv=20, K_N=10": (100.0, 20.0, 10.0),
}


def _mm(x: float) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{1e3 * x:.2f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m octarm_mj.gains_table", description=__doc__.split("\n\n")[0])
    ap.add_argument("--mujoco", action="store_true", help="also run `tip` on MuJoCo")
    a = ap.parse_args(argv)
    print(
        "| gains | outcome (analytic, 40 s) | tip RMS 5-20 s [mm] | tip max 5-20 s [mm] | "
        "error at 20 s [mm] | peak abs(tau) | grasp-point drift 20-40 s [mm] |"
    )
    print("|---|---|---|---|---|---|---|")
    for name, (kp, kv, kn) in GAIN_SETS.items():
        m = run_episode(
            EpisodeConfig(
                scenario="paper", controller=ControllerSpec(kp=kp, kv=kv, kn=kn), noise=NoiseSpec(60.0)
            )
        )
        outcome = "ok" if m["status"] == "ok" else f"diverged at {m['simulated_s']:.1f} s"
        print(
            f"| {name} | {outcome} | {_mm(m['tip_rms_error_m'])} | {_mm(m['tip_max_error_m'])} | "
            f"{_mm(m['tip_error_at_switch_m'])} | {m['peak_tau']:.1f} | {_mm(m['grasp_point_drift_m'])} |",
            flush=True,
        )
    if a.mujoco:
        print("\n| gains | outcome (MuJoCo `tip`, 20 s, N=10) | tip RMS 5-20 s [mm] | tip max [mm] |")
        print("|---|---|---|---|")
        for name, (kp, kv, kn) in GAIN_SETS.items():
            m = run_episode(
                EpisodeConfig(
                    scenario="tip", controller=ControllerSpec(kp=kp, kv=kv, kn=kn), noise=NoiseSpec(60.0)
                )
            )
            outcome = "ok" if m["status"] == "ok" else f"diverged at {m['duration_s']:.1f} s"
            print(
                f"| {name} | {outcome} | {_mm(m['tip_rms_error_m'])} | {_mm(m['tip_max_error_m'])} |",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
