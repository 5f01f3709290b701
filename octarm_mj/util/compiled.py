"""Compiled functions handed to compiled callers: a kernel's overload as a first-class
function (:func:`function_address`), and the exceptions raised inside such calls
(:func:`capture_unraisable`).

A compiled caller that takes a kernel as an argument calls it through its address;
calling the kernel by name would link a copy of it into the caller's module, which numba
optimizes again (seconds of compile time), and would tie the caller to that kernel: the
MuJoCo loop's stretches take the controller's step and a scenario's per-row hook this way,
so the loop names neither.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from numba import typeof, types
from numba.extending import typeof_impl

__all__ = ["FunctionAddress", "capture_unraisable", "entry_point", "function_address"]


class FunctionAddress(types.WrapperAddressProtocol):
    """One compiled overload of a kernel as a first-class function: the address of its C
    wrapper and its signature (numba's wrapper address protocol)."""

    def __init__(self, address: int, signature: Any) -> None:
        self._address, self._signature = address, signature
        self.numba_type = types.FunctionType(signature)

    def __wrapper_address__(self) -> int:
        return self._address

    def signature(self) -> Any:
        return self._signature


@typeof_impl.register(FunctionAddress)
def _typeof_function_address(val: FunctionAddress, c: Any) -> Any:
    """Its numba type, built once: numba's own typeof for the protocol builds a
    FunctionType from the signature at every call of a kernel that takes it (about
    0.1 ms for the controller's step, once per compiled stretch of the MuJoCo loop)."""
    return val.numba_type


_ADDRESSES: dict[tuple, FunctionAddress] = {}


def function_address(kernel: Any, args: tuple) -> FunctionAddress:
    """``kernel`` (a numba dispatcher) for the types of ``args``, compiled or loaded from
    numba's cache once per process, as a first-class function. An exception raised inside
    a call made this way does not propagate: numba hands it to ``sys.unraisablehook`` and
    the call returns 0 (catch it with :func:`capture_unraisable`)."""
    tys = tuple(typeof(a) for a in args)
    key = (id(kernel), tys)
    found = _ADDRESSES.get(key)
    if found is None:
        cres = _overload(kernel, tys)
        address = cres.library.get_pointer_to_function(cres.fndesc.llvm_cfunc_wrapper_name)
        found = _ADDRESSES[key] = FunctionAddress(address, cres.signature)
    return found


def entry_point(kernel: Any, args: tuple) -> Any:
    """The Python entry of ``kernel``'s overload for the types of ``args`` (compiled or
    loaded once): a call through it skips the dispatcher's typing of the arguments, which
    for a nested tuple of arrays costs about as much as the kernel itself. The caller
    must pass arguments of exactly those types."""
    return _overload(kernel, tuple(typeof(a) for a in args)).entry_point


def _overload(kernel: Any, tys: tuple) -> Any:
    """``kernel``'s compiled overload for the argument types ``tys`` (compiled, or loaded
    from numba's cache, on first use)."""
    if tys not in kernel.overloads:
        kernel.compile(tys)
    return kernel.overloads[tys]


_CAPTURE = threading.local()  # this thread's list while capture_unraisable is active
_PREVIOUS_HOOK: Any = None


def _unraisable(u: Any) -> None:
    """sys.unraisablehook while installed: into this thread's capture list, if any; else
    to the hook it replaced."""
    into = getattr(_CAPTURE, "into", None)
    if into is not None:
        into.append(u.exc_value)
    elif _PREVIOUS_HOOK is not None:
        _PREVIOUS_HOOK(u)


@contextmanager
def capture_unraisable(into: list) -> Iterator[None]:
    """Within the block, exceptions handed to ``sys.unraisablehook`` on this thread (those
    raised inside a call through :func:`function_address`) are appended to ``into``
    instead of printed; other threads' go to the hook as before. The first use installs a
    hook that forwards everything else to the one it replaced."""
    global _PREVIOUS_HOOK
    if sys.unraisablehook is not _unraisable:
        _PREVIOUS_HOOK, sys.unraisablehook = sys.unraisablehook, _unraisable
    outer = getattr(_CAPTURE, "into", None)
    _CAPTURE.into = into
    try:
        yield
    finally:
        _CAPTURE.into = outer
