"""octarm_mj: the 3-section planar OctArm, its analytic model and task-space controller."""

from .kinematics import backbone, jacobian, jacobian_dot, pose, pose_jacobian
from .params import ArmParams

__all__ = ["ArmParams", "backbone", "jacobian", "jacobian_dot", "pose", "pose_jacobian"]
