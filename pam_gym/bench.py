"""``pam-bench``: step speed of PAM-Track-v0 against CartPole-v1, measured in one process.

Both environments are timed in the same process, interleaved over several rounds, and the
median of each is kept, so the ratios hold on a shared, noisy machine where absolute
times do not. Printed:

- single env: microseconds per ``step`` of ``gym.make(id)`` with all default wrappers,
  and the ratio PAM / CartPole (target <= 1.0);
- native vector env: env-steps per second at ``--num-envs`` environments, and the ratio
  PAM / CartPole (target >= 0.5);
- the real-time factor of each PAM env (simulated seconds per wall-clock second).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections.abc import Sequence

import gymnasium as gym
import numpy as np

from pam_gym.registration import ENV_ID  # importing pam_gym registers it

__all__ = ["time_single", "time_vector", "main"]


def time_single(env_id: str, steps: int, seed: int = 0, **kwargs: object) -> float:
    """Wall seconds per ``step`` of ``gym.make(env_id, **kwargs)`` (a fixed mid action).

    :param env_id: registered id. :param steps: steps timed (after 100 warm-up steps).
    """
    env = gym.make(env_id, **kwargs)
    env.reset(seed=seed)
    action = _mid_action(env.action_space)
    step = env.step
    for _ in range(100):
        _, _, term, trunc, _ = step(action)
        if term or trunc:
            env.reset()
    start = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = step(action)
        if term or trunc:
            env.reset()
    elapsed = time.perf_counter() - start
    env.close()
    return elapsed / steps


def time_vector(env_id: str, num_envs: int, steps: int, seed: int = 0,
                **kwargs: object) -> float:
    """Env-steps per wall second of the native vector env (``vector_entry_point``).

    :param num_envs: batch size. :param steps: batched steps timed (after 10 warm-up).
    """
    venv = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point",
                        **kwargs)
    venv.reset(seed=seed)
    single = _mid_action(venv.single_action_space)
    actions = np.stack([single] * num_envs) if np.ndim(single) else np.full(num_envs, single)
    for _ in range(10):
        venv.step(actions)
    start = time.perf_counter()
    for _ in range(steps):
        venv.step(actions)
    elapsed = time.perf_counter() - start
    venv.close()
    return num_envs * steps / elapsed


def _mid_action(space: gym.Space) -> np.ndarray | int:
    if isinstance(space, gym.spaces.Discrete):
        return 1
    assert isinstance(space, gym.spaces.Box)
    return (0.1 * np.ones(space.shape)).astype(space.dtype)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print the figures (see the module docstring)."""
    parser = argparse.ArgumentParser(prog="pam-bench", description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=20000, help="single-env steps per round")
    parser.add_argument("--vec-steps", type=int, default=200, help="vector steps per round")
    parser.add_argument("--num-envs", type=int, default=4096, help="vector batch size")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved rounds (median)")
    args = parser.parse_args(argv)
    for name in ("steps", "vec_steps", "num_envs", "rounds"):
        if getattr(args, name) < 1:
            print(f"pam-bench: --{name.replace('_', '-')} must be >= 1", file=sys.stderr)
            return 2

    dt = gym.make(ENV_ID).unwrapped.dt  # control period of the default env, s

    pam, cart = [], []
    for _ in range(args.rounds):
        pam.append(time_single(ENV_ID, args.steps))
        cart.append(time_single("CartPole-v1", args.steps))
    pam_s, cart_s = statistics.median(pam), statistics.median(cart)
    print(f"single env step   {ENV_ID} {pam_s * 1e6:8.2f} us   CartPole-v1 "
          f"{cart_s * 1e6:8.2f} us   ratio {pam_s / cart_s:5.2f} (target <= 1.0)")
    print(f"  real-time factor {dt / pam_s:10.0f} x")

    pam_v, cart_v = [], []
    for _ in range(args.rounds):
        pam_v.append(time_vector(ENV_ID, args.num_envs, args.vec_steps))
        cart_v.append(time_vector("CartPole-v1", args.num_envs, args.vec_steps))
    pam_r, cart_r = statistics.median(pam_v), statistics.median(cart_v)
    print(f"vector env x{args.num_envs}  {ENV_ID} {pam_r / 1e6:8.2f} M env-steps/s   "
          f"CartPole-v1 {cart_r / 1e6:8.2f} M env-steps/s   ratio {pam_r / cart_r:5.2f} "
          "(target >= 0.5)")
    print(f"  real-time factor {pam_r * dt:10.0f} x (simulated s per wall s, all envs)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
