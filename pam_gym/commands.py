"""The console scripts (``pam-eval``, ``pam-train``, ``pam-calibrate``, ``pam-tune``):
Ctrl-C from the first moment.

A console script imports its ``main`` before calling it, and ``pam_gym.eval`` takes
most of a second to import (pandas, the harness). A Ctrl-C in that time would end in a
``KeyboardInterrupt`` traceback, before the command's own handling exists. So the
scripts point here: this module imports nothing but the standard library, and each
function imports its command inside a ``try``, so a Ctrl-C at any point after
``import pam_gym`` (about 0.2 s: numpy and Gymnasium, which the package needs to
register its env) ends with one line on stderr and exit status 130.

Once the command has returned, Ctrl-C is ignored: its exit status is decided, and
Python's shutdown (joining threads and worker pools) is not cut short with a traceback.
"""

from __future__ import annotations

import importlib
import signal
import sys

__all__ = ["pam_calibrate", "pam_eval", "pam_train", "pam_tune"]


def _run(prog: str, module: str) -> int:
    code = 130
    try:
        code = importlib.import_module(module).main()
    except KeyboardInterrupt:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        sys.stderr.write(f"{prog}: interrupted (Ctrl-C) while starting; nothing ran\n")
    finally:
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    return code


def pam_eval() -> int:
    """The ``pam-eval`` console script (:func:`pam_gym.eval.cli.main`)."""
    return _run("pam-eval", "pam_gym.eval.cli")


def pam_train() -> int:
    """The ``pam-train`` console script (:func:`pam_gym.baselines.train.main`)."""
    return _run("pam-train", "pam_gym.baselines.train")


def pam_calibrate() -> int:
    """The ``pam-calibrate`` console script (:func:`pam_gym.eval.calibrate.main`)."""
    return _run("pam-calibrate", "pam_gym.eval.calibrate")


def pam_tune() -> int:
    """The ``pam-tune`` console script (:func:`pam_gym.eval.tune_cli.main`)."""
    return _run("pam-tune", "pam_gym.eval.tune_cli")
