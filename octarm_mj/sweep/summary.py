"""The summary of a sweep's ``results.csv``: rate, criteria, metric distributions, knobs.

Robust to any row the file holds: a torn row (fewer or more fields than the header) is
skipped, a missing or malformed value counts as not measured, a row without a readable
``success`` as a failure.
"""

from __future__ import annotations

import csv
import json
import math
import os
from typing import Any

import numpy as np

__all__ = ["METRICS", "summarize", "wilson_interval"]

# metric column -> (label, scale to display units, unit)
METRICS: dict[str, tuple[str, float, str]] = {
    "wrap_angle_deg": ("wrap (force-carrying contacts)", 1.0, "deg"),
    "wrap_inner_gap_deg": ("largest contact-free gap inside the wrap", 1.0, "deg"),
    "hold_test_max_displacement_m": ("hold-test displacement", 1e3, "mm"),
    "max_penetration_m": ("max penetration", 1e3, "mm"),
    "length_limit_ratio": ("longest section / its length limit", 1.0, "-"),
    "limit_max_ratio": ("largest of every section's length and curvature ratios to its limits", 1.0, "-"),
    "tip_moment_saturation_hold": (
        "tip moment at its limit, share of the hold (carry: of the carry)",
        1.0,
        "-",
    ),
    "saturation_max_share": ("any motor at its limit, largest share of a phase", 1.0, "-"),
    "grip_min_net_force_N": ("grip: weakest direction, beyond friction", 1.0, "N"),
    "tip_rms_error_m": ("tip RMS error", 1e3, "mm"),
    "placement_error_m": ("carry: placement error", 1e3, "mm"),
    "slip_during_carry_m": ("carry: slip of the object at the held point", 1e3, "mm"),
    "release_motion_m": ("carry: object motion in the release", 1e3, "mm"),
    "release_duration_s": ("carry: release, until the arm let go", 1.0, "s"),
    "centre_estimate_error_m": ("carry: believed centre's error at the release", 1e3, "mm"),
}


def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval of k successes in n trials (z = 1.96: 95 %); NaNs for n = 0."""
    if n == 0:
        return (float("nan"), float("nan"))
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(c - h, 0.0), min(c + h, 1.0))


def _num(r: dict[str, Any], key: str) -> float:
    try:
        v = float(r.get(key) or "nan")
    except (TypeError, ValueError):
        return float("nan")
    return v if math.isfinite(v) else float("nan")


def _success(r: dict[str, Any]) -> bool:
    return str(r.get("success", "")).strip() in ("True", "true", "1")


def _dist(vals: list[float]) -> dict[str, Any]:
    v = np.asarray(vals, float)
    v = v[np.isfinite(v)]
    if not len(v):
        return {"n": 0}
    q = np.percentile(v, [0, 50, 95, 100])
    return {
        "n": int(len(v)),
        "min": float(q[0]),
        "median": float(q[1]),
        "p95": float(q[2]),
        "max": float(q[3]),
    }


def summarize(
    path: str, out: str, *, ranges: dict[str, tuple[float, float]], design_seed: int | None = None
) -> dict[str, Any]:
    """Summarize ``path`` (results.csv) into ``out``/summary.md, summary.json, summary.png.

    Reports: successes with a 95 % Wilson interval; the reasons; per success criterion,
    how many episodes failed it (of those that ran to the end) ; each metric's
    distribution over the successes and over every episode where it was measured; the
    outcomes against each knob of ``ranges`` (thirds of its range).
    """
    with open(path, newline="") as f:
        # A row with fewer or more fields than the header (a torn write) is skipped.
        rows = [
            r
            for r in csv.DictReader(f)
            if None not in r and None not in r.values() and str(r.get("episode", "")).strip().isdigit()
        ]
    n = len(rows)
    ok = [_success(r) for r in rows]
    k = int(sum(ok))
    lo, hi = wilson_interval(k, n)
    reasons: dict[str, int] = {}
    for r in rows:
        key = r.get("reason") or "missing"
        reasons[key] = reasons.get(key, 0) + 1
    ended = [r for r in rows if str(r.get("ran_to_end", "")).strip() in ("True", "true", "1")]
    crit: dict[str, int] = {}
    for r in ended:
        for c in filter(None, (r.get("failed_criteria") or "").split(";")):
            crit[c] = crit.get(c, 0) + 1
    metrics = {
        key: {
            "label": label,
            "unit": unit,
            "successes": _dist([scale * _num(r, key) for r, o in zip(rows, ok, strict=True) if o]),
            "measured": _dist([scale * _num(r, key) for r in rows]),
        }
        for key, (label, scale, unit) in METRICS.items()
        if any(math.isfinite(_num(r, key)) for r in rows)
    }
    per_knob: dict[str, list[dict[str, Any]]] = {}
    for knob, (a, b) in ranges.items():
        edges = np.linspace(a, b, 4)
        bins = []
        for j in range(3):
            sel = [i for i, r in enumerate(rows) if edges[j] <= _num(r, knob) <= edges[j + 1]]
            bins.append(
                {
                    "range": [float(edges[j]), float(edges[j + 1])],
                    "n": len(sel),
                    "success_rate": float(np.mean([ok[i] for i in sel])) if sel else float("nan"),
                }
            )
        per_knob[knob] = bins
    summary = {
        "design_seed": design_seed,
        "episodes": n,
        "successes": k,
        "success_rate": k / n if n else float("nan"),
        "wilson95": [lo, hi],
        "reasons": reasons,
        "ran_to_the_end": len(ended),
        "failed_criterion": crit,
        "metrics": metrics,
        "per_knob": per_knob,
        "ranges": {kk: list(v) for kk, v in ranges.items()},
    }
    with open(os.path.join(out, "summary.json"), "w") as f:
        json.dump(summary, f, indent=2)
    with open(os.path.join(out, "summary.md"), "w") as f:
        f.write("\n".join(_markdown(summary)) + "\n")
    _figure(rows, ok, ranges, os.path.join(out, "summary.png"))
    if any(math.isfinite(_num(r, "object_x")) for r in rows):
        _workspace_figure(rows, ok, os.path.join(out, "workspace.png"))
    return summary


def _markdown(s: dict[str, Any]) -> list[str]:
    n, k = s["episodes"], s["successes"]
    lo, hi = s["wilson95"]
    seed = "" if s["design_seed"] is None else f", design seed {s['design_seed']}"
    lines = [
        f"# Sweep summary ({n} episodes{seed})",
        "",
        f"Success rate: {k}/{n} = {100 * k / max(n, 1):.1f} % (95 % Wilson interval "
        f"{100 * lo:.1f}-{100 * hi:.1f} %). An episode succeeds when its run ends as planned "
        "and passes every criterion of its scenario (grasp: wrap >= 180 deg, hold-test "
        "displacement <= 10 mm, grip in the weakest direction >= the object's weight beyond "
        "friction, penetration <= 2 mm; carry: wrap >= 180 deg, slip at the held point <= 1 cm, "
        "penetration <= 2 mm, placed within 1 cm of the goal, tilt <= 10 deg, moved <= 5 mm in "
        "the release, arm >= 5 cm clear; both: every section within 1.02x its limits, the "
        "object within 5 cm of where it should be; tip: RMS error <= 10 mm).",
        "",
        "Outcomes: " + ", ".join(f"{a}: {b}" for a, b in sorted(s["reasons"].items())),
        "",
        f"Failed criteria (of the {s['ran_to_the_end']} episodes that ran to the end; one episode "
        "can fail several): "
        + (", ".join(f"{a}: {b}" for a, b in sorted(s["failed_criterion"].items())) or "none"),
        "",
        "| metric | over | n | min | median | p95 | max |",
        "|---|---|---|---|---|---|---|",
    ]
    for m in s["metrics"].values():
        for over in ("successes", "measured"):
            d = m[over]
            if d["n"]:
                fmt = ".3f" if m["unit"] == "-" else ".2f"  # (ratios: 1.002 is not 1.00)
                vals = " | ".join(f"{d[q]:{fmt}}" for q in ("min", "median", "p95", "max"))
                lines.append(f"| {m['label']} [{m['unit']}] | {over} | {d['n']} | {vals} |")
    lines += ["", "| knob | range | n | success |", "|---|---|---|---|"]
    for knob, bins in s["per_knob"].items():
        for bn in bins:
            rng = f"{bn['range'][0]:.3g}-{bn['range'][1]:.3g}"
            sr = "-" if not bn["n"] else f"{100 * bn['success_rate']:.0f} %"
            lines.append(f"| {knob} | {rng} | {bn['n']} | {sr} |")
    return lines


def _figure(rows: list[dict[str, Any]], ok: list[bool], ranges: dict, path: str) -> None:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        knobs = list(ranges)
        fig, axes = plt.subplots(2, len(knobs), figsize=(2.2 * len(knobs), 4.5), squeeze=False)
        col = ["tab:green" if o else "tab:red" for o in ok]
        for j, knob in enumerate(knobs):
            xs = [_num(r, knob) for r in rows]
            axes[0, j].scatter(xs, [1e3 * _num(r, "hold_test_max_displacement_m") for r in rows], c=col, s=6)
            axes[1, j].scatter(xs, [_num(r, "wrap_angle_deg") for r in rows], c=col, s=6)
            axes[1, j].set_xlabel(knob, fontsize=7)
        axes[0, 0].set_ylabel("hold displacement [mm]")
        axes[1, 0].set_ylabel("wrap [deg]")
        fig.tight_layout()
        fig.savefig(path, dpi=90)
        plt.close(fig)
    except Exception:  # noqa: BLE001 - the tables matter more than the picture
        pass


def _workspace_figure(rows: list[dict[str, Any]], ok: list[bool], path: str) -> None:
    """Success over the table for three radius bands: ``workspace.png``."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        rs = np.array([_num(r, "radius_m") for r in rows])
        edges = np.linspace(0.025, 0.055, 4)
        fig, axes = plt.subplots(1, 3, figsize=(10.5, 3.8), sharey=True)
        th = np.radians(np.linspace(-50, 50, 60))
        for j, ax in enumerate(axes):
            sel = [i for i in range(len(rows)) if edges[j] <= rs[i] <= edges[j + 1]]
            for good, col, mk in ((True, "tab:green", "o"), (False, "tab:red", "x")):
                pts = [(_num(rows[i], "object_x"), _num(rows[i], "object_y")) for i in sel if ok[i] == good]
                if pts:
                    xs, ys = zip(*pts, strict=True)
                    ax.scatter(xs, ys, c=col, marker=mk, s=14, label="grasped" if good else "failed")
            for rr in (0.38, 0.58):
                ax.plot(rr * np.cos(th), rr * np.sin(th), color="0.6", lw=0.8)
            ax.plot(0, 0, "ks", ms=5)
            n_ok = sum(ok[i] for i in sel)
            ax.set_title(f"R {1e3 * edges[j]:.0f}-{1e3 * edges[j + 1]:.0f} mm: {n_ok}/{len(sel)}", fontsize=9)
            ax.set_aspect("equal")
            ax.set_xlabel("x [m]")
        axes[0].set_ylabel("y [m]")
        axes[0].legend(fontsize=7, loc="lower left")
        fig.tight_layout()
        fig.savefig(path, dpi=80)
        plt.close(fig)
    except Exception:  # noqa: BLE001 - the tables matter more than the picture
        pass
