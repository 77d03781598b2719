"""A study's folder on disk: ``study.json`` (what the study is) and ``cases.jsonl`` (what
is finished), so that a study survives being stopped and resumes where it was.

``study.json`` holds the study's settings (:meth:`pam_gym.eval.studies.Study.settings`),
their fingerprint and the fingerprint of the code that computes a case
(:func:`code_fingerprint`). ``cases.jsonl`` holds one JSON line per finished case,
appended and flushed as it finishes; a line torn by a kill is dropped on reopening. The
last line of a case wins: a rerun appends the cases it recomputes.

:func:`open_study_folder` is what a run does first: it writes ``study.json`` into a new
folder, or checks that the folder holds the same study (another seed, distribution, sweep
grid, nominal plant, rig, control rate, controller overrides or model file content is
refused, naming what differs: pass another folder), warns when the code changed since
the study began (the finished cases came from the old code), and returns the finished
cases. The controllers, experiments and number of samples are not part of the
fingerprint, so a study can grow in place.

A line of ``cases.jsonl`` that is not a case (not JSON, not an object, a missing or
mistyped column, a status that is not one of :data:`pam_gym.eval.cases.STATUSES`, e.g.
after hand editing) is reported with the file and its line number and skipped: its case
is computed again, and the line is left in the file.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import IO, Any

from pam_gym.eval.cases import CASE_COLUMNS, STATUSES
from pam_gym.eval.studies import Study

__all__ = ["CASES_FILE", "STUDY_FILE", "append_case", "code_fingerprint",
           "open_study_folder"]

STUDY_FILE = "study.json"
CASES_FILE = "cases.jsonl"

#: The eval modules whose code a case's numbers depend on (besides pam_gym and
#: pam_gym.controllers).
_CASE_CODE = ("runner.py", "batched.py", "suite.py", "metrics.py", "experiments.py",
              "cases.py", "studies.py", "envs.py", "joint_runner.py", "joint_quantities.py")


def code_fingerprint() -> str:
    """16 hex digits of the SHA-256 of the source that computes a case: the packages
    ``pam_gym`` and ``pam_gym.controllers`` and the eval modules of a case (runner,
    batched, suite, metrics, experiments, cases, studies, and the joint's envs,
    joint_runner, joint_quantities). Files are named by import
    path, so the fingerprint is the same for an editable and a wheel install of the same
    source."""
    import pam_gym
    from pam_gym import controllers
    from pam_gym import eval as harness

    def folder(module: Any) -> Path:
        return Path(module.__file__).resolve().parent

    named = [(f"pam_gym/{f.name}", f) for f in sorted(folder(pam_gym).glob("*.py"))]
    named += [(f"pam_gym.controllers/{f.name}", f)
              for f in sorted(folder(controllers).glob("*.py"))]
    named += [(f"pam_gym.eval/{name}", folder(harness) / name) for name in _CASE_CODE]
    h = hashlib.sha256()
    for name, f in named:
        if f.exists():
            h.update(name.encode() + b"\0" + f.read_bytes())
    return h.hexdigest()[:16]


def open_study_folder(study: Study, out: Path, warn: Callable[[str], None]
                      ) -> dict[tuple[str, str, int], dict[str, Any]]:
    """Check or write ``study.json``; read the finished cases; drop a torn last line.

    :param study: the study to run in ``out``
    :param out: its folder (created)
    :param warn: called with a one-line warning (the code changed since the study began;
        lines of ``cases.jsonl`` that are not cases were skipped)
    :return: the finished cases' rows by ``(controller, experiment, point)``
    :raises ValueError: ``out`` holds another study or files this code did not write, or
        cannot be written
    """
    try:
        return _open(study, out, warn)
    except OSError as err:
        raise ValueError(f"cannot write to --out {str(out)!r}: "
                         f"{err.strerror or err}") from None


def _open(study: Study, out: Path, warn: Callable[[str], None]
          ) -> dict[tuple[str, str, int], dict[str, Any]]:
    out.mkdir(parents=True, exist_ok=True)
    meta, cases = out / STUDY_FILE, out / CASES_FILE
    mine = {"fingerprint": study.fingerprint(), "settings": study.settings(),
            "code": code_fingerprint()}
    if meta.exists():
        try:
            theirs = json.loads(meta.read_text(encoding="utf-8"))
        except (OSError, ValueError) as err:
            raise ValueError(f"--out {out}: cannot read {STUDY_FILE} ({err}); pass another "
                             "--out or delete that folder") from None
        if not isinstance(theirs, dict):
            raise ValueError(f"--out {out}: {STUDY_FILE} is not a study's description; pass "
                             "another --out")
        if theirs.get("fingerprint") != mine["fingerprint"]:
            old = theirs.get("settings", {})
            diff = _differences(old if isinstance(old, dict) else {}, mine["settings"])
            raise ValueError(
                f"--out {out} holds a different study (fingerprint "
                f"{theirs.get('fingerprint')}, this one {mine['fingerprint']}; they differ "
                f"in: {diff or '?'}); pass another --out or delete that folder")
        if theirs.get("code") != mine["code"] and cases.exists():
            warn(f"the simulator or controller code changed since the study in {out} "
                 f"began (code {theirs.get('code')}, now {mine['code']}): its finished "
                 "cases were computed by the old code; delete the folder to recompute them")
    elif cases.exists():
        raise ValueError(f"--out {out} has {CASES_FILE} but no {STUDY_FILE}: it is not a "
                         "study folder this code wrote; pass another --out")
    else:
        import pam_gym

        meta.write_text(json.dumps({**mine, "pam_gym": pam_gym.__version__}, indent=1,
                                   allow_nan=True) + "\n", encoding="utf-8")
    done: dict[tuple[str, str, int], dict[str, Any]] = {}
    if cases.exists():
        skipped: list[str] = []
        end = 0
        with open(cases, "rb") as fh:
            for number, line in enumerate(fh, start=1):
                if not line.endswith(b"\n"):
                    break  # killed in the middle of a line: the torn tail
                end += len(line)
                if not line.strip():
                    continue
                row, problem = _parse_case(line, study.case_columns)
                if problem is None:
                    done[(row["controller"], row["experiment"], row["point"])] = row
                else:  # a case it names (if any) is computed again: last line wins
                    skipped.append(f"line {number}: {problem}")
                    key = _key(row)
                    if key is not None:
                        done.pop(key, None)
        if end < cases.stat().st_size:  # drop the torn tail
            with open(cases, "r+b") as fh:
                fh.truncate(end)
        if skipped:
            shown = "; ".join(skipped[:5]) + (f"; and {len(skipped) - 5} more"
                                              if len(skipped) > 5 else "")
            many = len(skipped) > 1
            what = "lines that are not cases" if many else "line that is not a case"
            warn(f"{cases}: skipped {len(skipped)} {what} ({shown}); "
                 + ("any cases they held are computed again (the lines stay in the file; "
                    "delete them to silence this)" if many else "any case it held is "
                    "computed again (the line stays in the file; delete it to silence "
                    "this)"))
    return done


_TEXT_COLUMNS = ("controller", "experiment", "status", "error")
_INT_COLUMNS = ("point", "noise_seed")


def _parse_case(line: bytes, columns: tuple[str, ...] = CASE_COLUMNS
                ) -> tuple[dict[str, Any], str | None]:
    """A line of ``cases.jsonl`` -> (row, None), or (?, what is wrong with it).

    :param columns: the study's case columns (:attr:`pam_gym.eval.studies.Study.case_columns`)
    """
    try:
        row = json.loads(line.decode("utf-8"))
    except UnicodeDecodeError:
        return {}, "not UTF-8 text"
    except ValueError as err:
        return {}, f"not JSON ({err})"
    if not isinstance(row, dict):
        return {}, f"a JSON {type(row).__name__}, not an object"
    missing = [c for c in columns if c not in row]
    if missing:
        return row, (f"missing column{'s' if len(missing) > 1 else ''} "
                     f"{', '.join(missing[:3])}{', ...' if len(missing) > 3 else ''}")
    for c in columns:
        v = row[c]
        if c in _TEXT_COLUMNS:
            ok = isinstance(v, str)
        elif c in _INT_COLUMNS:
            ok = isinstance(v, int) and not isinstance(v, bool)
        else:
            ok = isinstance(v, (int, float)) and not isinstance(v, bool)
        if not ok:
            return row, f"column {c} = {v!r} is not {_kind(c)}"
    if row["status"] not in STATUSES:
        return row, f"status {row['status']!r} is not one of {', '.join(STATUSES)}"
    return row, None


def _key(row: Mapping[str, Any]) -> tuple[str, str, int] | None:
    c, e, p = row.get("controller"), row.get("experiment"), row.get("point")
    if isinstance(c, str) and isinstance(e, str) and isinstance(p, int) \
            and not isinstance(p, bool):
        return (c, e, p)
    return None


def _kind(column: str) -> str:
    return ("a string" if column in _TEXT_COLUMNS else "an integer" if column in _INT_COLUMNS
            else "a number")


def _differences(old: Mapping[str, Any], new: Mapping[str, Any], prefix: str = "") -> str:
    """The settings that differ, as dotted names with both values when they are short
    (``seed (0 -> 1)``, ``models.sac.model (3f2a9c1b04de... -> 77e0b5a2c918...)``)."""
    out = []
    for k in sorted(set(old) | set(new)):
        a, b = old.get(k), new.get(k)
        if a == b:
            continue
        if isinstance(a, dict) and isinstance(b, dict):
            out.append(_differences(a, b, f"{prefix}{k}."))
        elif all(isinstance(v, (str, int, float, type(None))) for v in (a, b)):
            out.append(f"{prefix}{k} ({_short(a)} -> {_short(b)})")
        else:
            out.append(f"{prefix}{k}")
    return ", ".join(out)


def _short(v: Any) -> str:
    if v is None:
        return "none"
    text = str(v)
    return text if len(text) <= 16 else text[:12] + "..."


def append_case(fh: IO[str], row: Mapping[str, Any]) -> None:
    """Append one finished case to an open ``cases.jsonl`` and flush it to the file."""
    fh.write(json.dumps(dict(row), allow_nan=True) + "\n")
    fh.flush()
