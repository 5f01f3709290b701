"""The plants a controller drives: the analytic model itself (:mod:`.analytic`: RK4, a
zero-order hold, sensor noise) and the MuJoCo arm (:mod:`.mujoco`).

A plant calls only ``controller.torque(t, q, qd) -> tau``; it knows no scenario. It may
import :mod:`octarm_mj.util`, :mod:`octarm_mj.model` and :mod:`octarm_mj.control`.
"""
