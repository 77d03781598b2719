"""PPO's training throughput on the native vector env against SB3's DummyVecEnv.

::

    python -m pam_gym.baselines.throughput                # 64 native envs vs 8 DummyVecEnv
    python -m pam_gym.baselines.throughput --rounds 2 --rollouts 2   # quicker

Both sides are PPO with the shipped hyperparameters (``baselines/hyperparams/ppo.yml``:
VecNormalize, gSDE, [64, 64] tanh nets, batch 256, 10 epochs) and the same rollout of
``n_steps * n_envs`` = 4096 env steps, so every rollout is followed by the same 160
gradient steps; only the envs differ:

- ``dummy``: ``pam-train --vec-env dummy``'s envs, SB3's ``DummyVecEnv`` of 8 scalar
  envs (each in a ``Monitor``), ``n_steps`` 512 (the shipped config);
- ``native``: ``pam-train``'s envs, :class:`~pam_gym.baselines.vec_env.NativeVecEnv` of
  64 envs in a ``VecMonitor``, ``n_steps`` 64.

The two sides run in one process, interleaved (``--rounds`` rounds of ``--rollouts``
rollouts each, after one untimed warm-up rollout each), torch on one thread as
pam-train runs it, so a change in the machine's load falls on both. Printed: env
steps per second of ``learn`` (the figure the target compares), and where the time goes
per 1000 env steps: the rollout (collecting), split into the VecEnv stack's ``step``
(env, monitor, normalisation) and the rest (the policy's forward pass, the buffer, SB3's
loop), and the training phase (gradient steps). The last line is the ratio.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Callable, Sequence
from typing import Any

from pam_gym.cli_args import ArgumentParser, int_at_least

__all__ = ["Side", "main", "measure"]

PROG = "python -m pam_gym.baselines.throughput"
#: PPO's rollout, env steps, on both sides (the shipped config's 512 x 8).
ROLLOUT = 4096


@dataclasses.dataclass
class Side:
    """One side of the comparison and what was timed on it (seconds, env steps).

    :param name: ``dummy`` or ``native``. :param n_envs: training envs.
    :param n_steps: PPO's ``n_steps`` (``n_steps * n_envs`` = :data:`ROLLOUT`).
    """

    name: str
    n_envs: int
    n_steps: int
    model: Any = None
    steps: int = 0
    learn_s: float = 0.0
    collect_s: float = 0.0
    env_step_s: float = 0.0
    train_s: float = 0.0

    @property
    def steps_per_s(self) -> float:
        """Env steps per second of ``learn`` (rollouts and training together)."""
        return self.steps / self.learn_s


def _timed(obj: Any, name: str, add: Callable[[float], None]) -> None:
    """Replace ``obj.name`` by a wrapper adding each call's wall time through ``add``."""
    inner = getattr(obj, name)

    def wrapper(*args: Any, **kwargs: Any) -> Any:
        start = time.perf_counter()
        try:
            return inner(*args, **kwargs)
        finally:
            add(time.perf_counter() - start)

    setattr(obj, name, wrapper)


def _build(side: Side) -> None:
    """The PPO model of ``side`` on its envs, its phases timed into ``side``."""
    from stable_baselines3 import PPO

    from pam_gym.baselines.config import algo_arguments, load_config
    from pam_gym.baselines.train import make_train_env

    cfg = dataclasses.replace(load_config("ppo"), n_envs=side.n_envs)
    env = make_train_env(cfg, seed=0, vec_env=side.name)
    kwargs = algo_arguments(cfg, 1)
    kwargs["n_steps"] = side.n_steps
    model = PPO(cfg.policy, env, seed=0, device="cpu", verbose=0, **kwargs)
    model.learn(ROLLOUT)  # warm-up: numba's and torch's first calls, untimed

    def add_collect(dt: float) -> None:
        side.collect_s += dt

    def add_env(dt: float) -> None:
        side.env_step_s += dt

    def add_train(dt: float) -> None:
        side.train_s += dt

    _timed(model, "collect_rollouts", add_collect)
    _timed(model, "train", add_train)
    _timed(env, "step", add_env)  # the stack PPO steps: VecNormalize(monitor(envs))
    side.model = model


def measure(rounds: int = 3, rollouts: int = 3, native_envs: int = 64,
            dummy_envs: int = 8) -> tuple[Side, Side]:
    """Time PPO's ``learn`` on both sides, interleaved (see the module docs).

    :param rounds: rounds; each runs ``rollouts`` rollouts of each side.
    :param native_envs, dummy_envs: envs of each side (each must divide :data:`ROLLOUT`).
    :return: ``(dummy, native)`` with their timings.
    :raises ValueError: an env count that does not divide the rollout.
    """
    from pam_gym.baselines.vec_env import pin_torch_threads

    for n in (native_envs, dummy_envs):
        if ROLLOUT % n:
            raise ValueError(f"{n} envs do not divide the rollout of {ROLLOUT} env steps; "
                             "pass a power of two from 1 to 4096")
    pin_torch_threads(1)
    sides = (Side("dummy", dummy_envs, ROLLOUT // dummy_envs),
             Side("native", native_envs, ROLLOUT // native_envs))
    for side in sides:
        _build(side)
    for _ in range(rounds):
        for side in sides:
            before = side.model.num_timesteps
            start = time.perf_counter()
            side.model.learn(rollouts * ROLLOUT, reset_num_timesteps=False)
            side.learn_s += time.perf_counter() - start
            side.steps += side.model.num_timesteps - before
    return sides


def _report(dummy: Side, native: Side) -> str:
    """The printed table (module docs)."""
    rows = [f"PPO, shipped hyperparameters, rollout {ROLLOUT} env steps, torch 1 thread",
            f"{'side':<8} {'envs':>5} {'n_steps':>7} {'env steps':>9} {'steps/s':>8} | per "
            f"1000 env steps, ms: {'rollout':>7} {'(step':>6} {'other)':>6} {'training':>8}"]
    for s in (dummy, native):
        k = 1e6 / s.steps  # seconds in total -> ms per 1000 env steps
        rows.append(f"{s.name:<8} {s.n_envs:>5} {s.n_steps:>7} {s.steps:>9} "
                    f"{s.steps_per_s:>8.0f} | {'':>23} {s.collect_s * k:>7.1f} "
                    f"{s.env_step_s * k:>6.1f} {(s.collect_s - s.env_step_s) * k:>6.1f} "
                    f"{s.train_s * k:>8.1f}")
    threads = native.model.get_env().unwrapped.vector_env.last_step_threads
    collect = (dummy.collect_s / dummy.steps) / (native.collect_s / native.steps)
    rows.append(f"native vector env threads on its last step: {threads}")
    rows.append(f"ratio native / dummy: {native.steps_per_s / dummy.steps_per_s:.2f}x env "
                f"steps/s (the rollout alone: {collect:.2f}x)")
    return "\n".join(rows)


def main(argv: Sequence[str] | None = None) -> int:
    """Run :func:`measure` and print the table; returns the exit status (2: bad flags)."""
    p = ArgumentParser(prog=PROG, description="PPO env steps/s: native vector env vs "
                       "DummyVecEnv, same hyperparameters and rollout size.")
    p.add_argument("--rounds", type=int_at_least(1, 100), default=3, metavar="R",
                   help="interleaved rounds (default 3)")
    p.add_argument("--rollouts", type=int_at_least(1, 100), default=3, metavar="K",
                   help=f"rollouts of {ROLLOUT} env steps per side and round (default 3)")
    p.add_argument("--native-envs", type=int_at_least(1, ROLLOUT), default=64, metavar="N",
                   help="envs of the native side (default 64)")
    p.add_argument("--dummy-envs", type=int_at_least(1, ROLLOUT), default=8, metavar="N",
                   help="envs of the DummyVecEnv side (default 8)")
    args = p.parse_args(argv)
    from pam_gym.cli_args import fail
    from pam_gym.extras import MissingExtraError, require_extra

    try:
        require_extra("rl", PROG)
        dummy, native = measure(args.rounds, args.rollouts, args.native_envs,
                                args.dummy_envs)
    except (ValueError, MissingExtraError) as err:
        fail(PROG, err)
    print(_report(dummy, native))
    return 0


if __name__ == "__main__":
    sys.exit(main())
