"""The ``carry`` scenario (:mod:`.scenario`): a planned grasp, then carry, release and
retract (:mod:`.events`). Builds on :mod:`octarm_mj.scenarios.grasp`.
"""
