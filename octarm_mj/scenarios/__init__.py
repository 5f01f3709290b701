"""The scenario registry: every scenario by name, for ``run``, ``sweep`` and ``config``.

A scenario is a module of this package with a ``run(cfg, *, out=None, video=False,
progress=False) -> ScenarioResult`` function (see :mod:`octarm_mj.scenarios.base`) and an
entry in :data:`REGISTRY` (its name, the module, what it does, the plant it runs on and
its defaults). This module holds only that data and imports nothing of the package at
import time, so that :mod:`octarm_mj.scenarios.config` can validate names against it without an
import cycle; :func:`get` imports a scenario's module on first use.

    >>> from octarm_mj.scenarios import names, run_episode
    >>> names()
    ('paper', 'tip', 'grasp', 'carry')

Adding a scenario: write ``octarm_mj/scenarios/NAME.py`` (or a subpackage ``NAME/``
with a ``scenario`` module) with ``run`` and ``summary_lines``, then add a
:class:`ScenarioInfo` here.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass
from types import ModuleType
from typing import Any

__all__ = ["REGISTRY", "ScenarioInfo", "get", "info", "names"]  # and, lazily, run_episode


@dataclass(frozen=True)
class ScenarioInfo:
    """What the command line, the sweep and the episode configuration know of a scenario.

    Attributes:
        name: its name on the command line (``--scenario NAME``).
        module: the module (in this package) with its ``run`` and ``summary_lines``.
        description: one line.
        plant: "analytic" (the model itself, :mod:`octarm_mj.plant.analytic`) or "mujoco".
        adaptation: default of the online stiffness identification (True/False), or None
            where the scenario runs the paper's law only.
        default_duration: simulated time [s] when the configuration gives none (None: the
            scenario ends itself).
        switch: whether ``switch_at`` (a timed switch to the grasping mode) applies.
        scene: whether the scenario has a cylinder to grasp (a placement, ``object_x``,
            ``object_y``, applies) and renders a video.
        goal: whether the scenario moves the object to a goal (``goal_x``, ``goal_y``).
    """

    name: str
    module: str
    description: str
    plant: str
    adaptation: bool | None
    default_duration: float | None
    switch: bool
    scene: bool = False
    goal: bool = False


REGISTRY: dict[str, ScenarioInfo] = {
    s.name: s
    for s in (
        ScenarioInfo(
            "paper",
            "paper",
            "the paper's Section V (eq. (25), then the grasping mode) on the analytic model",
            "analytic",
            None,
            40.0,
            True,
        ),
        ScenarioInfo(
            "tip",
            "tip",
            "the paper's phase 1 (eq. (25)) on the MuJoCo arm",
            "mujoco",
            False,
            20.0,
            False,
        ),
        ScenarioInfo(
            "grasp",
            "grasp.scenario",
            "approach a cylinder, switch on contact, wrap it, hold it against pushes (MuJoCo)",
            "mujoco",
            True,
            None,
            True,
            scene=True,
        ),
        ScenarioInfo(
            "carry",
            "carry.scenario",
            "grasp a cylinder, carry it across the table to a goal, release it, retract (MuJoCo)",
            "mujoco",
            True,
            None,
            False,
            scene=True,
            goal=True,
        ),
    )
}


def names() -> tuple[str, ...]:
    """The registered scenario names, in registry order."""
    return tuple(REGISTRY)


def info(name: str) -> ScenarioInfo:
    """The :class:`ScenarioInfo` of ``name`` (ValueError naming the choices if unknown)."""
    try:
        return REGISTRY[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown scenario {name!r}; choose one of {', '.join(REGISTRY)}") from None


def get(name: str) -> ModuleType:
    """The module of scenario ``name`` (imported on first use)."""
    return importlib.import_module(f"{__name__}.{info(name).module}")


def __getattr__(attr: str) -> Any:
    # run_episode lives in .base (which imports octarm_mj.scenarios.config); loading it lazily keeps
    # this registry free of package imports.
    if attr in ("run_episode", "ScenarioResult"):
        return getattr(importlib.import_module(f"{__name__}.base"), attr)
    raise AttributeError(f"module {__name__!r} has no attribute {attr!r}")
