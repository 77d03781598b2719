"""What a control step costs on the joint: ``python -m pam_gym.controllers.joint_speed``.

The paper claims that PISMC is "computationally less expensive than traditional SMC".
This times ``act`` on one rig, plant excluded, for the joint's controllers (default
``pismc_joint smc_joint pid_joint``, and ``ppo_joint sac_joint`` when the ``rl`` extra is
installed and they are shipped) and, in the same process, for the linear rig's ``pismc``,
``smc`` and ``pid``. Each joint controller replays the first ``--steps`` observations it
saw on the mapped ``sine_0.5hz`` (``gym.make("PAM-Joint-v0", reference="sine_0.5hz")``,
lab fidelity, ``env.reset(seed=0)``); each rig controller replays the synthetic 1 kHz
observations of :mod:`pam_gym.controllers.speed`. The observations are recorded before
the clock starts, and every replay starts with a reset.

After one warm-up replay each (which also compiles), ``--repeats`` rounds replay every
controller in turn (interleaved, so that a change of the machine's load falls on all of
them), and each keeps its best round. The table gives µs per call and two ratios: to the
rig's ``smc`` and to ``smc_joint`` (the claim's pair on each plant). The policy
controllers act every 10th call at 1 kHz (they were trained at 100 Hz), so their
per-call figure averages nine held actions and one decision.

Options: ``--controllers NAME ...`` (joint controllers), ``--steps`` (3000), ``--repeats``
(5). Bad values exit 2 with the reason.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np

from pam_gym import controllers
from pam_gym.controllers.speed import DT_S
from pam_gym.controllers.speed import observations as rig_observations
from pam_gym.registration import JOINT_ENV_ID

__all__ = ["joint_observations", "main", "time_act"]

#: the joint's classical controllers, timed by default
JOINT_CLASSICAL = ("pismc_joint", "smc_joint", "pid_joint")
#: the joint's policy families, timed by default when installed and shipped
JOINT_POLICIES = ("ppo_joint", "sac_joint")
#: the linear rig's controllers timed beside the joint's
RIG_REFERENCE = ("pismc", "smc", "pid")

Spaces = tuple[gym.spaces.Box, gym.spaces.Box]


def joint_observations(name: str, steps: int, seed: int = 0) -> tuple[np.ndarray, Spaces]:
    """The first ``steps`` observations controller ``name`` sees on the mapped
    ``sine_0.5hz`` (lab fidelity, ``env.reset(seed=seed)``), float32 (steps, 11), and the
    env's spaces.

    :raises ValueError: ``steps`` is not in [1, 20000] (the episode's 1 kHz samples), or the
        controller does not take PAM-Joint-v0's spaces.
    """
    env = gym.make(JOINT_ENV_ID, reference="sine_0.5hz")
    base = env.unwrapped
    spaces = (env.observation_space, env.action_space)
    try:
        obs, _ = env.reset(seed=seed)
        limit = int(round(base.reference.duration_s / base.dt))
        if not 1 <= steps <= limit:
            raise ValueError(f"steps = {steps} must be in [1, {limit}] (the samples of one "
                             "sine_0.5hz episode at 1 kHz)")
        ctrl = controllers.make(name)
        ctrl.reset(dt_s=base.dt, observation_space=spaces[0], action_space=spaces[1],
                   u_max_v=float(base.joint.muscle.u_max))
        seen = []
        for _ in range(steps):
            seen.append(obs)
            obs, _, terminated, truncated, _ = env.step(ctrl.act(obs))
            if terminated or truncated:
                break
    finally:
        env.close()
    return np.array(seen[:steps]), spaces


def time_act(runs: dict[str, tuple[Any, np.ndarray, Spaces]], repeats: int,
             u_max_v: float = 2.5) -> dict[str, float]:
    """Seconds per ``act`` call of one rig, per label of ``runs`` (label -> (controller,
    observations, (observation space, action space))): one warm-up replay each, then
    ``repeats`` rounds replaying every controller in turn, the best round of each (module
    docstring)."""
    if repeats < 1:
        raise ValueError(f"repeats = {repeats} must be >= 1")

    def replay(ctrl: Any, observations: np.ndarray, spaces: Spaces) -> float:
        ctrl.reset(dt_s=DT_S, observation_space=spaces[0], action_space=spaces[1],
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


def _default_names() -> list[str]:
    from pam_gym.baselines.files import shipped_seeds
    from pam_gym.extras import is_installed

    names = list(JOINT_CLASSICAL)
    if is_installed("rl"):
        names += [f for f in JOINT_POLICIES if shipped_seeds(f)]
    return names


def main(argv: Sequence[str] | None = None) -> int:
    """The command line (module docstring); prints one row per controller."""
    parser = argparse.ArgumentParser(prog="python -m pam_gym.controllers.joint_speed",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--controllers", nargs="+", metavar="NAME",
                        help="joint controllers (default: " + " ".join(JOINT_CLASSICAL)
                        + ", and the shipped " + " ".join(JOINT_POLICIES) + ")")
    parser.add_argument("--steps", type=int, default=3000, help="calls per replay (3000)")
    parser.add_argument("--repeats", type=int, default=5, help="best of (5)")
    args = parser.parse_args(argv)
    for flag in ("steps", "repeats"):
        if getattr(args, flag) < 1:
            parser.error(f"--{flag} {getattr(args, flag)} must be >= 1")
    names = args.controllers or _default_names()
    unknown = sorted(set(names) - set(controllers.available()))
    if unknown:
        parser.error(f"unknown controller(s) {', '.join(unknown)}; valid names: "
                     + ", ".join(controllers.available()))

    rig_obs = rig_observations(args.steps, 1)[:, 0]
    rig_spaces = (gym.spaces.Box(-np.inf, np.inf, rig_obs.shape[1:], np.float32),
                  gym.spaces.Box(-1.0, 1.0, (1,), np.float32))
    runs: dict[str, tuple[Any, np.ndarray, Spaces]] = {
        f"{name} (rig)": (controllers.make(name), rig_obs, rig_spaces)
        for name in RIG_REFERENCE}
    for name in names:
        try:
            obs, spaces = joint_observations(name, args.steps)
        except ValueError as err:
            parser.error(f"controller {name!r} on {JOINT_ENV_ID}: {err}")
        runs[name] = (controllers.make(name), obs, spaces)
    times = time_act(runs, args.repeats)
    ref, joint_ref = times["smc (rig)"], times.get("smc_joint", math.nan)
    print(f"compute time per step, act on one rig, best of {args.repeats} x {args.steps} "
          "calls (plant excluded)")
    print(f"{'controller':18s} {'us/step':>9s} {'/ smc (rig)':>12s} {'/ smc_joint':>12s}")
    for label, sec in times.items():
        to_joint = "-" if math.isnan(joint_ref) else f"{sec / joint_ref:.3f}"
        print(f"{label:18s} {sec * 1e6:9.2f} {sec / ref:12.3f} {to_joint:>12s}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
