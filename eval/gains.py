"""Gains files: the JSON ``pam-tune`` writes and ``pam-eval --gains`` reads.

A gains file names its controller and the gains it sets (the others keep their
defaults), with how they were found: the objective, the budget, the training set, the
seeds, the exact command and the versions (:func:`gains_record`). ``pam-eval
--controller pid --gains FILE.json`` scores the controller with them, and
``controllers.make(name, **read_gains(FILE).gains)`` builds it in Python.

``--gains`` takes a path ending in ``.json``, or the name of a gains file shipped with
the package (:func:`shipped_names`): ``FIDELITY/CONTROLLER`` (tuned on the nominal plant,
e.g. ``lab/pid``) or ``FIDELITY-randomized/CONTROLLER`` (on randomised plants), the file
``pam_gym/eval/tuned/NAME.json``.

Writing (:func:`write_gains`) never replaces a file that is not a gains file of the same
controller: an existing file of anything else is refused before anything runs
(:func:`check_output`), and the file is written whole or not at all.

``python -m pam_gym.eval.gains`` prints the table of the shipped files
(:func:`summary_table`, the one in docs/tuning.md); ``python -m pam_gym.eval.gains
lab/pid`` the objective of one file per kind of reference (:func:`kind_table`).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["FORMAT", "SHIPPED_DIR", "GainsFile", "check_output", "gains_overrides",
           "kind_table", "read_gains", "resolve_gains_path", "shipped_names",
           "summary_table", "write_gains"]

FORMAT = "pam-gym gains 1"
"""The ``format`` of a gains file (the first key)."""

SHIPPED_DIR = Path(__file__).resolve().with_name("tuned")
"""Where the shipped gains files live (``pam_gym/eval/tuned/``)."""


@dataclass(frozen=True)
class GainsFile:
    """A gains file, read and checked.

    :param path: where it was read from
    :param controller: the controller it is for
    :param gains: gain name -> value (overrides for ``controllers.make``)
    :param record: the whole file
    """

    path: Path
    controller: str
    gains: dict[str, Any]
    record: dict[str, Any]


def shipped_names() -> list[str]:
    """The names of the shipped gains files (``lab/pid``, ...): by fidelity, the nominal
    plant before the randomised ones, then by controller."""
    if not SHIPPED_DIR.is_dir():
        return []

    def order(name: str) -> tuple[str, bool, str]:
        folder, _, controller = name.partition("/")
        return (folder.removesuffix("-randomized"), folder.endswith("-randomized"),
                controller)

    return sorted((p.relative_to(SHIPPED_DIR).with_suffix("").as_posix()
                   for p in SHIPPED_DIR.glob("*/*.json")), key=order)


def resolve_gains_path(spec: str | os.PathLike[str]) -> Path:
    """A ``--gains`` value as a file: a path ending in ``.json`` as it is, anything else
    as a shipped name.

    :raises ValueError: an empty value, or an unknown shipped name (the message lists
        them)
    """
    text = os.fspath(spec)
    if not text.strip():
        raise ValueError("an empty gains file name; pass FILE.json or a shipped name such "
                         f"as {_example()}")
    if text.endswith(".json") or isinstance(spec, os.PathLike):
        return Path(text)
    names = shipped_names()
    if text not in names:
        raise ValueError(f"{text!r} is no shipped gains file (shipped: "
                         f"{', '.join(names) or 'none'}); pass one of them, or a path "
                         "ending in .json")
    return SHIPPED_DIR / f"{text}.json"


def _example() -> str:
    names = shipped_names()
    return names[0] if names else "lab/pid"


def _load(path: Path) -> dict[str, Any]:
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except FileNotFoundError:
        raise ValueError(f"no such gains file {str(path)!r}") from None
    except (OSError, UnicodeDecodeError) as err:
        raise ValueError(f"cannot read gains file {str(path)!r}: "
                         f"{getattr(err, 'strerror', None) or err}") from None
    except ValueError as err:
        raise ValueError(f"gains file {str(path)!r} is not JSON ({err}); pass a file "
                         "pam-tune wrote") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ValueError(f"{str(path)!r} is not a gains file (no \"format\": {FORMAT!r}); "
                         "pass a file pam-tune wrote")
    return data


def read_gains(spec: str | os.PathLike[str], controller: str | None = None) -> GainsFile:
    """Read and check a gains file (a path or a shipped name, :func:`resolve_gains_path`).

    :param controller: the controller it must be for (None: any)
    :raises ValueError: no such file, not a gains file, malformed gains, or a file for
        another controller (the message names both)
    """
    path = resolve_gains_path(spec)
    data = _load(path)
    name, gains = data.get("controller"), data.get("gains")
    if not isinstance(name, str) or not name:
        raise ValueError(f"gains file {str(path)!r} names no controller")
    if not isinstance(gains, dict) or not gains or not all(
            isinstance(k, str) and _is_value(v) for k, v in gains.items()):
        raise ValueError(f"gains file {str(path)!r}: \"gains\" must map gain names to "
                         "finite numbers or true/false")
    if controller is not None and name != controller:
        raise ValueError(f"gains file {str(path)!r} is for controller {name!r}, not "
                         f"{controller!r}; pass a gains file of {controller!r} (pam-tune "
                         f"--controller {controller})")
    return GainsFile(path, name, dict(gains), data)


def _is_value(v: Any) -> bool:
    return isinstance(v, bool) or (isinstance(v, (int, float)) and math.isfinite(v))


def gains_overrides(specs: Sequence[str], controllers: Sequence[str]
                    ) -> dict[str, dict[str, Any]]:
    """``pam-eval --gains SPEC ...``: controller -> its gains, each file checked.

    Each file says which controller it is for; that controller must be among
    ``controllers`` and have one file at most, and its gains must build it.

    :raises ValueError: a bad file, a file for a controller not asked for, two files for
        one controller, or gains the controller refuses (each message names the file)
    """
    from pam_gym import controllers as registry

    out: dict[str, dict[str, Any]] = {}
    where: dict[str, str] = {}
    for spec in specs:
        g = read_gains(spec)
        if g.controller not in controllers:
            raise ValueError(f"--gains {spec}: the file is for controller {g.controller!r}, "
                             f"not among --controller {' '.join(controllers)}; pass a gains "
                             "file of a controller you evaluate, or add "
                             f"{g.controller} to --controller")
        if g.controller in out:
            raise ValueError(f"--gains {where[g.controller]} and {spec} are both for "
                             f"{g.controller!r}; pass one gains file per controller")
        try:
            registry.make(g.controller, **g.gains)
        except (ValueError, TypeError) as err:
            raise ValueError(f"--gains {spec}: {err}") from None
        out[g.controller] = g.gains
        where[g.controller] = spec
    return out


def check_output(path: str | os.PathLike[str], controller: str) -> Path:
    """Check that ``path`` may receive a gains file of ``controller``; nothing is written.

    It may if it does not exist (its folder is created) or is a gains file of the same
    controller (a rerun of the tuning updates it).

    :raises ValueError: a folder, a file of anything else, a gains file of another
        controller, or a place that cannot be written
    """
    target = Path(path)
    if not str(path).strip() or not target.name:
        raise ValueError(f"--out {str(path)!r}: pass a file name, e.g. gains/pid.json")
    if target.is_dir():
        raise ValueError(f"--out {str(path)!r} is a folder; pass a file name such as "
                         f"{os.path.join(str(path), controller + '.json')}")
    if target.exists() or target.is_symlink():
        try:
            theirs = _load(target).get("controller")
        except ValueError:
            raise ValueError(f"--out {str(path)!r} exists and is not a gains file; pam-tune "
                             "replaces only a gains file it wrote: pass another --out") from None
        if theirs != controller:
            raise ValueError(f"--out {str(path)!r} holds the gains of {theirs!r}, not "
                             f"{controller!r}; pass another --out")
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ValueError(f"cannot write --out {str(path)!r}: {err.strerror or err}") from None
    if not os.access(target.parent, os.W_OK):
        raise ValueError(f"cannot write --out {str(path)!r}: its folder is not writable; "
                         "pass a file in a folder you can write to")
    return target


def write_gains(path: str | os.PathLike[str], record: Mapping[str, Any]) -> Path:
    """Write a gains file whole or not at all (a temporary file, then a rename).

    :param record: the file's content, with ``format``, ``controller`` and ``gains``
        (:func:`pam_gym.eval.tune_cli.gains_record` builds it)
    :raises ValueError: the place is refused (:func:`check_output`)
    """
    if record.get("format") != FORMAT:
        raise ValueError(f"a gains record needs \"format\": {FORMAT!r}")
    target = check_output(path, str(record["controller"]))
    tmp = target.with_name(f".{target.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(json.dumps(dict(record), indent=1) + "\n", encoding="utf-8")
        os.replace(tmp, target)
    finally:
        if tmp.exists():
            tmp.unlink()
    return target


def _fmt(value: Any) -> str:
    return str(value) if isinstance(value, bool) else f"{value:.4g}"


def summary_table(names: Sequence[str] | None = None) -> str:
    """A Markdown table of gains files (default: the shipped ones): per file its
    objective and parts at the defaults and tuned (mm; reversals per second), the best
    trial of how many, and the tuned gains (4 significant digits)."""
    rows = ["| gains | objective: defaults -> tuned | tracking | S.S. | reversals/s | "
            "best trial | tuned gains (defaults in Search spaces) |",
            "|---|---|---|---|---|---|---|"]
    for name in shipped_names() if names is None else names:
        r = read_gains(name).record
        d, b = r["at_defaults"], r["best"]
        pair = {key: f"{d[key]:{digits}} -> {b[key]:{digits}}" for key, digits in (
            ("objective_mm", ".4f"), ("tracking_mm", ".4f"), ("ss_mm", ".4f"),
            ("reversals_per_s", ".1f"))}
        gains = ", ".join(f"`{k}` {_fmt(v)}" for k, v in r["gains"].items())
        rows.append(f"| `{name}` | {pair['objective_mm']} | {pair['tracking_mm']} | "
                    f"{pair['ss_mm']} | {pair['reversals_per_s']} | {r['best_trial']} of "
                    f"{r['trials']} | {gains} |")
    return "\n".join(rows)


def kind_table(name: str) -> str:
    """A Markdown table of one gains file's objective per kind of reference, at the
    defaults and tuned, on the training set it records
    (:func:`pam_gym.eval.tune.costs_by_kind`)."""
    from pam_gym.eval.tune import costs_by_kind
    from pam_gym.eval.tune_objective import training_set

    g = read_gains(name)
    ts = training_set(**g.record["training_set"])
    at = {"defaults": costs_by_kind(g.controller, {}, ts),
          "tuned": costs_by_kind(g.controller, g.gains, ts)}
    rows = [f"`{name}` | objective: defaults -> tuned | tracking | S.S. | reversals/s",
            "|---|---|---|---|---|"]
    rows[0] = "| " + rows[0] + " |"
    for kind in at["tuned"]:
        d, b = at["defaults"][kind], at["tuned"][kind]
        rows.append(f"| {kind} | {d.objective_mm:.4f} -> {b.objective_mm:.4f} | "
                    f"{d.tracking_mm:.4f} -> {b.tracking_mm:.4f} | {d.ss_mm:.4f} -> "
                    f"{b.ss_mm:.4f} | {d.reversals_per_s:.1f} -> {b.reversals_per_s:.1f} |")
    return "\n".join(rows)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m pam_gym.eval.gains [NAME ...]``: the table of the shipped files, or
    each named file's objective per kind of reference."""
    import sys

    names = list(sys.argv[1:] if argv is None else argv)
    if not names:
        print(summary_table())
        return 0
    for name in names:
        try:
            print(kind_table(name))
        except ValueError as err:
            sys.stderr.write(f"python -m pam_gym.eval.gains: error: {err}\n")
            return 2
        print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
