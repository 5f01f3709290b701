"""Grasp planning on the analytic model: where a cylinder is touched, from which
configuration, on which side the arm wraps, and the wrap's null-space motion
(:mod:`.planner`, :mod:`.wrap`), for the objects of :mod:`.objects`.

Plans against the model, checks against the MuJoCo arm's collision geometry. May import
:mod:`octarm_mj.util`, :mod:`octarm_mj.model`, :mod:`octarm_mj.control` and
:mod:`octarm_mj.plant`.
"""
