"""``pam-eval --robustness N`` and ``pam-eval --sweep NAME=LO:HI:N``: the argparse glue.

::

    pam-eval --controller pismc smc pid --robustness 200 --out study/     # Monte Carlo
    pam-eval --controller pismc --sweep payload_kg=0.45:3.0:12 --out sweep/
    pam-eval ... --workers 2                     # local processes (default: all cores)
    pam-eval ... --executor ray [--address ...]  # the same study on a Ray cluster
    pam-eval --controller pid --robustness 50 --experiments step sine_1hz --out quick/

:func:`add_arguments` adds the study's flags to pam-eval's parser; :func:`is_study` says
whether the parsed arguments ask for a study and :func:`run` runs it. It uses pam-eval's
``--controller``, ``--experiments``, ``--fidelity``, ``--params``, ``--model``, ``--out``
(required: the cases are written there as they finish, and a rerun of the same command
resumes), ``--plots`` and ``--progress``.

Exit status: 0 every case ran (failed cases are results: they are in the report), or
``--max-cases`` stopped the run (the report says INCOMPLETE; rerun to go on); 1 some
cases raised an exception that is not a plant failure (status ``error``, e.g. a
controller bug) or were lost by the executor; 2 bad arguments (one line on stderr,
nothing run); 130 interrupted (what finished is kept; rerun to go on).
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
from collections.abc import Sequence
from typing import Any

__all__ = ["add_arguments", "is_study", "run"]

PROG = "pam-eval"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the study flags (``--robustness``, ``--sweep``, ``--study-seed``, ``--workers``,
    ``--executor``, ``--address``, ``--max-cases``) to pam-eval's parser."""
    from pam_gym.quantities import QUANTITIES

    g = parser.add_argument_group(
        "robustness study", "Monte Carlo over perturbed plants, or a one-quantity sweep "
        "(pam_gym.eval.studies documents the distribution); needs --out")
    g.add_argument("--robustness", type=int, metavar="N",
                   help="Monte Carlo over N sampled plants (plus the nominal one)")
    g.add_argument("--sweep", metavar="NAME=LO:HI:N",
                   help="sweep one quantity over N points from LO to HI (in the unit "
                   f"of its name), the rest nominal; NAME: {', '.join(QUANTITIES)}")
    g.add_argument("--study-seed", type=int, default=0, metavar="S",
                   help="seed of the study's samples and sensor noise (default 0)")
    g.add_argument("--workers", type=int, metavar="N",
                   help="parallel workers (default: all cores; 1: in this process)")
    g.add_argument("--executor", default="local", metavar="{local,ray}",
                   help="local processes (default) or Ray tasks")
    g.add_argument("--address", metavar="ADDR",
                   help="with --executor ray: an existing cluster (default: a local Ray "
                   "started for the run)")
    g.add_argument("--max-cases", type=int, metavar="K",
                   help="compute at most K of the missing cases, then stop")


def is_study(args: argparse.Namespace) -> bool:
    """True when the arguments ask for a study (``--robustness`` or ``--sweep``)."""
    return (getattr(args, "robustness", None) is not None
            or getattr(args, "sweep", None) is not None)


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split())


def _study(args: argparse.Namespace, overrides: dict[str, Any]) -> Any:
    from pam_gym.eval.studies import monte_carlo, sweep

    if args.robustness is not None and args.sweep is not None:
        raise ValueError("--robustness and --sweep are two studies; pass one of them")
    if not getattr(args, "controller", None):
        raise ValueError("no controller given: pass --controller NAME (see --list)")
    if getattr(args, "seeds", 1) != 1:
        raise ValueError("--seeds does not apply to a study (each sample has its own "
                         "noise seed); use --study-seed to change the samples")
    if not getattr(args, "out", None):
        raise ValueError("a study needs --out DIR: its cases are written there as they "
                         "finish, so that a rerun resumes")
    common = {"experiments": getattr(args, "experiments", None), "seed": args.study_seed,
              "fidelity": getattr(args, "fidelity", "lab"),
              "params": getattr(args, "params", None), "controller_overrides": overrides}
    if args.robustness is not None:
        return monte_carlo(args.controller, args.robustness, **common)
    return sweep(args.controller, args.sweep, **common)


def run(args: argparse.Namespace, argv: Sequence[str] | None = None) -> int:
    """Run the study the parsed arguments describe; returns the exit status (module docs).

    :param args: pam-eval's parsed arguments with :func:`add_arguments`' flags
    :param argv: the command line, for the report (optional)
    """
    from pam_gym.eval.executors import make_executor
    from pam_gym.eval.robustness import run_study
    from pam_gym.eval.robustness_report import results_table, write_outputs

    def fail(err: BaseException) -> int:
        sys.stderr.write(f"{PROG}: error: {_one_line(err)}\n")
        return 2

    try:
        overrides: dict[str, Any] = {}
        if getattr(args, "model", None):
            from pam_gym.cli_args import model_overrides  # exits 2 itself on a bad --model

            overrides = model_overrides(args)
            # absolute: Ray workers need not start in this directory
            overrides = {c: {k: os.path.abspath(v) if k == "model_path" else v
                             for k, v in o.items()} for c, o in overrides.items()}
        study = _study(args, overrides)
        if args.max_cases is not None and args.max_cases < 1:
            raise ValueError(f"--max-cases {args.max_cases}: must be >= 1")
        if args.workers is not None and args.workers < 1:
            raise ValueError(f"--workers {args.workers}: must be >= 1 (default: all cores)")
        executor = make_executor(args.executor, args.workers, args.address)
        try:
            os.makedirs(args.out, exist_ok=True)
        except OSError as err:
            raise ValueError(f"cannot write to --out {args.out!r}: "
                             f"{err.strerror or err}") from None
    except ValueError as err:
        return fail(err)

    n_cases = len(study.cases())
    print(f"{study.describe()}: {n_cases} cases into {args.out}/ ({executor.describe()})",
          flush=True)
    with executor:
        try:
            result = run_study(
                study, args.out, executor=executor, max_cases=args.max_cases,
                progress=getattr(args, "progress", None),
                on_warning=lambda m: sys.stderr.write(f"{PROG}: warning: {m}\n"))
        except ValueError as err:  # e.g. --out holds another study
            return fail(err)
        print()
        print(results_table(study, result.frame))
        command = " ".join([PROG] + [shlex.quote(a) for a in (argv or [])]) if argv else None
        paths = write_outputs(
            result, plots=getattr(args, "plots", True), command=command, executor=executor,
            on_failure=lambda m: sys.stderr.write(f"{PROG}: warning: {m}\n"))
    print()
    print(f"wrote {len(paths)} files to {result.out}/: " + ", ".join(p.name for p in paths))
    per_worker = ("" if getattr(executor, "address", None) else
                  f"{result.real_time_factor / max(1, executor.workers):.1f}x per worker, ")
    print(f"computed {result.n_computed} cases ({result.n_reused} reused) in "
          f"{result.wall_s:.1f} s: {result.cases_per_s:.2f} cases/s, real-time factor "
          f"{result.real_time_factor:.1f}x ({per_worker}{executor.describe()})")
    counts = result.frame["status"].value_counts().to_dict() if len(result.frame) else {}
    failed = {k: v for k, v in counts.items() if k != "ok"}
    if failed:
        print("failed cases: " + ", ".join(f"{v} {k}" for k, v in sorted(failed.items())))
    if result.lost:
        sys.stderr.write(f"{PROG}: {len(result.lost)} cases were lost by the executor "
                         f"({result.lost[0][1]}); rerun the same command to compute them\n")
    if result.interrupted or not result.complete:
        why = ("interrupted" if result.interrupted else "lost cases" if result.lost
               else "--max-cases reached")
        sys.stderr.write(f"{PROG}: {why}: {len(result.frame)} of {result.n_total} cases "
                         "finished; rerun the same command to go on\n")
    if result.interrupted:
        return 130
    if result.lost or counts.get("error"):
        return 1
    return 0
