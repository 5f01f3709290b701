"""Figures of the paper's Section V (Figures 3-8) and of the MuJoCo runs, as PNG files."""

from __future__ import annotations

import os
from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from octarm_mj.model.kinematics import backbone  # noqa: E402

__all__ = ["paper_figures", "arm_shapes", "time_series", "mujoco_figures"]

_TASK = ("X [m]", "Z [m]", "psi [rad]")


def _vline(ax, t_switch: float | None) -> None:
    if t_switch is not None:
        ax.axvline(t_switch, color="0.5", ls="--", lw=0.8)


def _save(fig, path: str) -> str:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def time_series(
    path: str,
    t: np.ndarray,
    series: Sequence[tuple[str, np.ndarray, Sequence[str]]],
    *,
    title: str,
    t_switch: float | None = None,
) -> str:
    """One panel per (ylabel, data (n, m), legend labels); a note if there is no data."""
    if len(t) == 0:
        fig, ax = plt.subplots(figsize=(7, 2.5))
        ax.text(
            0.5,
            0.5,
            "no data in this window (the run stopped earlier)",
            ha="center",
            va="center",
            transform=ax.transAxes,
        )
        ax.set_title(title)
        ax.set_axis_off()
        return _save(fig, path)
    fig, axes = plt.subplots(len(series), 1, figsize=(7, 2.2 * len(series)), sharex=True)
    axes = np.atleast_1d(axes)
    for ax, (ylabel, data, labels) in zip(axes, series, strict=True):
        d = np.asarray(data).reshape(len(t), -1)
        for j in range(d.shape[1]):
            ax.plot(t, d[:, j], lw=1.0, label=labels[j] if j < len(labels) else None)
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
        if labels:
            ax.legend(fontsize=7, loc="best")
        _vline(ax, t_switch)
    axes[0].set_title(title)
    axes[-1].set_xlabel("t [s]")
    return _save(fig, path)


def arm_shapes(
    path: str,
    q: np.ndarray,
    t: np.ndarray,
    *,
    times: Sequence[float],
    target: np.ndarray | None = None,
    title: str = "OctArm backbone",
) -> str:
    """Backbone snapshots at the given times, in the paper's (X, Z) plane."""
    fig, ax = plt.subplots(figsize=(6, 4.5))
    cmap = plt.get_cmap("viridis")
    for a, tt in enumerate(times):
        k = int(np.clip(np.searchsorted(t, tt), 0, len(t) - 1))
        b = backbone(q[k], 120)
        c = cmap(a / max(len(times) - 1, 1))
        ax.plot(b[:, 0], b[:, 1], color=c, lw=2.5, label=f"t = {t[k]:.1f} s")
        for u in (40, 80):
            ax.plot(b[u, 0], b[u, 1], "o", color=c, ms=3)
    if target is not None:
        ax.plot(target[:, 0], target[:, 1], "k--", lw=0.8, label="x_d (tip)")
    ax.plot(0, 0, "ks", ms=6)
    ax.set_aspect("equal")
    ax.set_xlabel("X [m]")
    ax.set_ylabel("Z [m]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    ax.set_title(title)
    return _save(fig, path)


def paper_figures(out: str, log, *, t_switch: float) -> list[str]:
    """Figures 3-8 of the paper from a :class:`~octarm_mj.plant.analytic.SimLog` of `paper`."""
    t = log.t
    p1 = t <= t_switch
    p2 = t >= t_switch
    lab = ["e_X", "e_Z", "e_psi"]
    files = [
        time_series(
            os.path.join(out, "fig3_tip_errors.png"),
            t[p1],
            [
                ("e_X, e_Z [m]", log.e_true[p1, :2], lab[:2]),
                ("e_psi [rad]", log.e_true[p1, 2:], lab[2:]),
            ],
            title="Fig. 3: tip control phase tracking errors (true tip, u = 3)",
        ),
        time_series(
            os.path.join(out, "fig4_grasp_errors.png"),
            t[p2],
            [
                ("e_X, e_Z [m]", log.e_true[p2, :2], lab[:2]),
                ("e_psi [rad]", log.e_true[p2, 2:], lab[2:]),
            ],
            title="Fig. 4: grasping phase tracking errors (u = 2.5)",
        ),
        time_series(
            os.path.join(out, "fig5_tip_positions.png"),
            t,
            [
                (
                    "X [m]",
                    np.c_[log.x_tip[:, 0], log.x_mid[:, 0], log.x_d[:, 0]],
                    ["tip", "u = 2.5", "x_d"],
                ),
                (
                    "Z [m]",
                    np.c_[log.x_tip[:, 1], log.x_mid[:, 1], log.x_d[:, 1]],
                    ["tip", "u = 2.5", "x_d"],
                ),
            ],
            title="Fig. 5: tip section positions",
            t_switch=t_switch,
        ),
        time_series(
            os.path.join(out, "fig6_inputs.png"),
            t,
            [
                ("tau_s [N]", log.tau[:, :3], ["tau_s1", "tau_s2", "tau_s3"]),
                ("tau_k [N m^2]", log.tau[:, 3:], ["tau_k1", "tau_k2", "tau_k3"]),
            ],
            title="Fig. 6: section length and curvature control inputs",
            t_switch=t_switch,
        ),
        time_series(
            os.path.join(out, "fig7_curvatures.png"),
            t,
            [("k [1/m]", log.q[:, 3:], ["k1", "k2", "k3"])],
            title="Fig. 7: section curvatures",
            t_switch=t_switch,
        ),
        time_series(
            os.path.join(out, "fig8_lengths.png"),
            t,
            [("s [m]", log.q[:, :3], ["s1", "s2", "s3"])],
            title="Fig. 8: section lengths",
            t_switch=t_switch,
        ),
    ]
    return files


def mujoco_figures(
    out: str,
    log,
    name: str,
    t_switch: float | None,
    contact_force: Sequence[float] | None = None,
) -> list[str]:
    """Task errors (MuJoCo pose), configuration, actuator inputs and, if given, the
    arm-cylinder contact force of a MuJoCo run, as ``out/{name}_*.png``."""
    t = log.t
    files = [
        time_series(
            os.path.join(out, f"{name}_errors.png"),
            t,
            [
                ("e_X, e_Z [m]", log.x_d[:, :2] - log.x_mj[:, :2], ["e_X", "e_Z"]),
                ("e_psi [rad]", (log.x_d[:, 2] - log.x_mj[:, 2])[:, None], ["e_psi"]),
            ],
            title=f"{name}: task errors of the task point (MuJoCo pose)",
            t_switch=t_switch,
        ),
        time_series(
            os.path.join(out, f"{name}_configuration.png"),
            t,
            [
                ("s [m]", log.q_hat[:, :3], ["s1", "s2", "s3"]),
                ("k [1/m]", log.q_hat[:, 3:], ["k1", "k2", "k3"]),
            ],
            title=f"{name}: section lengths and curvatures (estimator)",
            t_switch=t_switch,
        ),
        time_series(
            os.path.join(out, f"{name}_inputs.png"),
            t,
            [
                ("f [N]", log.ctrl[:, :3], ["f1", "f2", "f3"]),
                ("m [N m]", log.ctrl[:, 3:6], ["m1", "m2", "m3"]),
            ],
            title=f"{name}: actuator inputs",
            t_switch=t_switch,
        ),
    ]
    if contact_force is not None and len(contact_force) == len(t):
        files.append(
            time_series(
                os.path.join(out, f"{name}_contact_force.png"),
                t,
                [("normal force [N]", np.asarray(contact_force)[:, None], ["arm-cylinder"])],
                title=f"{name}: arm-cylinder contact force",
                t_switch=t_switch,
            )
        )
    return files
