"""octarm_mj: the 3-section planar OctArm in MuJoCo, its analytic model and the
task-space controller of Kapadia & Walker."""

import os as _os

# Offscreen rendering needs its GL backend chosen before mujoco is first imported. An
# invalid MUJOCO_GL would make ``import mujoco`` itself fail (even for --help or a run
# without video): it is remembered here, rendering is disabled for this process, and a
# run that asks for a video is refused with a line naming the value.
_GL_VALUES = ("egl", "osmesa", "glfw", "glx", "enable", "enabled", "on", "true", "1", "")
_GL_OFF = ("disable", "disabled", "off", "false", "0")
_gl = _os.environ.get("MUJOCO_GL")
INVALID_MUJOCO_GL: str | None = None
if _gl is not None and _gl.lower().strip() not in _GL_VALUES + _GL_OFF:
    INVALID_MUJOCO_GL = _gl
    _os.environ["MUJOCO_GL"] = "disable"
_os.environ.setdefault("MUJOCO_GL", "egl")

from octarm_mj.control.controller import Gains, TaskSpaceController  # noqa: E402
from octarm_mj.control.observer import MomentumObserver, ObserverGains  # noqa: E402
from octarm_mj.control.subtasks import CurlSubtask, PostureSubtask, TimeSubtask, WeightedSubtask, ZeroSubtask  # noqa: E402
from octarm_mj.control.trajectory import ConfigPath, HoldPose, MinJerk, PaperPath  # noqa: E402
from octarm_mj.control.vent import SectionVent  # noqa: E402
from octarm_mj.model.dynamics import (  # noqa: E402
    bending_force,
    coriolis,
    damping_force,
    dynamics_terms,
    energy,
    extension_force,
    forward_dynamics,
    gravity_force,
    mass_matrix,
)
from octarm_mj.model.kinematics import backbone, jacobian, jacobian_dot, pose, pose_jacobian  # noqa: E402
from octarm_mj.model.params import ArmParams  # noqa: E402
from octarm_mj.plant.analytic import SimLog, awgn, simulate  # noqa: E402
from octarm_mj.plant.mujoco.hardware import (  # noqa: E402
    ctrl_from_tau,
    estimate,
    material_pose,
    q_from_qpos,
    qpos_from_q,
    tau_from_ctrl,
)

_LAZY = {
    "build_mjcf": "plant.mujoco.mjcf",
    "Cylinder": "plant.mujoco.mjcf",
    "EpisodeConfig": "scenarios.config",
}


def __getattr__(name: str):
    # octarm_mj.plant.mujoco.mjcf is loaded on first use, so that `python -m octarm_mj.mjcf` runs
    # the module fresh (no runpy warning).
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'octarm_mj' has no attribute {name!r}")


__all__ = [
    "ArmParams",
    "Cylinder",
    "EpisodeConfig",
    "ConfigPath",
    "CurlSubtask",
    "Gains",
    "HoldPose",
    "MinJerk",
    "MomentumObserver",
    "ObserverGains",
    "PaperPath",
    "PostureSubtask",
    "SectionVent",
    "SimLog",
    "TaskSpaceController",
    "TimeSubtask",
    "WeightedSubtask",
    "ZeroSubtask",
    "awgn",
    "backbone",
    "bending_force",
    "build_mjcf",
    "coriolis",
    "ctrl_from_tau",
    "damping_force",
    "dynamics_terms",
    "energy",
    "estimate",
    "extension_force",
    "forward_dynamics",
    "gravity_force",
    "jacobian",
    "jacobian_dot",
    "mass_matrix",
    "material_pose",
    "pose",
    "pose_jacobian",
    "q_from_qpos",
    "qpos_from_q",
    "simulate",
    "tau_from_ctrl",
]
