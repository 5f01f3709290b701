"""The command lines' refusal, shared by the CLI tests: a bad input ends with exit code 2
and exactly one line on stderr, without a traceback."""

from __future__ import annotations

from collections.abc import Callable

import pytest


def refused(main: Callable[[list[str]], int], argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """Run ``main(argv)`` in-process; assert exit 2 and one stderr line without a
    traceback; return that line."""
    with pytest.raises(SystemExit) as exc:
        main(argv)
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err.count("\n") == 1 and "Traceback" not in err, err
    return err
