"""``pam-eval``: run controllers through the paper's five experiments, Table 4 style.

::

    pam-eval --controller pismc                       # the five experiments, one seed
    pam-eval --controller pismc smc pid --seeds 5 --out results/
    pam-eval --controller pid --experiments step poly7
    pam-eval --controller pid --gains lab/pid             # gains tuned by pam-tune
    pam-eval --list                                   # controllers and experiments
    pam-eval --controller sac --model runs/sac0       # a pam-train run folder
    pam-eval --controller ppo --model logs/ppo/PAM-Track-v0_1   # an rl-zoo3 run folder
    pam-eval --controller td3 --model agent.zip --policy-hz 100 --no-vecnormalize
    pam-eval --controller pismc smc pid --robustness 200 --out study/   # Monte Carlo
    pam-eval --controller pismc --sweep payload_kg=0.45:3.0:12 --out sweep/
    pam-eval ... --workers 2 | --executor ray [--address ...]
    pam-eval --env PAM-Joint-v0 --controller pismc pid --seeds 3 --out joint/
    pam-eval --env PAM-Joint-v0 --controller pismc pid --sweep m=0.1:0.6:6 --out sweep_m/

Prints the comparison with Table 4 (and the step response) on stdout, the wall time and
the real-time factor; a progress bar and one-line warnings go to stderr. ``--out DIR``
writes ``results.csv``, ``report.md`` and PNG figures. ``--robustness`` and ``--sweep``
run a robustness study instead (:mod:`pam_gym.eval.robustness`, flags in
:mod:`pam_gym.eval.robustness_cli`).

``--env PAM-Joint-v0`` scores the antagonistic joint instead of the linear rig (default
``PAM-Track-v0``): the controller names map onto the joint's through one table
(:data:`pam_gym.eval.envs.JOINT_CONTROLLERS`: ``pismc`` runs ``pismc_joint``, ``ppo``
the family ``ppo_joint``, ...), the errors are cable at the pulley in mm and angles in
degrees (:func:`pam_gym.eval.suite.score_joint`), and the studies sample and sweep the
joint (:mod:`pam_gym.eval.joint_quantities`). A joint controller on the rig, a name
whose joint controller this install does not have, and the rig's options on the joint
(``--fidelity rig``, ``--gains`` files of the rig's controllers) exit 2 saying why.

Everything is checked before anything runs (:func:`check_arguments`): names, each
given once (an option, a controller, an experiment), the plant preset, the seeds (from 0
to 2^63 - 1), that the study flags come with a study and pam-eval's own ``--seeds`` and
``--seed-start`` without one, every trained model (found, loaded, of the algorithm
``--controller`` names, with its ``VecNormalize`` statistics;
:mod:`pam_gym.baselines.files`), the optional packages a run needs (the ``rl`` extra
for a policy controller, ``ray`` for ``--executor ray``) and that ``--out`` can be
written. The shared argparse pieces are :mod:`pam_gym.cli_args`.

Exit status: 0 all runs succeeded; 1 some runs failed (reported, the rest written);
2 bad arguments (one line on stderr, nothing run); 130 interrupted by Ctrl-C, at any
point (one line on stderr saying what was kept).
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

from pam_gym.cli_args import (
    INT_MAX,
    ArgumentParser,
    add_model_arguments,
    check_writable_folder,
    fail,
    folder,
    int_at_least,
    interrupted,
    model_overrides,
    seed,
)

__all__ = ["MAX_SEEDS", "Checked", "check_arguments", "main"]

PROG = "pam-eval"

#: The most ``--seeds`` one run takes: its episodes run one after the other in this
#: process (a robustness study spreads more samples over workers).
MAX_SEEDS = 10_000


def _parser() -> ArgumentParser:
    p = ArgumentParser(prog=PROG, description="Evaluate PAM controllers on the paper's five "
                "experiments (Table 4) in the PAM-Track-v0 simulator (or on the "
                "PAM-Joint-v0 joint: --env).",
                epilog="exit status: 0 all runs succeeded, 1 some runs failed (reported, "
                "the rest written), 2 bad arguments (nothing run), 130 interrupted")
    from pam_gym.eval.envs import EVAL_ENVS, JOINT_CONTROLLERS

    p.add_argument("--env", choices=EVAL_ENVS, default=EVAL_ENVS[0],
                   help=f"the env to score on (default {EVAL_ENVS[0]}); on {EVAL_ENVS[1]} "
                   f"the names {', '.join(JOINT_CONTROLLERS)} run the joint's controllers "
                   "(errors in mm of cable at the pulley and in degrees)")
    p.add_argument("--controller", "-c", nargs="+", metavar="NAME",
                   help="controller name(s), see --list")
    p.add_argument("--experiments", "-e", nargs="+", metavar="ID",
                   help="experiment id(s) (default: all five)")
    p.add_argument("--seeds", type=int_at_least(1, MAX_SEEDS), metavar="N",
                   help=f"number of seeds per run, 1 to {MAX_SEEDS} (default 1); mean +- "
                   "sample std")
    p.add_argument("--seed-start", type=seed, metavar="S",
                   help="first seed, 0 to 2^63 - 1 (default 0)")
    p.add_argument("--fidelity", choices=("lab", "ideal", "rig"), default="lab",
                   help="lab: the paper's rig (valve lag, sensor noise); ideal: none; rig: "
                   "lab plus hysteresis, friction, line, heat transfer, valve non-idealities")
    p.add_argument("--params", default="reconstructed", metavar="PRESET",
                   help="plant preset: reconstructed (default) or geometry_fixed")
    p.add_argument("--gains", nargs="+", metavar="FILE.json|NAME",
                   help="gains files from pam-tune, one per controller they name (each "
                   "must be among --controller), or shipped ones by name, e.g. lab/pid")
    p.add_argument("--out", "-o", type=folder, metavar="DIR",
                   help="write results.csv, report.md and PNG figures here")
    p.add_argument("--plots", action=argparse.BooleanOptionalAction, default=True,
                   help="write the figures with --out (default: yes)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="progress bar on stderr (default: only on a terminal)")
    p.add_argument("--list", action="store_true", help="list controllers and experiments")
    add_model_arguments(p)
    from pam_gym.eval.robustness_cli import add_arguments

    add_arguments(p)
    return p


def _fail(message: object) -> NoReturn:
    fail(PROG, message)


def _available_controllers() -> list[str]:
    try:
        from pam_gym import controllers
    except Exception as err:  # noqa: BLE001
        _fail(f"cannot import the controllers package: {err}")
    return controllers.available()


def _print_list(env: str) -> None:
    from pam_gym.baselines.families import FAMILIES
    from pam_gym.eval.envs import JOINT_CONTROLLERS, is_joint_controller
    from pam_gym.eval.experiments import EXPERIMENTS
    from pam_gym.eval.paper import TABLE4
    from pam_gym.extras import install_command, is_installed
    from pam_gym.registration import ENV_ID

    rl_missing = not is_installed("rl")
    known = _available_controllers()
    if env == ENV_ID:
        print("controllers:")
        for name in known:
            if is_joint_controller(name):
                continue
            needs = (f"  (needs {install_command('rl')})" if rl_missing and name in FAMILIES
                     else "")
            print(f"  {name}{needs}")
    else:
        print(f"controllers on {env} (name -> the joint's controller):")
        for name, target in JOINT_CONTROLLERS.items():
            state = "" if target in known else "  (not in this install yet)"
            print(f"  {name:<6} -> {target}{state}")
    print("experiments (Table 4 order):")
    for e in EXPERIMENTS.values():
        paper = TABLE4[e.id]
        windows = []
        if e.max_error_from_s is not None:
            windows.append(f"max error t >= {e.max_error_from_s:g} s "
                           f"(paper {paper.max_error_mm:g} mm)")
        if e.ss_windows_s:
            spans = ", ".join(f"[{a:g}, {b:g})" for a, b in e.ss_windows_s)
            windows.append(f"S.S. error {spans} s (paper {paper.ss_error_mm:g} mm)")
        print(f"  {e.id:<11} {e.duration_s:>5g} s  Fig. {e.figure}: {e.title}; "
              + "; ".join(windows))


def _twice(flag: str, values: Sequence[str], what: str) -> None:
    """Exit 2 if a name is given twice (its runs would be duplicated and counted twice)."""
    twice = [v for i, v in enumerate(values) if v in values[:i]]
    if twice:
        _fail(f"{flag} {' '.join(values)}: {twice[0]!r} given twice; list each {what} once")


def _check_names(args: argparse.Namespace) -> None:
    """Controllers and experiments: known, each once; the controllers are the env's
    (on PAM-Joint-v0 ``args.controller`` becomes the joint's names,
    :func:`pam_gym.eval.envs.resolve_controllers`)."""
    from pam_gym.eval.envs import resolve_controllers
    from pam_gym.eval.experiments import EXPERIMENT_IDS
    from pam_gym.registration import ENV_ID

    if not args.controller:
        _fail("no controller given: pass --controller NAME (see --list)")
    known = _available_controllers()
    if args.env == ENV_ID:
        unknown = [c for c in args.controller if c not in known and "@" not in c]
        if unknown:
            _fail(f"unknown controller {', '.join(map(repr, unknown))}; valid: "
                  f"{', '.join(known)}")
    _twice("--controller", args.controller, "controller")
    try:
        resolved = resolve_controllers(args.controller, args.env, known)
    except ValueError as err:
        _fail(f"--controller: {err}")
    twice = [v for i, v in enumerate(resolved) if v in resolved[:i]]
    if twice:
        given = [g for g, r in zip(args.controller, resolved, strict=True) if r == twice[0]]
        _fail(f"--controller {' '.join(given)}: both run {twice[0]!r} on {args.env}; list "
              "it once")
    args.controller = resolved
    if args.experiments:
        bad = [e for e in args.experiments if e not in EXPERIMENT_IDS]
        if bad:
            _fail(f"unknown experiment {', '.join(map(repr, bad))}; valid: "
                  f"{', '.join(EXPERIMENT_IDS)}")
        _twice("--experiments", args.experiments, "experiment")


def _check_env_options(args: argparse.Namespace) -> None:
    """The options of one env only (exit 2 with the reason and the fix): on PAM-Joint-v0
    ``--fidelity rig`` and ``--gains`` files of the rig's controllers; the plant
    (``--params``) must be one the env takes."""
    from pam_gym.eval.envs import is_joint_controller, resolve_plant
    from pam_gym.registration import ENV_ID

    if args.env != ENV_ID:
        if args.fidelity == "rig":
            _fail(f"--fidelity rig is the linear rig's tier (hysteresis, line, heat "
                  f"transfer); {args.env} has lab and ideal: pass --fidelity lab or ideal, "
                  f"or --env {ENV_ID}")
        if args.gains:
            from pam_gym.eval.gains import read_gains

            for spec in args.gains:
                try:
                    name = read_gains(spec).controller
                except ValueError as err:
                    _fail(err)
                if not is_joint_controller(name):
                    _fail(f"--gains {spec}: the file is for the linear rig's {name!r}, "
                          f"whose gains do not carry over to {args.env} (the joint's laws "
                          f"have their own); drop --gains, or pass --env {ENV_ID}")
    try:
        resolve_plant(args.env, args.params)
    except (ValueError, TypeError) as err:
        _fail(f"--params {args.params}: {' '.join(str(err).split())}")


@dataclass(frozen=True)
class Checked:
    """pam-eval's arguments, checked (:func:`check_arguments`).

    :param args: the parsed arguments, defaults filled in (``seeds`` 1, ``seed_start`` 0)
    :param overrides: controller -> keyword overrides from ``--model`` and friends
    :param out: the ``--out`` folder (created, writable), or None
    :param study: the checked study (:class:`pam_gym.eval.robustness_cli.StudyPlan`),
        or None for a plain evaluation
    """

    args: argparse.Namespace
    overrides: dict[str, dict[str, Any]]
    out: Path | None
    study: Any = None
    #: the controllers to run: names, and ``(label, factory)`` pairs for shipped seeds
    specs: Any = None
    #: family -> its seeds' labels, for the families run as several seeds
    seed_families: Any = None


def check_arguments(argv: Sequence[str]) -> Checked | None:
    """Parse and check pam-eval's arguments; nothing runs.

    :returns: the checked arguments, or None after ``--list`` printed the names
    :raises SystemExit: 2 on a bad argument (one line on stderr), 0 after ``--help``
    """
    args = _parser().parse_args(list(argv))
    if args.list:
        _print_list(args.env)
        return None
    from pam_gym.eval import robustness_cli

    _check_names(args)
    _check_env_options(args)
    if robustness_cli.is_study(args):
        try:
            plan = robustness_cli.check(args)
        except ValueError as err:
            _fail(err)
        return Checked(args, {}, plan.out, plan)
    for flag in robustness_cli.study_flags_given(args):
        _fail(f"{flag} is a study flag: it needs --robustness N or --sweep NAME=LO:HI:N; "
              "drop it for a plain evaluation")
    if args.seeds is None:
        args.seeds = 1
    if args.seed_start is None:
        args.seed_start = 0
    if args.seed_start + args.seeds - 1 > INT_MAX:
        _fail(f"--seed-start {args.seed_start} --seeds {args.seeds}: the last seed, "
              f"{args.seed_start + args.seeds - 1}, is above 2^63 - 1; pass --seed-start "
              f"<= {INT_MAX - args.seeds + 1}")
    overrides = model_overrides(args, PROG)
    if args.gains:
        from pam_gym.eval.gains import gains_overrides

        try:
            for name, gains in gains_overrides(args.gains, args.controller).items():
                overrides.setdefault(name, {}).update(gains)
        except ValueError as err:
            _fail(err)
    from pam_gym.eval.aggregate import seed_specs

    try:
        specs, seed_families = seed_specs(args.controller, overrides)
    except (ValueError, FileNotFoundError, ImportError) as err:
        _fail(err)
    out = None
    if args.out is not None:
        try:
            out = check_writable_folder(args.out)
        except ValueError as err:
            _fail(err)
    return Checked(args, overrides, out, specs=specs, seed_families=seed_families)


class _Stage:
    """What pam-eval is doing, for the line a Ctrl-C ends it with."""

    where = "before anything ran; nothing was written"


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``pam-eval``; returns the exit status (see the module docs).

    A Ctrl-C at any point, while it checks, runs, prints or writes, ends it with one
    line on stderr (what was kept) and exit status 130.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    stage = _Stage()
    try:
        checked = check_arguments(argv)
        if checked is None:
            return 0
        if checked.study is not None:
            from pam_gym.eval import robustness_cli

            stage.where = (f"during the study; the finished cases are kept in "
                           f"{checked.args.out}/: rerun the same command to go on")
            return robustness_cli.run(checked.args, argv, checked.study)
        return _evaluate_owned(checked, argv, stage)
    except KeyboardInterrupt:
        return interrupted(PROG, stage.where)


def _evaluate_owned(checked: Checked, argv: list[str], stage: _Stage) -> int:
    """:func:`_evaluate`, holding ``--out`` as its one writer for the whole run: another
    run writing there, or a study's folder, is refused (exit 2) before anything runs
    (:mod:`pam_gym.eval.folder_owner`)."""
    if checked.out is None:
        return _evaluate(checked, argv, stage)
    from contextlib import ExitStack

    from pam_gym.eval.folder_owner import own_folder

    with ExitStack() as owned:
        try:
            owned.enter_context(own_folder(checked.out, "evaluation", " ".join(
                [PROG] + [shlex.quote(a) for a in argv])))
        except ValueError as err:
            _fail(err)
        return _evaluate(checked, argv, stage)


def _evaluate(checked: Checked, argv: list[str], stage: _Stage) -> int:
    """Run a checked plain evaluation; print and write its results."""
    args = checked.args
    stage.where = "while starting; nothing was written"
    from tqdm.auto import tqdm

    from pam_gym.eval.report import angle_table, comparison_table, step_table, write_outputs
    from pam_gym.eval.suite import run_suite

    def warn(message: str) -> None:
        tqdm.write(f"{PROG}: warning: {message}", file=sys.stderr)

    stage.where = "while running; nothing was written"
    result = run_suite(
        checked.specs or args.controller, args.experiments, args.seeds,
        seed_start=args.seed_start,
        fidelity=args.fidelity, params=args.params,
        controller_overrides=checked.overrides, keep_traces=bool(checked.out and args.plots),
        progress=args.progress, on_failure=warn, env=args.env,
    )
    stage.where = ("before the results were written; rerun the command" if checked.out
                   else "")
    frame = result.frame
    seeds = result.settings["seeds"]
    print(f"{args.env}, {args.fidelity} fidelity, {args.params} plant, "
          f"seed{'s' if len(seeds) > 1 else ''} {seeds[0]}"
          + (f"..{seeds[-1]}" if len(seeds) > 1 else "")
          + ("; mean +- sample std over seeds" if len(seeds) > 1 else ""))
    print()
    cable = "" if args.env == "PAM-Track-v0" else " of cable at the pulley"
    print(f"Max and steady-state (S.S.) tracking error, mm{cable}; ratio = controller / "
          "paper (Table 4)")
    print(comparison_table(frame))
    angles = angle_table(frame)
    if angles:
        print()
        print("The same as angles, deg")
        print(angles)
    st = step_table(frame)
    if st:
        print()
        print("Step response (paper: no overshoot, < 0.1 mm within 0.5 s)")
        print(st)
    aggregated = None
    if checked.seed_families:
        from pam_gym.eval.aggregate import aggregate_frame, aggregate_table

        aggregated = aggregate_frame(frame)
        print()
        print("Over training seeds: interquartile mean [95 % stratified bootstrap interval], "
              "mm (a classical controller: over the evaluation seeds)")
        print(aggregate_table(aggregated))
    n_failed = int((frame["status"] != "ok").sum())
    print()
    if checked.out is not None:
        stage.where = (f"while writing the results to {os.fspath(checked.out)}/; some may "
                       "be missing or partial: rerun the command")
        command = " ".join([PROG] + [shlex.quote(a) for a in argv])
        paths = write_outputs(result, checked.out, plots=args.plots, command=command,
                              on_failure=warn)
        if aggregated is not None:
            from pam_gym.eval.aggregate import write_aggregate

            paths += write_aggregate(aggregated, checked.out, command)
        print(f"wrote {len(paths)} files to {os.fspath(checked.out)}/: "
              + ", ".join(p.name for p in paths))
        stage.where = f"after writing the results to {os.fspath(checked.out)}/"
    print(f"wall time {result.wall_s:.2f} s for {result.sim_s:.1f} simulated s: "
          f"real-time factor {result.real_time_factor:.1f}x")
    if result.interrupted:
        sys.stderr.write(f"{PROG}: interrupted; the results so far were kept\n")
        return 130
    if n_failed:
        sys.stderr.write(f"{PROG}: {n_failed} of {len(frame)} runs failed (see above)\n")
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
