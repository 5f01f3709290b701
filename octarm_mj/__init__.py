"""octarm_mj: the 3-section planar OctArm in MuJoCo, its analytic model and the
task-space controller of Kapadia & Walker."""

# First: the offscreen GL backend is chosen before mujoco is imported (octarm_mj.util.gl),
# and a numba cache folder where none could be written (octarm_mj.util.cache).
from octarm_mj.util.gl import INVALID_MUJOCO_GL  # noqa: I001
from octarm_mj.util import cache as _cache  # noqa: F401


# Everything else loads on first use (``octarm_mj.TaskSpaceController`` imports the
# controller then), so that ``import octarm_mj`` and the command lines' start-up stay light.
_LAZY = {
    **dict.fromkeys(("Gains", "TaskSpaceController"), "control.controller"),
    **dict.fromkeys(("MomentumObserver", "ObserverGains"), "control.observer"),
    **dict.fromkeys(
        ("CurlSubtask", "LimitSubtask", "PostureSubtask", "TimeSubtask", "WeightedSubtask", "ZeroSubtask"),
        "control.subtasks",
    ),
    **dict.fromkeys(("ConfigPath", "HoldPose", "MinJerk", "PaperPath"), "control.trajectory"),
    "SectionGrip": "control.vent",
    "SectionVent": "control.vent",
    **dict.fromkeys(
        (
            "bending_force",
            "coriolis",
            "damping_force",
            "dynamics_terms",
            "energy",
            "extension_force",
            "forward_dynamics",
            "gravity_force",
            "mass_matrix",
        ),
        "model.dynamics",
    ),  # fmt: skip
    **dict.fromkeys(("backbone", "jacobian", "jacobian_dot", "pose", "pose_jacobian"), "model.kinematics"),
    "ArmParams": "model.params",
    **dict.fromkeys(("SimLog", "simulate"), "plant.analytic"),
    "awgn": "plant.common",
    **dict.fromkeys(
        ("ctrl_from_tau", "estimate", "material_pose", "q_from_qpos", "qpos_from_q", "tau_from_ctrl"),
        "plant.mujoco.hardware",
    ),
    **dict.fromkeys(("build_mjcf", "Cylinder"), "plant.mujoco.mjcf"),
    "EpisodeConfig": "scenarios.config",
    **dict.fromkeys(
        ("ControllerSpec", "GoalSpec", "ModelErrors", "NoiseSpec", "ObjectSpec", "PlantSpec", "TimingSpec"),
        "scenarios.specs",
    ),
}


def __getattr__(name: str):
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
    "LimitSubtask",
    "PostureSubtask",
    "SectionGrip",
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
