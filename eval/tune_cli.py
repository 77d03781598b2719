"""``pam-tune``: tune a controller's gains on the random training references, equal budget.

::

    pam-tune --controller pid --trials 150 --out gains/pid.json
    pam-tune --controller smc --trials 150 --randomize --out gains/smc-rand.json
    pam-tune --controller pismc --trials 150 --storage sqlite:///tune.db   # resumable
    pam-tune --controller pismc --trials 300 --storage sqlite:///tune.db --jobs 2
    pam-eval --controller pid --gains gains/pid.json       # score the tuned gains

Tunes the gains the controller declares with a range (:mod:`pam_gym.eval.tune`) with
Optuna's TPE sampler on the training set (:mod:`pam_gym.eval.tune_objective`: random
references x plants, never the paper's five experiments), minimising one objective for
every controller, and prints the best gains beside the defaults. ``--out FILE.json``
writes them as a gains file (:mod:`pam_gym.eval.gains`) that ``pam-eval --gains`` reads.

``--storage sqlite:///FILE.db`` keeps the study: rerunning the same command continues
it up to ``--trials`` completed trials in all (a Ctrl-C keeps the completed trials), and
``--jobs K`` runs K processes on it (several pam-tune processes on one storage share a
study, too). Everything is checked before anything runs; a bad argument is one line on
stderr and exit status 2.

Exit status: 0 done; 1 the tuning failed (a worker process ended with an error); 2 bad
arguments (nothing run); 130 interrupted by Ctrl-C (the study keeps its completed trials
when it has a storage).
"""

from __future__ import annotations

import argparse
import shlex
import sqlite3
import sys
import urllib.parse
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

from pam_gym.cli_args import (
    ArgumentParser,
    deferred_sigint,
    fail,
    int_at_least,
    interrupted,
    one_line,
    positive_float,
    require_extra_or_exit,
    seed,
)

__all__ = ["MAX_JOBS", "MAX_TRIALS", "gains_record", "main"]

PROG = "pam-tune"
MAX_TRIALS = 100_000
"""The most ``--trials`` a study takes."""
MAX_JOBS = 64
"""The most ``--jobs`` (processes) one pam-tune starts."""
MAX_REFERENCES = 10_000
"""The most ``--references`` (and ``--plants``) a training set takes."""


def _parser() -> ArgumentParser:
    from pam_gym import FIDELITIES, PRESET_NAMES

    p = ArgumentParser(prog=PROG, description="Tune a controller's declared gains with "
                       "Optuna (TPE) on the random training references; the same objective "
                       "and budget for every controller (docs/tuning.md).",
                       epilog="exit status: 0 done, 1 the tuning failed, 2 bad arguments "
                       "(nothing run), 130 interrupted")
    p.add_argument("--controller", "-c", required=True, metavar="NAME",
                   help="the controller to tune (one; pam-eval --list)")
    p.add_argument("--trials", required=True, type=int_at_least(1, MAX_TRIALS), metavar="N",
                   help="the budget: completed trials in the study, 1 to "
                   f"{MAX_TRIALS} (with --storage, a rerun goes on up to N in all)")
    p.add_argument("--fidelity", choices=tuple(FIDELITIES), default="lab",
                   help="the rig the training set runs in (default lab)")
    p.add_argument("--params", default="reconstructed", metavar="PRESET",
                   help=f"plant preset: {', '.join(PRESET_NAMES)} (default reconstructed)")
    p.add_argument("--randomize", action="store_true",
                   help="plants and sensors drawn from the default randomisation ranges "
                   "(the same plants in every trial) instead of the nominal plant")
    p.add_argument("--plants", type=int_at_least(1, MAX_REFERENCES), metavar="M",
                   help="plants with --randomize (default 4)")
    p.add_argument("--references", type=int_at_least(1, MAX_REFERENCES), default=16,
                   metavar="N", help="random training references (default 16: 4 of each kind)")
    p.add_argument("--duration", type=positive_float, default=6.0, metavar="S",
                   help="length of each reference, s, >= 1 (default 6)")
    p.add_argument("--data-seed", type=seed, default=0, metavar="D",
                   help="seed of the training set's references, plants and noise (default 0)")
    p.add_argument("--seed", type=seed, default=0, metavar="S",
                   help="the TPE sampler's seed (default 0)")
    p.add_argument("--storage", metavar="URL",
                   help="an Optuna storage, e.g. sqlite:///tune.db: the study is kept there "
                   "and a rerun resumes it (default: in memory, for this run only)")
    p.add_argument("--study-name", metavar="NAME",
                   help="the study's name in --storage (default CONTROLLER-FIDELITY, "
                   "-randomized with --randomize)")
    p.add_argument("--jobs", type=int_at_least(1, MAX_JOBS), default=1, metavar="K",
                   help=f"processes running trials on --storage at once, 1 to {MAX_JOBS} "
                   "(default 1: sequential and reproducible)")
    p.add_argument("--out", "-o", metavar="FILE.json",
                   help="write the tuned gains as a gains file for pam-eval --gains")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar on stderr (default: only on a terminal)")
    return p


def _fail(message: object) -> NoReturn:
    fail(PROG, message)


@dataclass(frozen=True)
class _Checked:
    args: argparse.Namespace
    ts: Any
    out: Path | None


def _check_storage(url: str) -> None:
    """A SQLite storage's file must be missing (Optuna creates it) or an Optuna database:
    Optuna would add its tables to any other SQLite file, and fail on anything else."""
    if not url.strip():
        raise ValueError("--storage '': pass an Optuna storage URL, e.g. sqlite:///tune.db")
    if "://" not in url:
        raise ValueError(f"--storage {url}: not a storage URL; pass e.g. sqlite:///{url}")
    if not url.startswith("sqlite:///"):
        return  # another database: Optuna checks it when it connects
    path = Path(urllib.parse.unquote(url[len("sqlite:///"):].split("?")[0]))
    if not path.name or path.is_dir():
        raise ValueError(f"--storage {url}: pass a database file, e.g. sqlite:///tune.db")
    if not path.exists():
        if not path.parent.is_dir():
            raise ValueError(f"--storage {url}: no folder {str(path.parent)!r}; create it "
                             "or pass a file in an existing folder")
        return
    try:
        con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        try:
            tables = {r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE "
                                                "type='table'")}
        finally:
            con.close()
    except sqlite3.Error as err:
        raise ValueError(f"--storage {url}: {str(path)!r} is not a SQLite database ({err}); "
                         "pass a new file or an Optuna storage") from None
    if tables and not {"studies", "trials", "version_info"} <= tables:
        raise ValueError(f"--storage {url}: {str(path)!r} is a SQLite database of something "
                         "else (no Optuna tables); pam-tune adds tables only to its own: "
                         "pass a new file")


def _check(argv: Sequence[str]) -> _Checked:
    """Parse and check every argument; nothing runs, nothing is written."""
    args = _parser().parse_args(list(argv))
    require_extra_or_exit(PROG, "tune", "pam-tune")
    from pam_gym import controllers
    from pam_gym.eval.tune import search_space
    from pam_gym.eval.tune_objective import training_set
    from pam_gym.params import resolve_params

    known = controllers.available()
    if args.controller not in known:
        _fail(f"unknown controller {args.controller!r}; valid: {', '.join(known)}")
    try:
        resolve_params(args.params)
    except (ValueError, TypeError) as err:
        _fail(f"--params {args.params}: {err}")
    if args.plants is not None and not args.randomize:
        _fail(f"--plants {args.plants} needs --randomize (without it every rig is the "
              "nominal plant)")
    if args.duration < 1.0:
        _fail(f"--duration {args.duration:g}: must be >= 1 s (the scoring skips the first "
              "0.5 s)")
    if args.jobs > 1 and args.storage is None:
        _fail(f"--jobs {args.jobs} needs --storage (the processes share the study there), "
              "e.g. --storage sqlite:///tune.db")
    if args.study_name is not None and args.storage is None:
        _fail("--study-name needs --storage (a study in memory is gone when pam-tune ends)")
    if args.study_name is not None and not args.study_name.strip():
        _fail("--study-name '': pass a name")
    try:
        search_space(args.controller)
    except Exception as err:  # noqa: BLE001  (e.g. a policy without its extra)
        _fail(err)
    try:
        ts = training_set(args.fidelity, args.params, args.randomize, args.references,
                          args.duration, args.plants, args.data_seed)
    except ValueError as err:
        _fail(err)
    if args.storage is not None:
        try:
            _check_storage(args.storage)
        except ValueError as err:
            _fail(err)
    out = None
    if args.out is not None:
        from pam_gym.eval.gains import check_output

        if not args.out.endswith(".json"):
            _fail(f"--out {args.out}: a gains file's name ends in .json (pam-eval --gains "
                  "tells files from shipped names by it)")
        try:
            out = check_output(args.out, args.controller)
        except ValueError as err:
            _fail(err)
    return _Checked(args, ts, out)


def _storage_label(url: str | None) -> str | None:
    """The storage URL without a password."""
    if url is None:
        return None
    parts = urllib.parse.urlsplit(url)
    if parts.password:
        netloc = parts.netloc.replace(f":{parts.password}@", ":***@")
        return urllib.parse.urlunsplit(parts._replace(netloc=netloc))
    return url


def gains_record(result: Any, ts: Any, *, trials: int, jobs: int, storage: str | None,
                 command: str) -> dict[str, Any]:
    """The content of a gains file for a :class:`pam_gym.eval.tune.TuneResult`."""
    import optuna

    from pam_gym import __version__
    from pam_gym.eval.gains import FORMAT
    from pam_gym.eval.tune import objective_definition

    def parts(cost: Any) -> dict[str, Any] | None:
        if cost is None:
            return None
        return {"objective_mm": cost.objective_mm, "tracking_mm": cost.tracking_mm,
                "ss_mm": cost.ss_mm, "reversals_per_s": cost.reversals_per_s,
                "failed_rigs": cost.failed, "rigs": cost.rigs}

    return {
        "format": FORMAT,
        "controller": result.controller,
        "gains": result.gains,
        "objective_mm": result.best.objective_mm,
        "best": parts(result.best),
        "defaults": {k: r.default for k, r in result.space.items()},
        "at_defaults": parts(result.default),
        "trials": result.completed,
        "best_trial": result.best_trial,
        "budget": {"trials": trials, "rigs_per_trial": len(ts.cases),
                   "sim_s_per_trial": ts.sim_s, "jobs": jobs},
        "fidelity": ts.fidelity,
        "params": ts.params,
        "randomize": ts.randomize,
        "training_set": ts.settings(),
        "seeds": {"sampler": result.sampler_seed, "data": ts.data_seed},
        "search_space": {k: r.as_dict() for k, r in result.space.items()},
        "objective": objective_definition(),
        "study": {"name": result.study_name, "storage": _storage_label(storage)},
        "command": command,
        "pam_gym_version": __version__,
        "optuna_version": optuna.__version__,
        "written_by": PROG,
    }


def _fmt(value: Any) -> str:
    return str(value) if isinstance(value, bool) else f"{value:.4g}"


def _summary(result: Any) -> str:
    lines = [f"{result.controller}: {result.completed} completed trials (best: trial "
             f"{result.best_trial}); objective in mm, lower is better", ""]
    lines.append("| gain | unit | range | default | tuned |")
    lines.append("|---|---|---|---|---|")
    for name, r in result.space.items():
        span = "False/True" if r.is_switch else (
            f"{_fmt(r.low)} .. {_fmt(r.high)}" + (" (log)" if r.log else ""))
        lines.append(f"| {name} | {r.unit} | {span} | {_fmt(r.default)} | "
                     f"{_fmt(result.gains[name])} |")
    lines += ["", "| | objective | tracking | S.S. | reversals/s | failed rigs |",
              "|---|---|---|---|---|---|"]
    for label, cost in (("defaults", result.default), ("tuned", result.best)):
        if cost is not None:
            lines.append(f"| {label} | {cost.objective_mm:.4f} | {cost.tracking_mm:.4f} | "
                         f"{cost.ss_mm:.4f} | {cost.reversals_per_s:.1f} | "
                         f"{cost.failed}/{cost.rigs} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``pam-tune``; returns the exit status (module docs)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    where = "before anything ran; nothing was written"
    try:
        checked = _check(argv)
        args = checked.args
        from tqdm.auto import tqdm

        from pam_gym.eval.tune import tune

        kept = (f"the study keeps its completed trials in {_storage_label(args.storage)}: "
                "rerun the same command to go on" if args.storage
                else "nothing was kept (no --storage)")
        where = f"while tuning; {kept}"
        bar = tqdm(total=args.trials, unit="trial", leave=False, dynamic_ncols=True,
                   disable=None if args.progress is None else not args.progress)

        def on_trial(done: int, value: float, best: float) -> None:
            bar.n = min(done, args.trials)
            bar.set_postfix_str(f"best {best:.4f} mm", refresh=False)
            bar.refresh()

        try:
            result = tune(args.controller, checked.ts, args.trials, sampler_seed=args.seed,
                          storage=args.storage, study_name=args.study_name, jobs=args.jobs,
                          on_trial=on_trial)
        except (ValueError, RuntimeError) as err:
            code = 2 if isinstance(err, ValueError) else 1
            sys.stderr.write(f"{PROG}: error: {one_line(err)}\n")
            return code
        finally:
            bar.close()
        where = "after tuning; nothing was written" if checked.out else "after tuning"
        print(_summary(result))
        print()
        print(f"wall time {result.wall_s:.1f} s for {result.ran} trials of "
              f"{len(checked.ts.cases)} rigs ({checked.ts.sim_s:g} simulated s each)")
        if checked.out is not None:
            from pam_gym.eval.gains import write_gains

            record = gains_record(result, checked.ts, trials=args.trials, jobs=args.jobs,
                                  storage=args.storage,
                                  command=shlex.join([PROG, *argv]))
            with deferred_sigint():
                try:
                    path = write_gains(checked.out, record)
                except (ValueError, OSError) as err:
                    _fail(err)
            where = f"after writing {path}"
            print(f"wrote {path}")
        return 0
    except KeyboardInterrupt:
        return interrupted(PROG, where)


if __name__ == "__main__":
    raise SystemExit(main())
