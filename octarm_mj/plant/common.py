"""What both plants share: the sensor noise (:func:`awgn`, MATLAB ``awgn(x, snr,
'measured')`` per signal group, and its compiled kernel :func:`awgn_kernel`), a run's log
written to ``.npz`` (:func:`save_log`), and compiling a controller's kernels before a timed
loop (:func:`warm_up`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

__all__ = ["awgn", "awgn_kernel", "save_log", "warm_up"]


def awgn(x: np.ndarray, snr_db: float | None, rng: np.random.Generator, *, groups: int = 1) -> np.ndarray:
    """``x`` plus white Gaussian noise at ``snr_db`` relative to x's measured power.

    MATLAB ``awgn(x, snr, 'measured')``: noise power = mean(x^2) / 10^(snr/10), computed
    separately for each of ``groups`` equal consecutive parts of x (``groups=2`` on q
    treats the lengths and the curvatures as two signals). ``snr_db=None`` (or inf)
    returns x unchanged.
    """
    if snr_db is None or snr_db == math.inf:
        return np.asarray(x, float).copy()
    if not (math.isfinite(snr_db) and snr_db > 0):
        raise ValueError(f"snr_db must be > 0 dB, got {snr_db!r}")
    if isinstance(groups, bool) or not isinstance(groups, (int, np.integer)) or groups < 1:
        raise ValueError(f"awgn: groups must be an integer >= 1, got {groups!r}")
    xv = np.ascontiguousarray(x, dtype=float)
    if xv.ndim != 1 or xv.shape[0] % groups:
        raise ValueError(f"awgn: x of shape {xv.shape} does not split into {groups} groups")
    out = np.empty_like(xv)
    awgn_kernel(xv, groups, 10.0 ** (-snr_db / 10.0), rng.standard_normal(xv.shape[0]), out)
    return out


@njit(cache=True)
def awgn_kernel(x, groups, ratio, z, out):  # pragma: no cover - compiled
    n = x.shape[0] // groups
    for g in range(groups):
        p = 0.0
        for i in range(g * n, (g + 1) * n):
            p += x[i] * x[i]
        sig = math.sqrt(p / n * ratio)
        for i in range(g * n, (g + 1) * n):
            out[i] = x[i] + sig * z[i]


def warm_up(controller: Any, q: np.ndarray, qd: np.ndarray) -> None:
    """Compile the kernels a controller uses (first call only) outside a timed loop.

    The call goes to a deep copy, so the controller's own state is untouched; an error is
    ignored here (the loop meets it again and reports it).
    """
    import copy

    try:
        copy.deepcopy(controller).torque(0.0, q, qd)
    except (ValueError, FloatingPointError, np.linalg.LinAlgError):
        pass


def save_log(log: Any, path: str, *, compressed: bool = True, **extra: np.ndarray) -> None:
    """Every array attribute of a log, its status and message (and ``extra``) to ``.npz``."""
    arrays: dict[str, Any] = {k: v for k, v in log.__dict__.items() if isinstance(v, np.ndarray)}
    arrays.update(extra)
    arrays.update(status=np.asarray(log.status), message=np.asarray(log.message))
    import zipfile

    # np.savez_compressed's layout (one .npy per array), at zlib level 1: 1.4x faster to
    # write than its default level 6 for the default grasp's log, at the same size (the
    # logged floats hardly compress).
    method = zipfile.ZIP_DEFLATED if compressed else zipfile.ZIP_STORED
    with zipfile.ZipFile(path, "w", compression=method, compresslevel=1 if compressed else None) as zf:
        for name, arr in arrays.items():
            with zf.open(name + ".npy", "w", force_zip64=True) as f:
                np.lib.format.write_array(f, np.asanyarray(arr), allow_pickle=False)
