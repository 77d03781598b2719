"""One writer per output folder, and one kind of output per folder.

``pam-eval`` writes two kinds of folder: an evaluation's (``results.csv``, ``report.md``,
figures) and a robustness study's (``study.json``, ``cases.jsonl``, ``cases.csv``,
``report.md``, figures). Both have a ``report.md``, and two runs writing one folder at
once mix their files, so a command holds :func:`own_folder` while it writes its
``--out``:

- **a lock**, :data:`LOCK_FILE`: an operating-system file lock (the ``filelock``
  package; ``fcntl.flock`` on Unix). A second writer is refused at once with who holds
  the folder: pid, host, command and start time, which the holder writes beside the
  lock in :data:`OWNER_FILE`. The operating system releases the lock when its process
  ends, however it ends (exit, an exception, Ctrl-C, SIGTERM, SIGKILL), so a killed run
  never blocks the next one; an owner file left behind by a killed run is overwritten.
- **a marker**, :data:`MARKER_FILE`: what the folder holds (``{"kind": "study"}`` or
  ``"evaluation"``). An evaluation refuses a study's folder and a study an evaluation's.
  A folder written before the marker existed is told by its files (``study.json``: a
  study; ``results.csv``: an evaluation) and gets its marker. A pam-train run's folder
  (its ``pam-train-run.json`` or ``model_card.json``; a shipped policy's folder too) is
  refused by both: it belongs to pam-train.

Within one process the ownership is reentrant: ``pam-eval`` holds it from the first file
to the report, and :func:`pam_gym.eval.robustness.run_study`, which takes it too when
called on its own, takes it again. The lock and marker files stay in the folder (the
lock file must stay: two processes lock the same file); the owner file is removed on
release.
"""

from __future__ import annotations

import json
import os
import shlex
import socket
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

__all__ = ["KINDS", "LOCK_FILE", "MARKER_FILE", "OWNER_FILE", "FolderBusyError",
           "folder_kind", "own_folder"]

LOCK_FILE = ".pam-gym.lock"
OWNER_FILE = ".pam-gym.owner.json"
MARKER_FILE = ".pam-gym-folder.json"

KINDS: dict[str, str] = {
    "evaluation": "an evaluation (pam-eval without --robustness or --sweep)",
    "study": "a robustness study (pam-eval --robustness or --sweep)",
    "training": "a pam-train run (or a shipped policy)",
    "calibration": "a calibration (pam-calibrate)",
}
"""The kinds of folder, and how a message names them."""

#: The kinds :func:`own_folder` writes (a training folder is pam-train's).
_OWNABLE = ("evaluation", "study", "calibration")

#: The files that tell a folder without a marker (written before it existed, or by
#: pam-train), in the order they are looked for.
_LEGACY = (("study.json", "study"), ("results.csv", "evaluation"),
           ("pam-train-run.json", "training"), ("model_card.json", "training"))


class FolderBusyError(ValueError):
    """Another process writes into the folder (the message names it)."""


_held: dict[str, list[Any]] = {}  # real path -> [lock, kind, depth]
_guard = threading.Lock()


def folder_kind(folder: str | os.PathLike[str]) -> str | None:
    """What a folder holds: a key of :data:`KINDS`, or None (nothing pam-eval wrote).

    :raises ValueError: a marker that cannot be read or names no known kind
    """
    folder = Path(folder)
    marker = folder / MARKER_FILE
    if marker.exists():
        try:
            kind = json.loads(marker.read_text(encoding="utf-8")).get("kind")
        except (OSError, ValueError, AttributeError) as err:
            raise ValueError(f"--out {str(folder)!r}: cannot read {MARKER_FILE} ({err}); "
                             "pass another --out") from None
        if kind not in KINDS:
            raise ValueError(f"--out {str(folder)!r}: {MARKER_FILE} names kind {kind!r}, "
                             f"not one of {', '.join(KINDS)}; pass another --out")
        return kind
    for name, kind in _LEGACY:
        if (folder / name).exists():
            return kind
    return None


@contextmanager
def own_folder(folder: str | os.PathLike[str], kind: str,
               command: str | None = None) -> Iterator[Path]:
    """Hold ``folder`` (created) as its one writer, as ``kind`` (module docs).

    :param folder: the ``--out`` folder
    :param kind: ``"evaluation"``, ``"study"`` or ``"calibration"``
    :param command: what the owner file names as the holder's command (default: this
        process's command line)
    :raises FolderBusyError: another process holds it (the message names it)
    :raises ValueError: it holds another kind of output, or cannot be written
    """
    import filelock

    if kind not in _OWNABLE:
        raise ValueError(f"kind {kind!r} must be one of {', '.join(_OWNABLE)}")
    folder = Path(folder)
    where = f"--out {str(folder)!r}"
    try:
        folder.mkdir(parents=True, exist_ok=True)
        real = os.path.realpath(folder)
    except OSError as err:
        raise ValueError(f"cannot write to {where}: {err.strerror or err}") from None
    with _guard:
        mine = _held.get(real)
        if mine is not None:
            if mine[1] != kind:
                raise ValueError(f"{where} is being written by this process as "
                                 f"{KINDS[mine[1]]}, not as {KINDS[kind]}")
            mine[2] += 1
    if mine is not None:
        try:
            yield folder
        finally:
            with _guard:
                mine[2] -= 1
        return

    _check_kind(folder, kind, where)  # before the lock file is made: refused, untouched
    lock = filelock.FileLock(folder / LOCK_FILE, timeout=0)
    try:
        lock.acquire()
    except filelock.Timeout:
        raise FolderBusyError(f"{where} is in use: {_holder(folder)}; wait for it to "
                              "finish, or pass another --out") from None
    except OSError as err:
        raise ValueError(f"cannot write to {where}: {err.strerror or err}") from None
    token = f"{os.getpid()}-{time.monotonic_ns()}"
    try:
        _check_kind(folder, kind, where)  # again: another writer may have just finished
        try:
            if not (folder / MARKER_FILE).exists():
                _write_json(folder / MARKER_FILE, {"kind": kind, "written_by": "pam-eval"})
            _write_json(folder / OWNER_FILE, {
                "pid": os.getpid(), "host": socket.gethostname(),
                "command": command or shlex.join([Path(sys.argv[0]).name, *sys.argv[1:]]),
                "started": time.strftime("%Y-%m-%d %H:%M:%S %z"), "kind": kind,
                "token": token})
        except OSError as err:
            raise ValueError(f"cannot write to {where}: {err.strerror or err}") from None
    except BaseException:
        lock.release()
        raise
    with _guard:
        _held[real] = [lock, kind, 1]
    try:
        yield folder
    finally:
        with _guard:
            del _held[real]
        try:
            owner = folder / OWNER_FILE
            if json.loads(owner.read_text(encoding="utf-8")).get("token") == token:
                owner.unlink()
        except (OSError, ValueError, AttributeError):
            pass  # gone or not ours: nothing to tidy
        finally:
            lock.release()


def _check_kind(folder: Path, kind: str, where: str) -> None:
    theirs = folder_kind(folder)
    if theirs is not None and theirs != kind:
        raise ValueError(f"{where} holds {KINDS[theirs]}; {KINDS[kind]} writes into a "
                         "folder of its own: pass another --out")


def _holder(folder: Path) -> str:
    """Who holds the folder, from its owner file, in words."""
    try:
        o = json.loads((folder / OWNER_FILE).read_text(encoding="utf-8"))
        return (f"{KINDS.get(o.get('kind'), 'a pam-eval run')}, pid {o['pid']} on "
                f"{o['host']}, started {o['started']}: {o['command']}")
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return f"another process holds its lock {LOCK_FILE} (it has not said who yet)"


def _write_json(path: Path, data: dict[str, Any]) -> None:
    """Write ``path`` whole or not at all (a reader never sees half of it)."""
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    os.replace(tmp, path)
