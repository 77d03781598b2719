"""``pam-eval --robustness N`` and ``pam-eval --sweep NAME=LO:HI:N``: the argparse glue.

::

    pam-eval --controller pismc smc pid --robustness 200 --out study/     # Monte Carlo
    pam-eval --controller pismc --sweep payload_kg=0.45:3.0:12 --out sweep/
    pam-eval ... --workers 2                     # local processes (default: all cores)
    pam-eval ... --executor ray [--address ...]  # the same study on a Ray cluster
    pam-eval --controller pid --robustness 50 --experiments step sine_1hz --out quick/

:func:`add_arguments` adds the study's flags to pam-eval's parser; :func:`is_study` says
whether the parsed arguments ask for a study, :func:`check` checks every argument of one
(nothing runs, nothing is written but the ``--out`` folder) and :func:`run` runs it. It
uses pam-eval's ``--controller``, ``--experiments``, ``--fidelity``, ``--params``,
``--model``, ``--env`` (a study of PAM-Joint-v0 samples the joint's randomisation and
sweeps its quantities: :mod:`pam_gym.eval.joint_quantities`), ``--out`` (required: the
cases are written there as they finish, and a rerun of the same command resumes),
``--plots`` and ``--progress``. A policy family with shipped training seeds
(``--controller ppo_rig``) runs as its seeds, ``ppo_rig@0`` ...
(:func:`pam_gym.eval.studies.expand_seeds`), as in a plain pam-eval; ``ppo_rig@3`` runs
one, and the report pools each family's seeds.

The study flags are read as text and checked by :func:`check`, so a parser without
pam-eval's types gives the same one-line errors: ``--study-seed`` a seed (an integer
from 0 to 2^63 - 1), ``--robustness`` and ``--max-cases`` integers >= 1, ``--workers``
from 1 to :data:`MAX_WORKERS`, ``--executor`` ``local`` or ``ray``, ``--address`` not
empty and only with ``--executor ray``. Without ``--robustness`` or ``--sweep`` they
are refused (:func:`study_flags_given`); pam-eval's ``--seeds`` and ``--seed-start``
are refused in a study (each sample has its own noise seed).

Exit status: 0 every case ran (failed cases are results: they are in the report), or
``--max-cases`` stopped the run (the report says INCOMPLETE; rerun to go on); 1 some
cases raised an exception that is not a plant failure (status ``error``, e.g. a
controller bug) or were lost by the executor; 2 bad arguments (one line on stderr,
nothing run); 130 interrupted (what finished is kept; rerun to go on).
"""

from __future__ import annotations

import argparse
import shlex
import sys
from collections.abc import Sequence
from contextlib import ExitStack
from dataclasses import dataclass
from pathlib import Path
from typing import Any

__all__ = ["MAX_WORKERS", "StudyPlan", "add_arguments", "check", "is_study", "run",
           "study_flags_given"]

PROG = "pam-eval"

#: The most ``--workers`` a study takes: one process (or Ray CPU) each, and a local pool
#: starts one per case in flight, so a mistyped 10**6 would fork until the machine stalls.
MAX_WORKERS = 1024

#: The flags that only a study reads (argparse dest -> flag), default None = not given.
_STUDY_ONLY = {"study_seed": "--study-seed", "workers": "--workers",
               "executor": "--executor", "address": "--address", "max_cases": "--max-cases"}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the study flags (``--robustness``, ``--sweep``, ``--study-seed``, ``--workers``,
    ``--executor``, ``--address``, ``--max-cases``) to pam-eval's parser."""
    from pam_gym.eval.joint_quantities import JOINT_QUANTITIES
    from pam_gym.quantities import QUANTITIES

    g = parser.add_argument_group(
        "robustness study", "Monte Carlo over perturbed plants, or a one-quantity sweep "
        "(pam_gym.eval.studies documents the distribution); needs --out")
    g.add_argument("--robustness", metavar="N",
                   help="Monte Carlo over N sampled plants (plus the nominal one)")
    g.add_argument("--sweep", metavar="NAME=LO:HI:N",
                   help="sweep one quantity over N points from LO to HI (in the unit "
                   f"of its name), the rest nominal; NAME: {', '.join(QUANTITIES)}; with "
                   f"--env PAM-Joint-v0: {', '.join(JOINT_QUANTITIES)} (SI units, "
                   "pam_gym.eval.joint_quantities)")
    g.add_argument("--study-seed", metavar="S",
                   help="seed of the study's samples and sensor noise, 0 to 2^63 - 1 "
                   "(default 0)")
    g.add_argument("--workers", metavar="N",
                   help=f"parallel workers, 1 to {MAX_WORKERS} (default: all cores; 1: in "
                   "this process)")
    g.add_argument("--executor", metavar="{local,ray}",
                   help="local processes (default) or Ray tasks")
    g.add_argument("--address", metavar="ADDR",
                   help="with --executor ray: an existing cluster (default: a local Ray "
                   "started for the run)")
    g.add_argument("--max-cases", metavar="K",
                   help="compute at most K of the missing cases, then stop")


def is_study(args: argparse.Namespace) -> bool:
    """True when the arguments ask for a study (``--robustness`` or ``--sweep``)."""
    return (getattr(args, "robustness", None) is not None
            or getattr(args, "sweep", None) is not None)


def study_flags_given(args: argparse.Namespace) -> list[str]:
    """The study-only flags among ``args`` (``--workers``, ``--executor``, ...), in the
    order of the parser; a plain evaluation refuses them."""
    return [flag for dest, flag in _STUDY_ONLY.items() if getattr(args, dest, None) is not None]


def _one_line(err: BaseException) -> str:
    return " ".join(str(err).split())


@dataclass(frozen=True)
class StudyPlan:
    """A study's checked arguments (:func:`check`).

    :param study: the :class:`pam_gym.eval.studies.Study`
    :param executor: where its cases run (not started yet)
    :param out: the study folder (created, writable)
    :param max_cases: compute at most this many missing cases, or None
    """

    study: Any
    executor: Any
    out: Path
    max_cases: int | None


def _int_flag(args: argparse.Namespace, dest: str, minimum: int, maximum: int | None = None,
              what: str = "") -> int | None:
    from pam_gym.cli_args import INT_MAX, parse_int

    value = getattr(args, dest, None)
    if value is None:
        return None
    try:
        return parse_int(value, minimum, INT_MAX if maximum is None else maximum, what)
    except ValueError as err:
        raise ValueError(f"{_STUDY_ONLY.get(dest, '--' + dest.replace('_', '-'))} {value}: "
                         f"{err}") from None


def check(args: argparse.Namespace) -> StudyPlan:
    """Check every argument of the study ``args`` asks for; nothing runs.

    In order: the flags (one study, a controller, ``--out``, no ``--seeds`` or
    ``--seed-start``), the study flags' values, the names (controllers, experiments,
    plant), the packages (``ray``) and every trained model (:func:`pam_gym.cli_args.
    model_overrides`, which exits 2 itself on a bad ``--model``), the study (every sweep
    point a valid plant), the executor, and last the ``--out`` folder, created and
    proved writable.

    :raises ValueError: one line naming the argument, the value and what is valid.
    """
    from pam_gym.cli_args import SEED_RANGE, check_writable_folder, model_overrides
    from pam_gym.eval.executors import EXECUTORS, make_executor
    from pam_gym.eval.studies import monte_carlo, sweep
    from pam_gym.eval.suite import validate

    if args.robustness is not None and args.sweep is not None:
        raise ValueError("--robustness and --sweep are two studies; pass one of them")
    if not getattr(args, "controller", None):
        raise ValueError("no controller given: pass --controller NAME (see --list)")
    for dest, flag in (("seeds", "--seeds"), ("seed_start", "--seed-start")):
        if getattr(args, dest, None) is not None:
            raise ValueError(f"{flag} does not apply to a study (each sample has its own "
                             "noise seed); use --study-seed S to change the samples")
    out = getattr(args, "out", None)
    if out is None:
        raise ValueError("a study needs --out DIR: its cases are written there as they "
                         "finish, so that a rerun resumes")
    n = None
    if args.robustness is not None:
        try:
            n = _int_flag(args, "robustness", 1)
        except ValueError:
            raise ValueError(f"--robustness {args.robustness}: the number of samples (N) "
                             f"must be an integer >= 1 (and < 2^63)") from None
    seed = _int_flag(args, "study_seed", 0, what=SEED_RANGE)
    workers = _int_flag(args, "workers", 1, MAX_WORKERS)
    max_cases = _int_flag(args, "max_cases", 1)
    name = "local" if args.executor is None else args.executor
    if name not in EXECUTORS:
        raise ValueError(f"--executor: unknown executor {name!r}; valid: local (processes "
                         "on this machine), ray (Ray tasks)")
    address = getattr(args, "address", None)
    if address is not None and not address.strip():
        raise ValueError("--address '': an empty address; pass the Ray cluster's address "
                         "(e.g. auto or ray://host:10001), or drop --address for a local Ray")
    from pam_gym.eval.cases import registered_name
    from pam_gym.registration import ENV_ID

    env = getattr(args, "env", ENV_ID)
    validate(list(dict.fromkeys(registered_name(c) for c in args.controller)),
             getattr(args, "experiments", None), 1, getattr(args, "fidelity", "lab"),
             getattr(args, "params", None), 1000.0, env)
    if name == "ray":
        from pam_gym.extras import require_extra

        require_extra("ray", "--executor ray")  # a ValueError too: one line
    overrides = model_overrides(args, PROG)
    if getattr(args, "gains", None):
        from pam_gym.eval.gains import gains_overrides

        for ctrl, gains in gains_overrides(args.gains, args.controller).items():
            overrides.setdefault(ctrl, {}).update(gains)
    from pam_gym.eval.studies import expand_seeds

    try:  # a policy family runs as its shipped seeds, as in a plain pam-eval
        labels, overrides = expand_seeds(args.controller, overrides)
    except FileNotFoundError as err:
        raise ValueError(str(err)) from None
    common = {"experiments": getattr(args, "experiments", None),
              "seed": 0 if seed is None else seed,
              "fidelity": getattr(args, "fidelity", "lab"),
              "params": getattr(args, "params", None), "controller_overrides": overrides,
              "env": env}
    if n is not None:
        study = monte_carlo(labels, n, **common)
    else:
        study = sweep(labels, args.sweep, **common)
    executor = make_executor(name, workers, address)
    return StudyPlan(study, executor, check_writable_folder(out), max_cases)


def run(args: argparse.Namespace, argv: Sequence[str] | None = None,
        plan: StudyPlan | None = None) -> int:
    """Run the study the parsed arguments describe; returns the exit status (module docs).

    :param args: pam-eval's parsed arguments with :func:`add_arguments`' flags
    :param argv: the command line, for the report (optional)
    :param plan: the arguments already checked by :func:`check` (default: check them
        here; a bad one is one line on stderr and exit status 2)
    """
    from pam_gym.eval.folder_owner import own_folder

    def fail(err: BaseException) -> int:
        sys.stderr.write(f"{PROG}: error: {_one_line(err)}\n")
        return 2

    if plan is None:
        try:
            plan = check(args)  # model paths come back absolute: workers start anywhere
        except ValueError as err:
            return fail(err)
    command = " ".join([PROG] + [shlex.quote(a) for a in (argv or [])]) if argv else None
    with ExitStack() as owned:  # one writer, from the first file to the report
        try:
            owned.enter_context(own_folder(plan.out, "study", command))
        except ValueError as err:  # another process writes there, or an evaluation's
            return fail(err)
        return _run_owned(args, plan, command, fail)


def _run_owned(args: argparse.Namespace, plan: StudyPlan, command: str | None,
               fail: Any) -> int:
    """:func:`run` once it holds the study folder."""
    from pam_gym.eval.robustness import run_study
    from pam_gym.eval.robustness_report import results_table, write_outputs

    study, executor = plan.study, plan.executor
    with executor:
        try:
            result = run_study(
                study, plan.out, executor=executor, max_cases=plan.max_cases,
                progress=getattr(args, "progress", None),
                on_warning=lambda m: sys.stderr.write(f"{PROG}: warning: {m}\n"),
                on_info=lambda m: print(m, flush=True))
        except ValueError as err:  # e.g. --out holds another study
            return fail(err)
        print()
        print(results_table(study, result.frame))
        paths = write_outputs(
            result, plots=getattr(args, "plots", True), command=command, executor=executor,
            on_failure=lambda m: sys.stderr.write(f"{PROG}: warning: {m}\n"))
    print()
    print(f"wrote {len(paths)} files to {result.out}/: " + ", ".join(p.name for p in paths))
    per_worker = ("" if getattr(executor, "address", None) else
                  f"{result.real_time_factor / max(1, executor.workers):.1f}x per worker, ")
    retried = f", {result.n_retried} failed before" if result.n_retried else ""
    print(f"computed {result.n_computed} cases ({result.n_reused} reused{retried}) in "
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
