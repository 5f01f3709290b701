"""The arm's analytic model: parameters (:class:`~.params.ArmParams`), the constant-curvature
kinematics of eqs. (1)-(3), the dynamics of eq. (4), the small dense linear algebra of the
compiled kernels, and batch identification of the model's parameters from a logged run.

This is the arm model the rest of the package takes its dimensions from. It may import
only :mod:`octarm_mj.util`.
"""
