"""MuJoCo from compiled code: ``mj_step`` and a clock as ctypes functions, and the
contacts read straight from ``mjData``.

:func:`mj_step_function` is the ``mj_step`` of the ``libmujoco`` the Python bindings loaded
(the same library, so the same global state: warning handlers, plugins), found in
``/proc/self/maps``; :func:`clock_function` is libc's ``clock_gettime``. Compiled code
takes both as arguments (first-class functions), so it stays cacheable.

The Python bindings build their views of ``data.contact`` and ``data.efc_force`` anew on
every access, and ``data.ncon`` is not an array, so compiled code cannot follow them from
step to step. :class:`RawContacts` reads the few fields a contact test needs from the
``mjData`` struct itself: ``ncon``, the ``contact`` and ``efc_force`` pointers (which move
as the arena is rebuilt each step). The offsets are those of the installed MuJoCo's
``mjdata.h`` (:data:`LAYOUTS`, by version, from ``offsetof`` on the wheel's own headers)
and are checked against the bindings' values when a reader is made and before each
compiled stretch; with another MuJoCo version, or a failed check, there is no reader and
the loop stays in Python.
"""

from __future__ import annotations

import ctypes
import os
from typing import Any

import mujoco
import numpy as np
from numba import carray, njit, types
from numba.extending import intrinsic

__all__ = [
    "ARENA_GUARD",
    "CLOCK_MONOTONIC",
    "LAYOUTS",
    "RawContacts",
    "addresses",
    "clock_function",
    "mj_step_function",
    "raw_arm_contacts",
]

# offsetof(mjData, field) and the mjContact layout [bytes], x86_64 / aarch64 Linux
LAYOUTS: dict[str, dict[str, int]] = {
    "4.1.0": {
        "ncon": 160560,
        "contact": 161496,
        "efc_force": 162112,
        "contact_size": 320,
        "c_dist": 0,
        "c_pos": 8,
        "c_dim": 264,
        "c_geom": 276,
        "c_efc_address": 312,
    },
}


# The loop's compiled stretches run while MuJoCo's arena use (its peak, stack included)
# stays below this fraction of the model's arena; beyond, the Python loop (where a fatal
# error is a mujoco.FatalError) takes over.
ARENA_GUARD = 0.5

_STEP: Any = None
_STEP_SEARCHED = False


def mj_step_function() -> Any:
    """``mj_step`` of the ``libmujoco`` the bindings loaded, as a ctypes function taking
    (mjModel*, mjData*), or None where that library cannot be found (not Linux).

    Called this way, a MuJoCo *fatal* error (``mju_error``, e.g. the arena out of memory)
    is not turned into ``mujoco.FatalError``: MuJoCo's default handler ends the process.
    The loop therefore leaves the compiled stretches once the arena has been half full
    (:data:`ARENA_GUARD`)."""
    global _STEP, _STEP_SEARCHED
    if not _STEP_SEARCHED:
        _STEP_SEARCHED = True
        try:
            with open(f"/proc/{os.getpid()}/maps") as f:
                for line in f:
                    fields = line.split(None, 5)  # the path (6th field) may hold spaces
                    name = fields[5].strip() if len(fields) == 6 else ""
                    if os.path.basename(name).startswith("libmujoco.so"):
                        fn = ctypes.CDLL(name).mj_step
                        fn.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
                        fn.restype = None
                        _STEP = fn
                        break
        except (OSError, AttributeError):
            _STEP = None
    return _STEP


_CLOCK: Any = None


def clock_function() -> Any:
    """libc's ``clock_gettime`` as a ctypes function (clock id, timespec*), or None."""
    global _CLOCK
    if _CLOCK is None:
        try:
            fn = ctypes.CDLL(None).clock_gettime
        except (OSError, AttributeError):
            return None
        fn.argtypes = [ctypes.c_int, ctypes.c_void_p]
        fn.restype = ctypes.c_int
        _CLOCK = fn
    return _CLOCK


CLOCK_MONOTONIC = 1  # Linux's id; time.perf_counter's clock


def addresses(model: mujoco.MjModel, data: mujoco.MjData) -> tuple[int, int]:
    """The raw mjModel* and mjData* of the bindings' objects."""
    return int(model._address), int(data._address)


def _pointer_cast(dtype: Any) -> Any:
    """An intrinsic casting an int64 address to a pointer to ``dtype`` (for numba.carray)."""

    def cast(typingctx: Any, addr: Any) -> Any:
        sig = types.CPointer(dtype)(types.int64)

        def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
            return builder.inttoptr(args[0], context.get_value_type(signature.return_type))

        return sig, codegen

    return intrinsic(cast)


_f64_ptr = _pointer_cast(types.float64)
_i32_ptr = _pointer_cast(types.int32)


class RawContacts:
    """Views of one ``mjData``'s ``ncon`` (1,) int32 and its ``contact`` and ``efc_force``
    pointers (1,) int64, plus the layout (``lay``: int64 array for the kernels). Make it
    with :meth:`make` (None where the layout is unknown or does not check out)."""

    def __init__(self, data: mujoco.MjData, layout: dict[str, int]) -> None:
        a = int(data._address)
        self.data = data
        self.ncon = np.ctypeslib.as_array((ctypes.c_int32 * 1).from_address(a + layout["ncon"]))
        self.contact = np.ctypeslib.as_array((ctypes.c_int64 * 1).from_address(a + layout["contact"]))
        self.efc_force = np.ctypeslib.as_array((ctypes.c_int64 * 1).from_address(a + layout["efc_force"]))
        self.lay = np.array(
            [layout[k] for k in ("contact_size", "c_dist", "c_pos", "c_dim", "c_geom", "c_efc_address")],
            dtype=np.int64,
        )

    @staticmethod
    def make(data: mujoco.MjData) -> RawContacts | None:
        layout = LAYOUTS.get(mujoco.__version__)
        if layout is None:
            return None
        raw = RawContacts(data, layout)
        return raw if raw.check() else None

    def check(self) -> bool:
        """The fields read agree with the bindings' at the data's current state."""
        d = self.data
        if int(self.ncon[0]) != d.ncon:
            return False
        if d.ncon > 0 and int(self.contact[0]) != d.contact.dist.ctypes.data:
            return False
        return not (d.nefc > 0 and int(self.efc_force[0]) != d.efc_force.ctypes.data)


@njit(cache=True)
def raw_arm_contacts(
    ncon, cptr, eptr, lay, cid, mask, elliptic, out_pos, out_f
):  # pragma: no cover - compiled
    """``scenarios.contact._arm_contact_kernel`` on the raw struct: the arm-cylinder
    contacts' count, smallest signed distance [m] (inf without), positions into out_pos
    and normal forces [N] into out_f (``ncon``, ``cptr``, ``eptr``: RawContacts' views;
    out_pos, out_f at least (ncon, 3) and (ncon,))."""
    n = ncon[0]
    m = 0
    dmin = np.inf
    if n == 0:
        return m, dmin
    size, o_dist, o_pos, o_dim, o_geom, o_efc = lay[0], lay[1], lay[2], lay[3], lay[4], lay[5]
    cf = carray(_f64_ptr(cptr[0]), (n * size // 8,))
    ci = carray(_i32_ptr(cptr[0]), (n * size // 4,))
    n_efc = 0
    for i in range(n):
        a = ci[(i * size + o_efc) // 4]
        dm = ci[(i * size + o_dim) // 4]
        n_efc = max(n_efc, a + 2 * dm)
    ef = carray(_f64_ptr(eptr[0]), (max(n_efc, 1),))
    for i in range(n):
        b4 = i * size // 4
        g0, g1 = ci[b4 + o_geom // 4], ci[b4 + o_geom // 4 + 1]
        if not ((g0 == cid and mask[g1]) or (g1 == cid and mask[g0])):
            continue
        b8 = i * size // 8
        for j in range(3):
            out_pos[m, j] = cf[b8 + o_pos // 8 + j]
        dmin = min(dmin, cf[b8 + o_dist // 8])
        a = ci[b4 + o_efc // 4]
        dim = ci[b4 + o_dim // 4]
        f = 0.0
        if a >= 0:
            if elliptic or dim == 1:
                f = ef[a]
            else:
                for e in range(2 * (dim - 1)):
                    f += ef[a + e]
        out_f[m] = abs(f)
        m += 1
    return m, dmin
