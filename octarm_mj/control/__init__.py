"""The controller: the paper's task-space law, eqs. (9)-(11), its gains, the
:class:`~.controller.TaskSpaceController` and its compiled step, the desired paths x_d(t),
the null-space sub-tasks g(t), online stiffness identification, the disturbance observer,
integral action and the section vent.

It reads the arm only through :mod:`octarm_mj.model`, and knows no plant: it may import
:mod:`octarm_mj.util` and :mod:`octarm_mj.model`.
"""
