"""How ``smc_joint``'s default gains were chosen: ``python -m pam_gym.controllers.joint_smc_grid``.

A small grid over the law's lambda (1/s), K (rad/s^3) and phi (rad/s^2), every other gain
at its default, scored as the rig's PID and SMC were tuned (:mod:`pam_gym.controllers.pid`),
on the training family and never on the five evaluation experiments:

``J = mean over smooth references of max|e| + mean over step references of RMS e
(both in mm of cable at the env's pulley, r |theta - theta_D|, t >= 0.5 s) + mean
|u_k - u_(k-1)| over both valves (V)``

on PAM-Joint-v0 at lab fidelity with randomised plants (``randomize=True``: link mass,
pulley, damping, supply, discharge, temperature and noises drawn at every reset, so the
nominal model the law inverts is never exactly the plant), over
:func:`pam_gym.joint_references.random_joint_reference` seeds 100-115 (6 s each; the env
reset with the same seed, which draws the plant). An episode that leaves the joint's
range scores inf. The table is printed best first.

Options: ``--lam``, ``--k-switch``, ``--phi`` (the grid's values), ``--seeds FIRST LAST``
(100 115), ``--duration`` (6 s), ``--nominal`` (the default joint, no randomisation).
Bad values exit 2 with the reason.
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

import pam_gym  # noqa: F401  (registers PAM-Joint-v0)
from pam_gym.controllers.joint_smc import smc_joint
from pam_gym.joint import JointParams
from pam_gym.joint_references import random_joint_reference

__all__ = ["grid_score", "main"]

#: the grid of the committed defaults' choice (docs/joint.md)
DEFAULT_LAM = (20.0, 40.0, 80.0, 160.0)
DEFAULT_K = (0.0, 2e3, 1e4, 5e4)
DEFAULT_PHI = (10.0, 30.0, 100.0)
#: errors are scored from this time on, s (the rig's tuning rule)
SCORE_FROM_S = 0.5


def grid_score(overrides: dict[str, Any], seeds: Sequence[int], duration_s: float = 6.0,
               randomize: bool = True) -> tuple[float, float, float, float]:
    """The score J of ``smc_joint(**overrides)`` (module docstring).

    :param overrides: gains of ``smc_joint``. :param seeds: reference (and plant) seeds.
    :param duration_s: length of each random reference, s.
    :param randomize: randomised plants (True) or the default joint.
    :return: (J, mean smooth max |e| mm, mean step RMS e mm, mean |du| V); J = inf if an
        episode terminated.
    """
    joint = JointParams()
    smooth, steps, chatter = [], [], []
    for seed in seeds:
        ref = random_joint_reference(np.random.default_rng(seed), joint, duration_s)
        env = gym.make("PAM-Joint-v0", reference=ref, randomize=randomize)
        base = env.unwrapped
        ctrl = smc_joint(**overrides)
        obs, info = env.reset(seed=seed)
        ctrl.reset(dt_s=base.dt, observation_space=env.observation_space,
                   action_space=env.action_space, u_max_v=float(base.joint.muscle.u_max))
        r_m = float(base.joint.r)
        t, e, u = [], [], []
        while True:
            obs, _, terminated, truncated, info = env.step(ctrl.act(obs))
            if terminated:
                env.close()
                return math.inf, math.inf, math.inf, math.inf
            t.append(info["t"])
            e.append((info["theta"] - info["theta_ref"]) * r_m * 1e3)
            u.append((info["voltage1"], info["voltage2"]))
            if truncated:
                break
        env.close()
        t_a, e_a, u_a = np.array(t), np.array(e), np.array(u)
        window = e_a[t_a >= SCORE_FROM_S - 1e-9]
        if ref.name == "random_steps":
            steps.append(float(np.sqrt(np.mean(window**2))))
        else:
            smooth.append(float(np.abs(window).max()))
        chatter.append(float(np.abs(np.diff(u_a, axis=0)).mean()))
    s = float(np.mean(smooth)) if smooth else 0.0
    st = float(np.mean(steps)) if steps else 0.0
    c = float(np.mean(chatter))
    return s + st + c, s, st, c


def _positive_list(text: str) -> float:
    v = float(text)
    if not math.isfinite(v) or v < 0.0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a finite number >= 0")
    return v


def main(argv: Sequence[str] | None = None) -> int:
    """The command line (module docstring)."""
    parser = argparse.ArgumentParser(prog="python -m pam_gym.controllers.joint_smc_grid",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--lam", nargs="+", type=_positive_list, default=list(DEFAULT_LAM),
                        help="lambda values, 1/s")
    parser.add_argument("--k-switch", nargs="+", type=_positive_list,
                        default=list(DEFAULT_K), help="K values, rad/s^3")
    parser.add_argument("--phi", nargs="+", type=_positive_list, default=list(DEFAULT_PHI),
                        help="phi values, rad/s^2")
    parser.add_argument("--seeds", nargs=2, type=int, default=[100, 115],
                        metavar=("FIRST", "LAST"), help="reference seeds (100 115)")
    parser.add_argument("--duration", type=float, default=6.0, help="reference length, s")
    parser.add_argument("--nominal", action="store_true",
                        help="the default joint at every reset (no randomisation)")
    args = parser.parse_args(argv)
    first, last = args.seeds
    if not 0 <= first <= last:
        parser.error(f"--seeds {first} {last} must satisfy 0 <= FIRST <= LAST")
    if not (math.isfinite(args.duration) and 1.0 <= args.duration <= 60.0):
        parser.error(f"--duration {args.duration} must lie in [1, 60] s")
    for flag in ("lam", "phi"):
        if any(v == 0.0 for v in getattr(args, flag)):
            parser.error(f"--{flag} values must be > 0 (got {getattr(args, flag)})")
    seeds = range(first, last + 1)
    rows = []
    t0 = time.perf_counter()
    for lam, k, phi in itertools.product(args.lam, args.k_switch, args.phi):
        score = grid_score({"lam": lam, "k_switch": k, "phi": phi}, seeds, args.duration,
                           not args.nominal)
        rows.append((score, lam, k, phi))
        print(f"lam {lam:g} K {k:g} phi {phi:g}: J {score[0]:.4f}", flush=True)
    plant = "the default joint" if args.nominal else "randomised plants"
    print(f"\nsmc_joint grid on random joint references, seeds {first}-{last} "
          f"({args.duration:g} s), lab fidelity, {plant}; {time.perf_counter() - t0:.0f} s")
    print(f"{'lam 1/s':>8s} {'K rad/s^3':>10s} {'phi rad/s^2':>11s} {'J':>8s} "
          f"{'smooth mm':>10s} {'steps mm':>9s} {'|du| V':>8s}")
    for (j, s, st, c), lam, k, phi in sorted(rows, key=lambda r: r[0][0]):
        print(f"{lam:8g} {k:10g} {phi:11g} {j:8.4f} {s:10.4f} {st:9.4f} {c:8.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
