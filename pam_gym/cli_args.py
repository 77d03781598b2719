"""The command-line pieces ``pam-eval`` (with its study flags) and ``pam-train`` share.

- :class:`ArgumentParser`: a bad argument is ONE line on stderr, exit status 2, no usage
  dump, and an option given twice is refused (argparse would keep the last one
  silently); :func:`fail` does the same for errors found after parsing.
- :func:`int_at_least`, :func:`seed`, :func:`positive_float`, :func:`folder`: argparse
  types that say what is wrong and what is valid (``--seeds: must be >= 1, got 0``).
  Integers are read exactly (``2e5`` is 200000, ``1e23`` is 10^23, ``1.5`` is refused)
  and stay below 2^63, the range of the int64 columns they are written to;
  :func:`parse_int` is the same check for values validated after parsing.
- :func:`check_writable_folder`: an output folder that can be written, checked (and
  created) before anything runs.
- :func:`interrupted`: the one line a command ends with on Ctrl-C (exit status 130);
  :func:`deferred_sigint`: a block a Ctrl-C does not cut in half (a file being saved).
- :func:`require_extra_or_exit`: a missing optional dependency as one line naming the
  ``pip install`` command (:mod:`pam_gym.extras`).
- :func:`add_model_arguments` and :func:`model_overrides`: ``--model``, ``--policy-hz``,
  ``--vecnormalize``, ``--no-vecnormalize``, resolved into controller overrides with
  every model found and loaded first (:mod:`pam_gym.baselines.files`).

The module sits in the core package, not in ``pam_gym.eval``, so that ``pam-train``
uses it without importing the evaluation harness (pandas, matplotlib), and so that
``pam_gym.eval.cli`` and ``pam_gym.eval.robustness_cli`` both import it instead of each
other.
"""

from __future__ import annotations

import argparse
import math
import os
import shlex
import signal
import sys
import tempfile
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from decimal import Decimal, InvalidOperation
from pathlib import Path
from typing import Any, NoReturn

__all__ = [
    "INT_MAX",
    "ArgumentParser",
    "add_model_arguments",
    "check_writable_folder",
    "deferred_sigint",
    "fail",
    "folder",
    "int_at_least",
    "interrupted",
    "model_overrides",
    "one_line",
    "parse_int",
    "positive_float",
    "require_extra_or_exit",
    "seed",
]

#: The largest integer an option takes (2^63 - 1): seeds and counts are written to int64
#: columns (results.csv, cases.jsonl) and handed to numpy, which wrap or overflow above it.
INT_MAX = 2**63 - 1

#: Decimal digits beyond which an integer is out of range without being built (``1e999999``
#: would otherwise take minutes to convert).
_MAX_DIGITS = 40


class ArgumentParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose errors are one line and exit status 2, and which
    refuses an option given twice (``--seeds 2 --seeds 3``, ``--plots --no-plots``,
    ``--controller pid --controller smc``: argparse would keep the last one)."""

    def error(self, message: str) -> NoReturn:
        """Print ``PROG: error: MESSAGE (see PROG --help)`` and exit 2."""
        self.exit(2, f"{self.prog}: error: {one_line(message)} (see {self.prog} --help)\n")

    def parse_known_args(self, args: Sequence[str] | None = None,  # type: ignore[override]
                         namespace: argparse.Namespace | None = None
                         ) -> tuple[argparse.Namespace, list[str]]:
        """``argparse``'s, with the record of the options seen reset for this call."""
        self._given: dict[argparse.Action, list[str]] = {}
        return super().parse_known_args(args, namespace)

    def _get_values(self, action: argparse.Action, arg_strings: list[str]) -> Any:
        # argparse calls this once per occurrence of an option, before storing its value.
        given = getattr(self, "_given", None)
        if action.option_strings and given is not None:
            if action in given:
                values = (f" ({shlex.join(given[action])}, then {shlex.join(arg_strings)})"
                          if given[action] or arg_strings else "")
                many = ", with all its values after one flag" if action.nargs in ("+", "*") \
                    else ""
                raise argparse.ArgumentError(action, f"given twice{values}; give it once{many}")
            given[action] = list(arg_strings)
        return super()._get_values(action, arg_strings)


def one_line(message: object) -> str:
    """A message (or an exception's text) with its whitespace runs folded to one space."""
    return " ".join(str(message).split())


def fail(prog: str, message: object) -> NoReturn:
    """Print ``PROG: error: MESSAGE`` (one line) on stderr and exit with status 2."""
    sys.stderr.write(f"{prog}: error: {one_line(message)}\n")
    raise SystemExit(2)


def interrupted(prog: str, where: str = "") -> int:
    """Say ``PROG: interrupted (Ctrl-C)[ WHERE]`` on stderr, one line; return 130.

    :param where: what was going on and what is left, e.g. ``before anything ran``.
    """
    sys.stderr.write(f"{prog}: interrupted (Ctrl-C){' ' + where if where else ''}\n")
    return 130


@contextmanager
def deferred_sigint() -> Iterator[None]:
    """Run the block whole: a Ctrl-C inside raises ``KeyboardInterrupt`` after it.

    For writing a file that must not be left half written. torch, for one, turns a
    ``KeyboardInterrupt`` in the middle of writing a zip (an SB3 model) into a
    ``RuntimeError`` about the zip's end, a traceback instead of the command's Ctrl-C
    handling. Signals reach the main thread only: elsewhere the block runs as it is.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    old = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.default_int_handler if old is None else old)
    if caught:
        raise KeyboardInterrupt


def _bound(value: int) -> str:
    return "2^63 - 1" if value == INT_MAX else str(value)


def parse_int(text: object, minimum: int, maximum: int = INT_MAX, what: str = "") -> int:
    """``text`` as an integer in ``[minimum, maximum]``, read exactly.

    ``"200000"``, ``"2e5"``, ``"1_000"`` and ``"3.0"`` are integers; ``"1.5"``, ``"nan"``,
    ``"1e400"`` (out of range) are not accepted. Python ints pass through (not bools).

    :param what: the valid values in words for the message (default ``an integer from
        MINIMUM to MAXIMUM``).
    :raises ValueError: the message names the value and the valid range, without the
        option's name (``must be >= 1, got 0 (an integer from 1 to 2^63 - 1)``).
    """
    span = what or f"an integer from {minimum} to {_bound(maximum)}"
    if isinstance(text, bool) or not isinstance(text, (int, str)):
        raise ValueError(f"{text!r} is not an integer; pass {span}")
    if isinstance(text, int):
        value = text
    else:
        try:
            number = Decimal(text.strip())
        except (InvalidOperation, ValueError):
            number = Decimal("NaN")
        if not number.is_finite() or (number.adjusted() <= _MAX_DIGITS
                                      and number != number.to_integral_value()):
            raise ValueError(f"{text!r} is not an integer; pass {span}")
        if number.adjusted() > _MAX_DIGITS:
            side = "<=" if number > 0 else ">="
            raise ValueError(f"must be {side} {_bound(maximum if number > 0 else minimum)}, "
                             f"got {text.strip()} ({span})")
        value = int(number)
    shown = str(text).strip()
    if value < minimum:
        raise ValueError(f"must be >= {_bound(minimum)}, got {shown} ({span})")
    if value > maximum:
        raise ValueError(f"must be <= {_bound(maximum)}, got {shown} ({span})")
    return value


def int_at_least(minimum: int, maximum: int = INT_MAX,
                 what: str = "") -> Callable[[str], int]:
    """An argparse type: an integer in ``[minimum, maximum]`` (:func:`parse_int`), else an
    error naming the value and the range (``'1.5' is not an integer``, ``must be >= 1,
    got 0``)."""

    def parse(text: str) -> int:
        try:
            return parse_int(text, minimum, maximum, what)
        except ValueError as err:
            raise argparse.ArgumentTypeError(str(err)) from None

    return parse


#: What a seed may be, in words, for the messages.
SEED_RANGE = "a seed is an integer from 0 to 2^63 - 1"


def seed(text: str) -> int:
    """An argparse type: a seed, an integer in ``[0, 2^63)``."""
    return int_at_least(0, INT_MAX, SEED_RANGE)(text)


def folder(text: str) -> str:
    """An argparse type: a folder name that is not empty (``--out ""`` would otherwise mean
    "no output" to one command and "this folder" to another)."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"{text!r} is an empty folder name; pass a folder, "
                                         "e.g. results/run1")
    if "\0" in text:
        raise argparse.ArgumentTypeError(f"{text!r} holds a NUL character; pass a folder "
                                         "name without it")
    return text


def positive_float(text: str) -> float:
    """An argparse type: a finite number > 0 (a rate in Hz, a period in s)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value) or value <= 0.0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text}")
    return value


def check_writable_folder(path: str | Path, flag: str = "--out") -> Path:
    """Create ``path`` if needed and prove a file can be written in it.

    :param flag: the option's name, for the message.
    :raises ValueError: it cannot be created or written (``cannot write to --out 'x':
        Permission denied``).
    """
    if not str(path).strip():
        raise ValueError(f"{flag} {str(path)!r} is an empty folder name; pass a folder, "
                         "e.g. results/run1")
    where = Path(path)
    try:
        where.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=where, prefix=".pam-gym-", delete=True):
            pass
    except (OSError, ValueError) as err:  # ValueError: a NUL byte in the name
        why = err.strerror if isinstance(err, OSError) and err.strerror else err
        raise ValueError(f"cannot write to {flag} {str(path)!r}: {why}; pass a folder "
                         "you can write to") from None
    return where


def require_extra_or_exit(prog: str, extra: str, feature: str) -> None:
    """:func:`pam_gym.extras.require_extra`, as one line and exit status 2."""
    from pam_gym.extras import MissingExtraError, require_extra

    try:
        require_extra(extra, feature)
    except MissingExtraError as err:
        fail(prog, err)


# --- trained models -------------------------------------------------------------------
def add_model_arguments(parser: argparse.ArgumentParser) -> None:
    """Add ``--model``, ``--policy-hz``, ``--vecnormalize`` and ``--no-vecnormalize``.

    Each takes ``VALUE`` (with one controller that has a model) or ``NAME=VALUE`` per
    controller; see :func:`model_overrides`.
    """
    g = parser.add_argument_group(
        "trained models", "for the RL controllers (ppo, sac, td3): a pam-train run "
        "folder or zip, an rl-zoo3 run folder (logs/ALGO/PAM-Track-v0_N), or any SB3 zip "
        "with --policy-hz and --vecnormalize/--no-vecnormalize")
    g.add_argument("--model", nargs="+", metavar="PATH|NAME=PATH",
                   help="the model to evaluate: PATH with one --controller, or NAME=PATH "
                   "per controller (default: the shipped one)")
    g.add_argument("--policy-hz", nargs="+", metavar="HZ|NAME=HZ",
                   help="the rate the model was trained at (its env's control_hz); needed "
                   "for a zip with no pam-train model card or rl-zoo3 config beside it")
    g.add_argument("--vecnormalize", nargs="+", metavar="PKL|NAME=PKL",
                   help="the VecNormalize statistics of a zip with nothing beside it that "
                   "says how it was trained")
    g.add_argument("--no-vecnormalize", nargs="*", metavar="NAME",
                   help="the model (or the named ones) was trained on raw observations")


def _per_controller(flag: str, items: Sequence[str] | None, names: Sequence[str],
                    prog: str, controllers: Sequence[str] = ()) -> dict[str, str]:
    """``VALUE`` (exactly one candidate) or ``NAME=VALUE`` items -> {name: value}.

    A ``=`` counts as ``NAME=`` only when the part before it is a controller's name (a
    path may hold ``=`` itself); ``names`` are those the flag may be given for.
    """
    out: dict[str, str] = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if sep and name in controllers and name not in names:
            fail(prog, f"{flag} {item}: controller {name!r} has no --model")
        if not (sep and name in names):
            if len(names) != 1 or len(items) != 1:
                what = "--controller" if flag == "--model" else "--model"
                fail(prog, f"{flag} {item}: a bare value needs exactly one {what} "
                     f"(given: {' '.join(names) or 'none'}); with several, pass "
                     f"{flag} NAME=VALUE for each")
            name, value = names[0], item
        if name in out:
            fail(prog, f"{flag} given twice for {name!r}")
        if not value:
            fail(prog, f"{flag} {item}: empty value")
        out[name] = value
    return out


def model_overrides(args: argparse.Namespace, prog: str = "pam-eval"
                    ) -> dict[str, dict[str, Any]]:
    """Controller overrides from ``--model`` and friends, every model checked first.

    Each policy controller among ``args.controller`` (``ppo``, ``sac``, ``td3``, and any
    controller given a ``--model``) is built once here, so a missing ``rl`` extra, a
    missing file, a model of another algorithm, a zip that does not load, or a model
    whose ``VecNormalize`` statistics are missing stops the command before anything
    runs: one line, exit status 2.

    :param args: parsed arguments with ``controller``, ``model``, ``policy_hz``,
        ``vecnormalize`` and ``no_vecnormalize`` (:func:`add_model_arguments`).
    :returns: ``{controller: {"model_path": ..., "policy_hz": ..., "vecnormalize": ...}}``
        for each controller with a ``--model``, with absolute paths (workers of a study
        need not start in this folder) and the values the model was resolved to, so
        every worker loads exactly the checked files.
    """
    from pam_gym.baselines.families import FAMILY_NAMES
    from pam_gym.extras import MissingExtraError

    ctrls = list(getattr(args, "controller", None) or [])
    models = _per_controller("--model", getattr(args, "model", None), ctrls, prog)
    with_model = [c for c in ctrls if c in models]
    rates = {k: _rate(v, prog) for k, v in _per_controller(
        "--policy-hz", getattr(args, "policy_hz", None), with_model, prog, ctrls).items()}
    stats = _per_controller("--vecnormalize", getattr(args, "vecnormalize", None),
                            with_model, prog, ctrls)
    raw = getattr(args, "no_vecnormalize", None)
    if raw is not None:
        if not with_model:
            fail(prog, "--no-vecnormalize needs --model")
        bad = [n for n in raw if n not in with_model]
        twice = [n for i, n in enumerate(raw) if n in raw[:i]]
        if twice:
            fail(prog, f"--no-vecnormalize {' '.join(raw)}: {twice[0]!r} given twice; "
                 "name each controller once")
        if bad:
            fail(prog, f"--no-vecnormalize {' '.join(bad)}: not among the controllers with "
                 f"a --model ({' '.join(with_model)})")
        raw = raw or with_model
        both = [n for n in raw if n in stats]
        if both:
            fail(prog, f"--vecnormalize and --no-vecnormalize both given for {both[0]!r}")
    raw = list(raw or [])

    from pam_gym import controllers
    from pam_gym.baselines import POLICIES_DIR
    from pam_gym.baselines.files import shipped_seeds

    out: dict[str, dict[str, Any]] = {}
    for name in ctrls:
        if name not in models and name not in FAMILY_NAMES:
            continue
        if (name not in models and shipped_seeds(name)
                and not (POLICIES_DIR / name / "model.zip").is_file()):
            continue  # only seeds shipped: built and checked by eval.aggregate.seed_specs
        kwargs: dict[str, Any] = {}
        where = ""
        if name in models:
            path = models[name]
            where = f"--model {path}: "
            if not (Path(path).exists() or Path(path + ".zip").exists()):
                fail(prog, f"{where}no such file or folder {path!r} (nor {path}.zip)")
            kwargs["model_path"] = os.path.abspath(path)
            if name in rates:
                kwargs["policy_hz"] = rates[name]
            if name in stats:
                kwargs["vecnormalize"] = os.path.abspath(stats[name])
            elif name in raw:
                kwargs["vecnormalize"] = False
        try:
            ctrl = controllers.make(name, **kwargs)
        except MissingExtraError as err:
            fail(prog, err)
        except (OSError, ImportError, ValueError, TypeError) as err:
            if name in models and name not in FAMILY_NAMES and "model_path" in str(err):
                fail(prog, f"{where}controller {name!r} takes no model ({err}); --model is for "
                     f"the policy controllers {', '.join(FAMILY_NAMES)}")
            fail(prog, f"{where}{err}")
        files = getattr(ctrl, "files", None)
        if name in models and files is not None:
            kwargs = {"model_path": str(files.model), "policy_hz": float(files.policy_hz),
                      "vecnormalize": str(files.vecnormalize) if files.vecnormalize
                      else False}
        if name in models:
            out[name] = kwargs
    return out


def _rate(text: str, prog: str) -> float:
    try:
        return positive_float(text)
    except argparse.ArgumentTypeError as err:
        fail(prog, f"--policy-hz {text}: {err}")
