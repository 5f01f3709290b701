"""octarm_mj: the 3-section planar OctArm in MuJoCo, its analytic model and the
task-space controller of Kapadia & Walker."""

# First: the offscreen GL backend is chosen before mujoco is imported (octarm_mj.util.gl).
from octarm_mj.util.gl import INVALID_MUJOCO_GL  # noqa: I001


from octarm_mj.control.controller import Gains, TaskSpaceController
from octarm_mj.control.observer import MomentumObserver, ObserverGains
from octarm_mj.control.subtasks import CurlSubtask, PostureSubtask, TimeSubtask, WeightedSubtask, ZeroSubtask
from octarm_mj.control.trajectory import ConfigPath, HoldPose, MinJerk, PaperPath
from octarm_mj.control.vent import SectionVent
from octarm_mj.model.dynamics import (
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
from octarm_mj.model.kinematics import backbone, jacobian, jacobian_dot, pose, pose_jacobian
from octarm_mj.model.params import ArmParams
from octarm_mj.plant.analytic import SimLog, simulate
from octarm_mj.plant.common import awgn
from octarm_mj.plant.mujoco.hardware import (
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
    **{
        name: "scenarios.specs"
        for name in (
            "ControllerSpec",
            "GoalSpec",
            "ModelErrors",
            "NoiseSpec",
            "ObjectSpec",
            "PlantSpec",
            "TimingSpec",
        )
    },
}


def __getattr__(name: str):
    # octarm_mj.plant.mujoco.mjcf is loaded on first use, so that `python -m octarm_mj.mjcf` runs
    # the module fresh (no runpy warning).
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module 'octarm_mj' has no attribute {name!r}")


__all__ = [
    "INVALID_MUJOCO_GL",
    "ArmParams",
    "Cylinder",
    "EpisodeConfig",
    "ConfigPath",
    "ControllerSpec",
    "GoalSpec",
    "ModelErrors",
    "NoiseSpec",
    "ObjectSpec",
    "PlantSpec",
    "TimingSpec",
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
