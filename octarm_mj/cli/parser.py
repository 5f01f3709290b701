"""What the command lines share: a parser whose errors are one line and exit status 2, and
argument types that name the bad value."""

from __future__ import annotations

import argparse
import math
import re
import sys
from typing import Any, NoReturn

__all__ = ["Parser", "add_max_wall", "floats_arg", "number"]


# a negative number, or a comma list of numbers that starts with one ("-0.45,0,0.035")
_NEGATIVE_LIST = re.compile(r"-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?(,[^,]*)*")


class Parser(argparse.ArgumentParser):
    """argparse, with one-line errors and values that begin with a minus sign."""

    def error(self, message: str) -> NoReturn:
        """One line on stderr and exit status 2 (no usage dump)."""
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(2)

    def parse_known_args(self, args: Any = None, namespace: Any = None) -> Any:
        """As argparse's, but an option's value may start with a minus sign
        (``--object -0.45,0,0.035``, which argparse would take for an option)."""
        argv = list(sys.argv[1:] if args is None else args)
        takes_value = {
            s for a in self._actions if a.option_strings and a.nargs is None and a.const is None
            for s in a.option_strings
        }  # fmt: skip
        out: list[str] = []
        for tok in argv:
            if out and out[-1] in takes_value and _NEGATIVE_LIST.fullmatch(tok):
                out[-1] = f"{out[-1]}={tok}"
            else:
                out.append(tok)
        return super().parse_known_args(out, namespace)


def number(name: str, *, integer: bool = False, minimum: float | None = None, strict: bool = True):
    def conv(text: str):
        try:
            v = int(text) if integer else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{name} must be {'an integer' if integer else 'a number'}, got {text!r}"
            ) from None
        if not math.isfinite(v):
            raise argparse.ArgumentTypeError(f"{name} must be finite, got {text!r}")
        if minimum is not None and (v <= minimum if strict else v < minimum):
            rel = ">" if strict else ">="
            raise argparse.ArgumentTypeError(f"{name} must be {rel} {minimum:g}, got {text!r}")
        return v

    return conv


def floats_arg(name: str, labels: str):
    """A comma-separated list of len(labels.split(",")) finite numbers, e.g. "X,Y,R"."""
    n = len(labels.split(","))

    def conv(text: str) -> tuple[float, ...]:
        try:
            v = tuple(float(x) for x in text.split(","))
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be {labels} in metres, got {text!r}") from None
        if len(v) != n or not all(math.isfinite(x) for x in v):
            raise argparse.ArgumentTypeError(f"{name} must be {n} finite numbers {labels}, got {text!r}")
        return v

    return conv


def add_max_wall(ap: argparse.ArgumentParser, what: str) -> None:
    """The ``--max-wall S`` option: the wall-time limit [s] of ``what``
    (:func:`octarm_mj.util.interrupt.wall_limit`)."""
    ap.add_argument(
        "--max-wall",
        type=number("--max-wall", minimum=0),
        default=None,
        metavar="S",
        help=f"end {what} after S seconds of wall time (status timeout; the log so far is kept)",
    )
