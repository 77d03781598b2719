"""Score controllers on PAM-Joint-v0: ``python -m pam_gym.eval.joint_score``.

Until ``pam-eval`` takes the joint (issue 13), this runs the paper's five experiments
mapped onto the joint (theta_D = (x_D - x0) / r, docs/joint.md "References") through
``gym.make("PAM-Joint-v0", reference=id)``, lab fidelity, ``env.reset(seed=seed)`` and a
freshly reset controller, and prints per controller and experiment Table 4's two
figures with pam-eval's windows (:mod:`pam_gym.eval.experiments`) and functions
(:mod:`pam_gym.eval.metrics`): the maximum error and the steady-state error of the TRUE
angle (``info["theta"]`` - ``info["theta_ref"]``), in degrees and in mm of cable at the
env's pulley (r theta). The samples are pam-eval's: the reset and every step.

Then each controller's compute time per step, µs: ``act`` on one rig over the first
``--timing-steps`` observations of its sine_0.5hz run (the reset not timed), plant
excluded; one warm-up replay each (which also compiles), then ``--repeats`` rounds
replaying every controller in turn, the best round of each. The linear rig's
``pismc``, ``pid`` and ``smc`` are timed in the same process on the synthetic 1 kHz
observations of :mod:`pam_gym.controllers.speed`, as the reference for the paper's
claim that PISMC is "computationally less expensive than traditional SMC"; the ratio
column divides by ``smc``'s figure. On the joint the claim's own pair is ``pismc_joint``
against ``smc_joint`` (the traditional SMC on the joint's third-order model,
:mod:`pam_gym.controllers.joint_smc`); the last column divides by ``smc_joint``'s figure
when it was timed.

Options: ``--controller NAME ...`` (default ``pismc_joint pid_joint smc_joint``; any controller
that takes PAM-Joint-v0's spaces), ``--seed`` (0), ``--timing-steps`` (3000),
``--repeats`` (5), ``--no-timing``. Bad values exit 2 with the reason.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from pam_gym import controllers
from pam_gym.eval.experiments import EXPERIMENTS, Experiment
from pam_gym.eval.metrics import max_error_mm, ss_error_mm
from pam_gym.registration import JOINT_ENV_ID

__all__ = ["JointScore", "main", "run_joint", "score_joint", "time_act"]

DEFAULT_CONTROLLERS = ("pismc_joint", "pid_joint", "smc_joint")
#: the linear rig's controllers timed beside the joint's (the reference is ``smc``)
RIG_REFERENCE = ("pismc", "pid", "smc")


@dataclass(frozen=True)
class JointScore:
    """One controller on one experiment (NaN where Table 4 has no such figure).

    :param controller: name. :param experiment: id.
    :param max_error_deg: max |theta - theta_D| over the experiment's window, deg.
    :param max_error_mm: the same in cable at the pulley, r |theta - theta_D|, mm.
    :param ss_error_deg: max |theta - theta_D| over the steady-state windows, deg.
    :param ss_error_mm: the same in mm at the pulley.
    """

    controller: str
    experiment: str
    max_error_deg: float
    max_error_mm: float
    ss_error_deg: float
    ss_error_mm: float


def run_joint(name: str, experiment: Experiment, seed: int,
              **overrides: Any) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
    """One episode of controller ``name`` on the mapped experiment.

    :return: sample times s, angle error rad (true angle minus reference), the env's
        pulley radius m, and the observations the controller saw (steps, 11) float32.
    :raises ValueError: the controller does not take PAM-Joint-v0's spaces.
    :raises RuntimeError: the episode terminated before the reference's end.
    """
    env = gym.make(JOINT_ENV_ID, reference=experiment.reference_id)
    base = env.unwrapped
    ctrl = controllers.make(name, **overrides)
    obs, info = env.reset(seed=seed)
    ctrl.reset(dt_s=base.dt, observation_space=env.observation_space,
               action_space=env.action_space, u_max_v=float(base.joint.muscle.u_max))
    t, e, seen = [info["t"]], [info["theta"] - info["theta_ref"]], []
    while True:
        seen.append(obs)
        obs, _, terminated, truncated, info = env.step(ctrl.act(obs))
        t.append(info["t"])
        e.append(info["theta"] - info["theta_ref"])
        if terminated:
            raise RuntimeError(f"{name} on {experiment.id}: the joint left its range at "
                               f"t = {info['t']:.3f} s (the episode terminated)")
        if truncated:
            break
    env.close()
    return np.array(t), np.array(e), float(base.joint.r), np.array(seen)


def score_joint(name: str, experiment: Experiment, t_s: np.ndarray, error_rad: np.ndarray,
                r_m: float) -> JointScore:
    """Table 4's two figures of one run (module docstring)."""
    deg = np.degrees(error_rad)  # metrics speak mm of their input in m: deg via 1e-3
    windows = experiment.ss_windows_s
    start = experiment.max_error_from_s
    return JointScore(
        name, experiment.id,
        max_error_mm(t_s, deg * 1e-3, start), max_error_mm(t_s, error_rad * r_m, start),
        ss_error_mm(t_s, deg * 1e-3, windows), ss_error_mm(t_s, error_rad * r_m, windows))


def time_act(runs: dict[str, tuple[Any, np.ndarray, tuple[gym.spaces.Box, gym.spaces.Box]]],
             repeats: int, u_max_v: float = 2.5) -> dict[str, float]:
    """Seconds per ``act`` call of one rig, per label of ``runs`` (label -> (controller,
    observations, (observation space, action space))): one warm-up replay each, then
    ``repeats`` rounds that replay every controller in turn (interleaved, so that a
    change of the machine's load falls on all of them), the best round of each.
    Each replay starts with a reset."""

    def replay(ctrl: Any, observations: np.ndarray,
               spaces: tuple[gym.spaces.Box, gym.spaces.Box]) -> float:
        ctrl.reset(dt_s=1e-3, observation_space=spaces[0], action_space=spaces[1],
                   u_max_v=u_max_v)
        act = ctrl.act
        t0 = time.perf_counter()
        for o in observations:
            act(o)
        return (time.perf_counter() - t0) / len(observations)

    best = {label: math.inf for label in runs}
    for run in runs.values():
        replay(*run)
    for _ in range(repeats):
        for label, run in runs.items():
            best[label] = min(best[label], replay(*run))
    return best


def _fmt(v: float, digits: int = 3) -> str:
    return f"{'-':>9s}" if math.isnan(v) else f"{v:9.{digits}f}"


def main(argv: Sequence[str] | None = None) -> int:
    """The command line (module docstring)."""
    from pam_gym.controllers.speed import observations as rig_observations

    parser = argparse.ArgumentParser(prog="python -m pam_gym.eval.joint_score",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--controller", nargs="+", metavar="NAME",
                        default=list(DEFAULT_CONTROLLERS))
    parser.add_argument("--seed", type=int, default=0, help="env.reset seed (0)")
    parser.add_argument("--timing-steps", type=int, default=3000,
                        help="act calls per timing replay (3000)")
    parser.add_argument("--repeats", type=int, default=5, help="timing: best of (5)")
    parser.add_argument("--no-timing", action="store_true", help="skip the compute times")
    args = parser.parse_args(argv)
    if not 0 <= args.seed < 2**63:
        parser.error(f"--seed {args.seed} must be in [0, 2**63)")
    for flag in ("timing_steps", "repeats"):
        if getattr(args, flag) < 1:
            parser.error(f"--{flag.replace('_', '-')} {getattr(args, flag)} must be >= 1")
    known = controllers.available()
    unknown = sorted(set(args.controller) - set(known))
    if unknown:
        parser.error(f"unknown controller(s) {', '.join(unknown)}; valid names: "
                     + ", ".join(known))

    print(f"{JOINT_ENV_ID}, lab fidelity, seed {args.seed}: max error (Table 4's window) "
          "and steady-state error of the true angle, deg and mm of cable at the pulley")
    header = (f"{'controller':14s} {'experiment':12s} {'max deg':>9s} {'max mm':>9s} "
              f"{'S.S. deg':>9s} {'S.S. mm':>9s}")
    print(header)
    print("-" * len(header))
    seen: dict[str, np.ndarray] = {}
    for name in args.controller:
        for exp in EXPERIMENTS.values():
            try:
                t, e, r, obs = run_joint(name, exp, args.seed)
            except ValueError as err:
                parser.error(f"controller {name!r} cannot act on {JOINT_ENV_ID}: {err}")
            if exp.id == "sine_0.5hz":
                seen[name] = obs
            s = score_joint(name, exp, t, e, r)
            print(f"{name:14s} {exp.id:12s} {_fmt(s.max_error_deg)} {_fmt(s.max_error_mm)} "
                  f"{_fmt(s.ss_error_deg, 4)} {_fmt(s.ss_error_mm, 4)}", flush=True)
    if args.no_timing:
        return 0

    n = args.timing_steps
    env = gym.make(JOINT_ENV_ID)
    joint_spaces = (env.observation_space, env.action_space)
    env.close()
    rig_obs = rig_observations(n, 1)[:, 0]
    rig_spaces = (gym.spaces.Box(-np.inf, np.inf, rig_obs.shape[1:], np.float32),
                  gym.spaces.Box(-1.0, 1.0, (1,), np.float32))
    runs: dict[str, tuple[Any, np.ndarray, tuple[gym.spaces.Box, gym.spaces.Box]]] = {
        f"{name} (rig)": (controllers.make(name), rig_obs, rig_spaces)
        for name in RIG_REFERENCE}
    for name in args.controller:
        runs[name] = (controllers.make(name), seen[name][:n], joint_spaces)
    times = time_act(runs, args.repeats)
    ref = times["smc (rig)"]
    joint_ref = times.get("smc_joint", math.nan)
    print(f"\ncompute time per step, act on one rig, best of {args.repeats} x {n} calls "
          "(plant excluded)")
    print(f"{'controller':18s} {'us/step':>9s} {'/ smc (rig)':>12s} {'/ smc_joint':>12s}")
    for label, sec in times.items():
        print(f"{label:18s} {sec * 1e6:9.2f} {sec / ref:12.3f} {_fmt(sec / joint_ref):>12s}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
