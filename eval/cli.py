"""``pam-eval``: run controllers through the paper's five experiments, Table 4 style.

::

    pam-eval --controller pismc                       # the five experiments, one seed
    pam-eval --controller pismc smc pid --seeds 5 --out results/
    pam-eval --controller pid --experiments step poly7
    pam-eval --list                                   # controllers and experiments
    pam-eval --controller sac --model runs/sac0       # a pam-train run folder
    pam-eval --controller ppo --model logs/ppo/PAM-Track-v0_1   # an rl-zoo3 run folder
    pam-eval --controller td3 --model agent.zip --policy-hz 100 --no-vecnormalize
    pam-eval --controller pismc smc pid --robustness 200 --out study/   # Monte Carlo
    pam-eval --controller pismc --sweep payload_kg=0.45:3.0:12 --out sweep/
    pam-eval ... --workers 2 | --executor ray [--address ...]

Prints the comparison with Table 4 (and the step response) on stdout, the wall time and
the real-time factor; a progress bar and one-line warnings go to stderr. ``--out DIR``
writes ``results.csv``, ``report.md`` and PNG figures. ``--robustness`` and ``--sweep``
run a robustness study instead (:mod:`pam_gym.eval.robustness`, flags in
:mod:`pam_gym.eval.robustness_cli`).

Everything is checked before anything runs: names, the plant preset, every trained
model (found, loaded, of the algorithm ``--controller`` names, with its ``VecNormalize``
statistics; :mod:`pam_gym.baselines.files`), the optional packages a run needs (the
``rl`` extra for a policy controller, ``ray`` for ``--executor ray``) and that ``--out``
can be written. The shared argparse pieces are :mod:`pam_gym.cli_args`.

Exit status: 0 all runs succeeded; 1 some runs failed (reported, the rest written);
2 bad arguments (one line on stderr, nothing run); 130 interrupted (partial results
written).
"""

from __future__ import annotations

import argparse
import os
import shlex
import sys
from collections.abc import Sequence
from typing import NoReturn

from pam_gym.cli_args import (
    ArgumentParser,
    add_model_arguments,
    check_writable_folder,
    fail,
    int_at_least,
    model_overrides,
    require_extra_or_exit,
)

__all__ = ["main"]

PROG = "pam-eval"


def _parser() -> ArgumentParser:
    p = ArgumentParser(prog=PROG, description="Evaluate PAM controllers on the paper's five "
                "experiments (Table 4) in the PAM-Track-v0 simulator.",
                epilog="exit status: 0 all runs succeeded, 1 some runs failed (reported, "
                "the rest written), 2 bad arguments (nothing run), 130 interrupted")
    p.add_argument("--controller", "-c", nargs="+", metavar="NAME",
                   help="controller name(s), see --list")
    p.add_argument("--experiments", "-e", nargs="+", metavar="ID",
                   help="experiment id(s) (default: all five)")
    p.add_argument("--seeds", type=int_at_least(1), default=1, metavar="N",
                   help="number of seeds per run (default 1); mean +- sample std")
    p.add_argument("--seed-start", type=int_at_least(0), default=0, metavar="S",
                   help="first seed (default 0)")
    p.add_argument("--fidelity", choices=("lab", "ideal"), default="lab",
                   help="lab: the paper's rig (valve lag, sensor noise); ideal: none")
    p.add_argument("--params", default="reconstructed", metavar="PRESET",
                   help="plant preset: reconstructed (default) or geometry_fixed")
    p.add_argument("--out", "-o", metavar="DIR",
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


def _fail(message: str) -> NoReturn:
    fail(PROG, message)


def _available_controllers() -> list[str]:
    try:
        from pam_gym import controllers
    except Exception as err:  # noqa: BLE001
        _fail(f"cannot import the controllers package: {err}")
    return controllers.available()


def _print_list() -> None:
    from pam_gym.baselines.config import ALGOS
    from pam_gym.eval.experiments import EXPERIMENTS
    from pam_gym.eval.paper import TABLE4
    from pam_gym.extras import install_command, is_installed

    rl_missing = not is_installed("rl")
    print("controllers:")
    for name in _available_controllers():
        needs = f"  (needs {install_command('rl')})" if rl_missing and name in ALGOS else ""
        print(f"  {name}{needs}")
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


def _validate(args: argparse.Namespace) -> dict:
    """Every argument checked before anything runs (exit 2 on the first bad one)."""
    from pam_gym.eval.experiments import EXPERIMENT_IDS
    from pam_gym.params import resolve_params

    if not args.controller:
        _fail("no controller given: pass --controller NAME (see --list)")
    known = _available_controllers()
    unknown = [c for c in args.controller if c not in known]
    if unknown:
        _fail(f"unknown controller {', '.join(map(repr, unknown))}; valid: {', '.join(known)}")
    if len(set(args.controller)) != len(args.controller):
        _fail(f"controller given twice: {' '.join(args.controller)}")
    if args.experiments:
        bad = [e for e in args.experiments if e not in EXPERIMENT_IDS]
        if bad:
            _fail(f"unknown experiment {', '.join(map(repr, bad))}; valid: "
                  f"{', '.join(EXPERIMENT_IDS)}")
    try:
        resolve_params(args.params)
    except ValueError as err:
        _fail(" ".join(str(err).split()))
    overrides = model_overrides(args, PROG)
    out = None
    if args.out:
        try:
            out = check_writable_folder(args.out)
        except ValueError as err:
            _fail(str(err))
    return {"overrides": overrides, "out": out}


def _check_study(args: argparse.Namespace) -> None:
    """What a study needs that its own checks (:mod:`pam_gym.eval.robustness_cli`) do not
    cover, checked before it starts: the packages, and every trained model."""
    if getattr(args, "executor", None) == "ray":
        require_extra_or_exit(PROG, "ray", "--executor ray")
    if args.controller:
        known = _available_controllers()
        if all(c in known for c in args.controller):  # unknown names: the study says so
            model_overrides(args, PROG)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``pam-eval``; returns the exit status (see the module docs)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = _parser().parse_args(argv)
    if args.list:
        _print_list()
        return 0
    from pam_gym.eval import robustness_cli

    if robustness_cli.is_study(args):
        _check_study(args)
        return robustness_cli.run(args, argv)
    checked = _validate(args)

    from tqdm.auto import tqdm

    from pam_gym.eval.report import comparison_table, step_table, write_outputs
    from pam_gym.eval.suite import run_suite

    def warn(message: str) -> None:
        tqdm.write(f"{PROG}: warning: {message}", file=sys.stderr)

    result = run_suite(
        args.controller, args.experiments, args.seeds, seed_start=args.seed_start,
        fidelity=args.fidelity, params=args.params,
        controller_overrides=checked["overrides"], keep_traces=bool(args.out and args.plots),
        progress=args.progress, on_failure=warn,
    )
    frame = result.frame
    seeds = result.settings["seeds"]
    print(f"PAM-Track-v0, {args.fidelity} fidelity, {args.params} plant, "
          f"seed{'s' if len(seeds) > 1 else ''} {seeds[0]}"
          + (f"..{seeds[-1]}" if len(seeds) > 1 else "")
          + ("; mean +- sample std over seeds" if len(seeds) > 1 else ""))
    print()
    print("Max and steady-state (S.S.) tracking error, mm; ratio = controller / paper "
          "(Table 4)")
    print(comparison_table(frame))
    st = step_table(frame)
    if st:
        print()
        print("Step response (paper: no overshoot, < 0.1 mm within 0.5 s)")
        print(st)
    n_failed = int((frame["status"] != "ok").sum())
    print()
    if checked["out"] is not None:
        command = " ".join([PROG] + [shlex.quote(a) for a in argv])
        paths = write_outputs(result, checked["out"], plots=args.plots, command=command,
                              on_failure=warn)
        print(f"wrote {len(paths)} files to {os.fspath(checked['out'])}/: "
              + ", ".join(p.name for p in paths))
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
