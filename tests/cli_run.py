"""Run a command's ``main(argv)`` in process, as the shell would see it: the tests of
pam-eval, pam-train and pam-tune share this one helper."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any


def exit_code(main: Callable[[list[str]], Any], argv: Sequence[str], capsys: Any
              ) -> tuple[int, str, str]:
    """``(exit code, stdout, stderr)`` of ``main(argv)``: its return value, or the code of
    the ``SystemExit`` it raised (argparse's exit 2), with what it printed (pytest's
    ``capsys``)."""
    try:
        code = main(list(argv))
    except SystemExit as stop:
        code = stop.code
    out, err = capsys.readouterr()
    return code, out, err
