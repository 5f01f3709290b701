"""The MuJoCo "hardware": the MJCF of the discretized hinge+slide backbone and its scene
(:mod:`.mjcf`, :mod:`.scene`), the joint and actuator maps and the PCC estimator
(:mod:`.hardware`, :mod:`.plant_io`), the control loop (:mod:`.loop`, ``run_mujoco``), its
compiled stretches (:mod:`.stretches`) and raw contact access inside compiled code
(:mod:`.mjraw`).

A scenario's per-step work enters the loop only through the hooks it passes in. May
import :mod:`octarm_mj.util`, :mod:`octarm_mj.model`, :mod:`octarm_mj.control` and
:mod:`octarm_mj.plant.analytic`.
"""
