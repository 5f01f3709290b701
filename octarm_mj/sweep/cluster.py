"""The sweep's local Dask cluster: started with Ctrl-C left to this process, shut down
without the log lines of its own teardown.

When a cluster closes, its scheduler may stop before a worker's next heartbeat, and the
worker then logs "Failed to communicate with scheduler during heartbeat" with a
traceback; a nanny whose worker takes over 4 s to exit logs "Worker process still alive
... killing". Both describe the shutdown itself, not a lost result (every row is written
before it), so :func:`close_quietly` raises the ``distributed`` loggers to CRITICAL in
the workers and in this process for the teardown only. Errors while episodes run are
logged as before.
"""

from __future__ import annotations

import logging
import os
from typing import Any

from octarm_mj.util.interrupt import sigint_ignored

__all__ = ["close_quietly", "start_local_cluster"]

_LOGGER = "distributed"


def start_local_cluster(n_workers: int) -> tuple[Any, Any]:
    """A LocalCluster of ``n_workers`` single-threaded worker processes and its Client.

    The workers start with SIGINT ignored (a terminal's Ctrl-C reaches the whole process
    group; this process handles it and shuts them down), and the HTTP dashboard takes a
    free port (two sweeps at once do not compete for one). This process's environment is
    as it was before (Dask sets the workers' thread counts in it to spawn them).
    """
    from distributed import Client, LocalCluster

    env = dict(os.environ)
    try:
        with sigint_ignored():
            cluster = LocalCluster(
                n_workers=n_workers, threads_per_worker=1, processes=True, dashboard_address=":0"
            )
    finally:
        # Dask's nannies set their workers' variables (OMP_NUM_THREADS=1, ...) in this
        # process's environment before spawning them; the caller's is given back.
        for k in set(os.environ) - set(env):
            del os.environ[k]
        for k, v in env.items():
            if os.environ.get(k) != v:
                os.environ[k] = v
    return cluster, Client(cluster)


def _silence() -> None:
    logging.getLogger(_LOGGER).setLevel(logging.CRITICAL)


def close_quietly(client: Any | None, cluster: Any | None) -> None:
    """Close ``client`` and then ``cluster`` (either may be None) with the ``distributed``
    loggers at CRITICAL for the teardown (in the workers too, while they still answer)."""
    log = logging.getLogger(_LOGGER)
    level = log.level
    log.setLevel(logging.CRITICAL)
    try:
        if client is not None:
            if cluster is not None:  # our own workers; an external scheduler's are not ours to quiet
                try:
                    client.run(_silence)
                except Exception:  # noqa: BLE001 - a worker already gone has nothing to log
                    pass
            client.close()
        if cluster is not None:
            cluster.close()
    finally:
        log.setLevel(level)
