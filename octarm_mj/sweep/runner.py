"""Running a sweep's episodes on Dask distributed (a ``LocalCluster``, one single-threaded
worker process per core, or an existing scheduler): each episode's row is appended to
``results.csv`` as it finishes (:func:`run_sweep`), so an interrupted sweep keeps every
finished row and a resumed one runs the missing.
"""

from __future__ import annotations

import json
import os
import time
from typing import Any

from octarm_mj.sweep.cluster import close_quietly, start_local_cluster
from octarm_mj.sweep.design import FIELDS
from octarm_mj.sweep.store import ResultsStore, SweepError
from octarm_mj.util.interrupt import last_signal

__all__ = ["SCHEDULER_TIMEOUT_S", "episode_row", "run_sweep"]

SCHEDULER_TIMEOUT_S = 5.0  # [s] to reach a --scheduler before giving up


def episode_row(ep: dict[str, Any], max_wall: float | None = None) -> dict[str, Any]:
    """Run one drawn episode and return its results row (never raises); ``max_wall``
    [s]: its simulation ends with status timeout after that much wall time."""
    from octarm_mj.scenarios.base import run_episode
    from octarm_mj.util.interrupt import wall_limit

    t0 = time.perf_counter()
    try:
        with wall_limit(max_wall):
            m = run_episode(ep["config"])
    except Exception as exc:  # noqa: BLE001 - a crash is a result too
        m = {"success": False, "reason": "crashed", "status": f"crashed: {type(exc).__name__}: {exc}"}
    row: dict[str, Any] = {"episode": ep["episode"], **ep["knobs"]}
    if "success" not in m:
        m["success"] = m.get("reason") == "ok"
    crit = m.get("criteria") or {}
    failed = [k for k, c in crit.items() if not c.get("passed")]
    m["failed_criteria"] = ";".join(failed) if m.get("ran_to_end") else ""
    m.update(_saturation_columns(m))
    for k in FIELDS:
        if k not in row:
            row[k] = m.get(k, "")
    row["wall_s"] = time.perf_counter() - t0
    return row


def _saturation_columns(m: dict[str, Any]) -> dict[str, Any]:
    """A row's saturation: ``saturation_max_share``, the largest share [-] of control steps
    any motor spent at its limit in any phase, and ``tip_moment_saturation_hold``, the tip
    section's moment's share in the hold test (a grasp) or the carry (a carry); "" where
    the run has no such record."""
    by = m.get("saturation_share_by_phase") or {}
    shares = [v for phase in by.values() for v in phase.values() if v is not None]
    hold = by.get("hold test") or by.get("carry") or {}
    return {
        "saturation_max_share": max(shares) if shares else "",
        "tip_moment_saturation_hold": hold.get("moment3", ""),
    }


def run_sweep(
    eps: list[dict[str, Any]],
    out: str,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    resume: bool = False,
    overwrite: bool = False,
    progress: bool = True,
    design: dict[str, Any] | None = None,
    max_wall: float | None = None,
) -> str:
    """Run the episodes on Dask, appending rows to ``out/results.csv``; returns its path.

    The folder's safety (lock, manifest, refusals, atomic rows) is
    :class:`~octarm_mj.sweep.store.ResultsStore`'s; ``design`` is what its manifest
    records (default: the episodes themselves); ``max_wall`` [s] bounds each episode's
    simulation in wall time (:func:`episode_row`). Raises SweepError for a sweep that
    must not start, before any episode runs.
    """
    from distributed import Client, as_completed

    store = ResultsStore(out, design or {"episodes": eps}, FIELDS, resume=resume, overwrite=overwrite)
    cluster = client = None
    try:
        done = store.done()
        todo = [e for e in eps if e["episode"] not in done]
        with open(os.path.join(out, "episodes.json"), "w") as f:
            json.dump(eps, f)
        if not todo:
            return store.path
        if progress:
            print(
                f"starting {workers or os.cpu_count() or 1} Dask workers for {len(todo)} episodes ...",
                flush=True,
            )
        if scheduler:
            try:
                client = Client(scheduler, timeout=SCHEDULER_TIMEOUT_S)
            except (OSError, TimeoutError, ValueError, TypeError) as exc:
                store.discard_if_empty("episodes.json")
                raise SweepError(
                    f"cannot reach the Dask scheduler {scheduler!r} within {SCHEDULER_TIMEOUT_S:g} s "
                    f"({type(exc).__name__})"
                ) from None
        else:
            cluster, client = start_local_cluster(workers or os.cpu_count() or 1)
        t0 = time.perf_counter()
        futures = [
            client.submit(
                episode_row, e, max_wall, key=f"episode-{e['episode']}-{time.time_ns()}", pure=False
            )
            for e in todo
        ]
        for i, fut in enumerate(as_completed(futures), 1):
            if last_signal() is not None:  # a signal Python swallowed (e.g. in a fork's callbacks)
                raise KeyboardInterrupt
            row = fut.result()
            store.append(row)
            if progress:
                el = time.perf_counter() - t0
                print(
                    f"[{i}/{len(todo)}] episode {row['episode']}: {row['reason']} "
                    f"({el / i * (len(todo) - i):.0f} s left)",
                    flush=True,
                )
    finally:
        try:
            close_quietly(client, cluster)
        finally:
            store.close()
    return store.path
