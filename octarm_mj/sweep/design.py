"""The sweeps' designs: the knobs and their ranges, and the seeded Latin-hypercube draw of
a sweep's episodes (:func:`draw_episodes`).

Episodes are drawn by a Latin hypercube (scipy.stats.qmc, seeded) over the ranges in
``RANGES``: the controller's model against the plant, per section, mass, bending
stiffness and axial stiffness each scaled by a factor in [0.8, 1.2], and the sensor SNR
in [40, 60] dB; episode i of design seed d uses noise seed i + 1 000 000 d.

Evaluation protocol (docs/robustness.md): design seed 0 is the tuning set, on which the
controller's choices were made; a rate is reported on a held-out design seed.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["DESIGNS", "FIELDS", "GOAL_RANGES", "MAX_SAMPLES", "OBJECT_RANGES", "RANGES", "draw_episodes"]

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
    "limit_max_ratio",
    "object_excursion_m",
    "saturation_max_share",
    "tip_moment_saturation_hold",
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
    """n episode configurations (as dicts for :class:`~octarm_mj.scenarios.config.EpisodeConfig`).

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
    from octarm_mj.scenarios.carry.scenario import check
    from octarm_mj.scenarios.config import EpisodeConfig

    d, a0 = k["goal_dist_m"], k["goal_dir_deg"]

    def goal_at(a: float) -> dict[str, float]:
        r = math.radians(a)
        return {"goal_x": cfg["object_x"] + d * math.cos(r), "goal_y": cfg["object_y"] + d * math.sin(r)}

    for j in range(GOAL_TRIES):
        a = (a0 + 30.0 * j + 180.0) % 360.0 - 180.0
        g = goal_at(a)
        try:
            check(EpisodeConfig.from_dict({**cfg, **g}))
        except ValueError:
            continue
        k.update(goal_dir_deg=a, **g)
        cfg.update(g)
        return
    g = goal_at(a0)
    k.update(g)
    cfg.update(g)
