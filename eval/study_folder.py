"""A study's folder on disk: ``study.json`` (what the study is) and ``cases.jsonl`` (what
is finished), so that a study survives being stopped and resumes where it was.

``study.json`` holds the study's settings (:meth:`pam_gym.eval.studies.Study.settings`),
their fingerprint and the fingerprint of the code that computes a case
(:func:`code_fingerprint`). ``cases.jsonl`` holds one JSON line per finished case,
appended and flushed as it finishes; a line torn by a kill is dropped on reopening.

:func:`open_study_folder` is what a run does first: it writes ``study.json`` into a new
folder, or checks that the folder holds the same study (another seed, distribution, sweep
grid, nominal plant, rig, control rate or controller overrides is refused: pass another
folder), warns when the code changed since the study began (the finished cases came
from the old code), and returns the finished cases. The controllers, experiments and
number of samples are not part of the fingerprint, so a study can grow in place.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import IO, Any

from pam_gym.eval.studies import Study

__all__ = ["CASES_FILE", "STUDY_FILE", "append_case", "code_fingerprint",
           "open_study_folder"]

STUDY_FILE = "study.json"
CASES_FILE = "cases.jsonl"

#: The eval modules whose code a case's numbers depend on (besides pam_gym and
#: pam_gym.controllers).
_CASE_CODE = ("runner.py", "suite.py", "metrics.py", "experiments.py", "cases.py",
              "studies.py")


def code_fingerprint() -> str:
    """16 hex digits of the SHA-256 of the source that computes a case: the packages
    ``pam_gym`` and ``pam_gym.controllers`` and the eval modules of a case (runner,
    suite, metrics, experiments, cases, studies). Files are named by import path, so the
    fingerprint is the same for an editable and a wheel install of the same source."""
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
    :param warn: called with a one-line warning (the code changed since the study began)
    :return: the finished cases' rows by ``(controller, experiment, point)``
    :raises ValueError: ``out`` holds another study or files this code did not write
    """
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
        if theirs.get("fingerprint") != mine["fingerprint"]:
            old = theirs.get("settings", {})
            diff = sorted(k for k in set(old) | set(mine["settings"])
                          if old.get(k) != mine["settings"].get(k))
            raise ValueError(
                f"--out {out} holds a different study (fingerprint "
                f"{theirs.get('fingerprint')}, this one {mine['fingerprint']}; they differ "
                f"in: {', '.join(diff) or '?'}); pass another --out or delete that folder")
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
        raw = cases.read_bytes()
        end = raw.rfind(b"\n") + 1
        if end < len(raw):  # killed in the middle of a line: drop the torn tail
            with open(cases, "r+b") as fh:
                fh.truncate(end)
        for line in raw[:end].decode("utf-8").splitlines():
            if line.strip():
                row = json.loads(line)
                done[(row["controller"], row["experiment"], int(row["point"]))] = row
    return done


def append_case(fh: IO[str], row: Mapping[str, Any]) -> None:
    """Append one finished case to an open ``cases.jsonl`` and flush it to the file."""
    fh.write(json.dumps(dict(row), allow_nan=True) + "\n")
    fh.flush()
