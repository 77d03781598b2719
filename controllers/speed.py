"""What a control step costs: ``python -m pam_gym.controllers.speed``.

For each controller, the time per call of ``act`` on one rig and of ``act_batch`` on a
batch of rigs (default 1024), on synthetic observations: the paper's 1 Hz sine around
mid-stroke at 1 kHz, the position read with 5 um of noise and the pressure at the
equilibrium of that position with 300 Pa of noise, a different noise stream per rig.
The observations are made before the clock starts, so the figures are the controller's
alone (no plant); each is the best of ``--repeats`` runs after one warm-up run, which
also compiles the kernels. The policy controllers (ppo, sac, td3; the ``rl`` extra) act
every 10th call at 1 kHz, so their per-call figure averages nine held actions and one
decision; for them the table also gives how far torch's ``model.predict`` on the whole
batch lies from the same observations one at a time (the reason the controller runs its
own compiled actor, :mod:`pam_gym.baselines.actor`).

Options: ``--controllers NAME ...`` (default: every built-in one installed), ``--n``,
``--steps`` (calls timed for one rig; the batch gets a tenth of them, at least 100),
``--repeats``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence

import gymnasium as gym
import numpy as np

from pam_gym import controllers
from pam_gym.controllers.base import is_batched
from pam_gym.observation import OBS_BOUNDS, OBS_SIZE, fill_observation
from pam_gym.params import preset
from pam_gym.references import PAPER_AMPLITUDE_M, PAPER_OFFSET_M

__all__ = ["main", "observations", "time_controller"]

CLASSICAL = ("pismc", "pismc_unsquared", "smc", "pid")
POLICIES = ("ppo", "sac", "td3")
DT_S = 1e-3


def observations(steps: int, n: int, seed: int = 0) -> np.ndarray:
    """Synthetic observations of ``n`` rigs over ``steps`` samples (module docstring):
    float32, shape (steps, n, 9)."""
    from pam_gym.dynamics import equilibrium_pressure

    p = preset().as_array()
    rng = np.random.default_rng(seed)
    w = 2.0 * math.pi
    out = np.zeros((steps, n, OBS_SIZE), np.float32)
    p_atm = preset().Patm
    for k in range(steps):
        t = k * DT_S
        x_ref = PAPER_OFFSET_M + PAPER_AMPLITUDE_M * math.sin(w * t)
        v_ref = PAPER_AMPLITUDE_M * w * math.cos(w * t)
        a_ref = -PAPER_AMPLITUDE_M * w * w * math.sin(w * t)
        j_ref = -PAPER_AMPLITUDE_M * w**3 * math.cos(w * t)
        pg = equilibrium_pressure(x_ref, p) - p_atm
        x_noise = 5e-6 * rng.standard_normal(n)
        p_noise = 300.0 * rng.standard_normal(n)
        for i in range(n):
            fill_observation(out[k, i], x_ref + x_noise[i], pg + p_noise[i], x_ref, v_ref,
                             a_ref, j_ref, v_ref, 0.0)
    return out


def _spaces() -> tuple[gym.spaces.Box, gym.spaces.Box]:
    return (gym.spaces.Box(-OBS_BOUNDS, OBS_BOUNDS, dtype=np.float32),
            gym.spaces.Box(-1.0, 1.0, (1,), dtype=np.float32))


def _best(run, repeats: int) -> float:
    run()  # warm-up (and compilation)
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - t0)
    return best


def time_controller(name: str, n: int = 1024, steps: int = 3000,
                    repeats: int = 3) -> dict[str, float]:
    """Seconds per call of ``act`` (one rig) and of ``act_batch`` (``n`` rigs).

    :return: ``act_s`` and, for a batched controller, ``act_batch_s`` (per call) and
        ``per_rig_step_s`` (``act_batch_s / n``).
    """
    obs_space, act_space = _spaces()
    one = observations(steps, 1)[:, 0]
    ctrl = controllers.make(name)

    def alone() -> None:
        ctrl.reset(dt_s=DT_S, observation_space=obs_space, action_space=act_space)
        for o in one:
            ctrl.act(o)

    result = {"act_s": _best(alone, repeats) / steps}
    if is_batched(ctrl):
        batch_steps = max(100, steps // 10)
        many = observations(batch_steps, n, seed=1)

        def together() -> None:
            ctrl.reset_batch(n, dt_s=DT_S, observation_space=obs_space,
                             action_space=act_space)
            for o in many:
                ctrl.act_batch(o)

        per_call = _best(together, repeats) / batch_steps
        result.update(act_batch_s=per_call, per_rig_step_s=per_call / n)
    return result


def main(argv: Sequence[str] | None = None) -> int:
    """The command line (module docstring); prints one table row per controller."""
    from pam_gym.extras import is_installed

    parser = argparse.ArgumentParser(prog="python -m pam_gym.controllers.speed",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--controllers", nargs="+", metavar="NAME")
    parser.add_argument("--n", type=int, default=1024, help="rigs in the batch (1024)")
    parser.add_argument("--steps", type=int, default=3000, help="calls for one rig (3000)")
    parser.add_argument("--repeats", type=int, default=3, help="best of (3)")
    args = parser.parse_args(argv)
    for flag in ("n", "steps", "repeats"):
        if getattr(args, flag) < 1:
            parser.error(f"--{flag} {getattr(args, flag)} must be >= 1")
    names = args.controllers or list(CLASSICAL) + (list(POLICIES) if is_installed("rl")
                                                   else [])
    unknown = sorted(set(names) - set(controllers.available()))
    if unknown:
        parser.error(f"unknown controller(s) {', '.join(unknown)}; valid names: "
                     + ", ".join(controllers.available()))
    print(f"per call, us; batch of n = {args.n} rigs; 1 kHz synthetic observations")
    header = (f"{'controller':16s} {'act (n=1)':>10s} {'act_batch':>12s} "
              f"{'per rig-step':>13s}  predict batch vs alone")
    print(header)
    print("-" * len(header))
    for name in names:
        r = time_controller(name, args.n, args.steps, args.repeats)
        batch = (f"{r['act_batch_s'] * 1e6:12.1f} {r['per_rig_step_s'] * 1e6:13.3f}"
                 if "act_batch_s" in r else f"{'-':>12s} {'-':>13s}")
        note = ""
        if name in POLICIES:
            from pam_gym.baselines.actor import batch_dependence

            note = f"  max |diff| {batch_dependence(controllers.make(name).model, args.n):.2g}"
        print(f"{name:16s} {r['act_s'] * 1e6:10.2f} {batch}{note}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
