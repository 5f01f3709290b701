"""Seeded robustness sweeps: the designs and their Latin-hypercube draw (:mod:`.design`),
running the episodes on Dask (:mod:`.runner`, :mod:`.cluster`), the results folder's
safety (:mod:`.store`) and the summary (:mod:`.summary`). ``python -m octarm_mj.sweep``
is its command line (:mod:`octarm_mj.cli.sweep`).

May import every layer below it (util, model, control, plant, planning, render,
scenarios); the episodes are run through :func:`octarm_mj.scenarios.run_episode`.
"""

from octarm_mj.sweep.design import DESIGNS, FIELDS, OBJECT_RANGES, RANGES, draw_episodes
from octarm_mj.sweep.runner import episode_row, run_sweep
from octarm_mj.sweep.store import ResultsStore, SweepError
from octarm_mj.sweep.summary import summarize, wilson_interval

__all__ = [
    "DESIGNS",
    "FIELDS",
    "OBJECT_RANGES",
    "RANGES",
    "ResultsStore",
    "SweepError",
    "draw_episodes",
    "episode_row",
    "run_sweep",
    "summarize",
    "wilson_interval",
]
