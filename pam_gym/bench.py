"""``pam-bench``: the speed targets of pam-gym's envs, each a ratio measured in one process.

Each figure is the median of several interleaved rounds, and each target is a ratio of
two things timed in the same process at the same time, so the ratios hold on a shared,
noisy machine where absolute times do not. Printed, each with its target:

- single env: microseconds per ``step`` of ``gym.make(id)`` with all default wrappers,
  PAM / CartPole-v1 (target <= 1.0), and the real-time factor;
- native vector env at ``--num-envs`` envs against CartPole-v1's vector env (target
  >= 0.5, on an idle machine: the line says how many cores other processes used
  meanwhile, from ``/proc/stat``);
- the joint: ``PAM-Joint-v0``'s native vector env
  (:class:`pam_gym.joint_vector_env.PAMJointVectorEnv`, two muscles and their valves per
  env) at ``--num-envs`` envs against PAM-Track-v0's at the same size, both with their
  thread count chosen per step (no target: the figure shows what the second muscle
  costs);
- under load: with one busy-loop process started by pam-bench (and stopped after), the
  vector env at 64 and at ``--num-envs`` envs with its thread count chosen per step
  (:mod:`pam_gym.threads`) against the same env on one thread (target >= 0.9), and the
  joint's vector env at ``--num-envs`` envs the same way (the same thread policy, the
  same target);
- study throughput: the env-steps per second of a Monte Carlo study's cases
  (``pismc``, ``smc``, ``pid`` on ``--study-experiment``, ``--study-samples`` sampled
  plants and the nominal one, all of a controller in one batch,
  :func:`pam_gym.eval.cases.run_cases`) against the raw vector env stepping the same
  rigs at the same batch size (target >= 0.25);
- evaluation speed-up: ``pam-eval --controller pismc smc pid --seeds 3`` on
  ``--eval-experiments`` through the batched suite (:func:`pam_gym.eval.run_suite`)
  against the same episodes one after the other through
  :func:`pam_gym.eval.runner.run_episode` (``run_suite(batched=False)``; target >= 10),
  both after compilation; and the batched suite with its compiled lanes on one thread.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import statistics
import subprocess
import sys
import time
from collections.abc import Callable, Iterator, Sequence

import gymnasium as gym
import numpy as np

from pam_gym.registration import ENV_ID, JOINT_ENV_ID  # importing pam_gym registers them
from pam_gym.threads import IdleCores

__all__ = [
    "time_single",
    "time_vector",
    "VectorTimer",
    "busy_process",
    "vector_under_load",
    "joint_against_track",
    "study_throughput",
    "eval_speedup",
    "main",
]

#: The controllers of the study and evaluation targets (the issue's 3015-case study).
TARGET_CONTROLLERS = ("pismc", "smc", "pid")
#: Batch size of the second under-load figure (the first is ``--num-envs``).
SMALL_BATCH = 64
#: Shortest timing of a vector env, s: 1/100 s ticks of /proc/stat and the scheduler's
#: time slices (a few ms) must average out.
MIN_TIMING_S = 0.1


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


class VectorTimer:
    """A native vector env (``vector_entry_point``) kept for repeated timings.

    :param env_id: registered id. :param num_envs: batch size. :param kwargs: passed to
        ``gym.make_vec`` (e.g. ``num_threads=1`` for PAM-Track-v0).
    """

    def __init__(self, env_id: str, num_envs: int, seed: int = 0, **kwargs: object) -> None:
        self.env = gym.make_vec(env_id, num_envs=num_envs,
                                vectorization_mode="vector_entry_point", **kwargs)
        self.env.reset(seed=seed)
        self.num_envs = num_envs
        single = _mid_action(self.env.single_action_space)
        self.actions = (np.stack([single] * num_envs) if np.ndim(single)
                        else np.full(num_envs, single))
        self.rate(3)  # compiled, and the thread pool started

    def rate(self, steps: int, min_s: float = 0.0) -> float:
        """Env-steps per wall second over at least ``steps`` batched steps and ``min_s``
        seconds (whole bursts of ``steps``)."""
        step, actions = self.env.step, self.actions
        done = 0
        start = time.perf_counter()
        while True:
            for _ in range(steps):
                step(actions)
            done += steps
            elapsed = time.perf_counter() - start
            if elapsed >= min_s:
                return self.num_envs * done / elapsed

    def close(self) -> None:
        """Close the env."""
        self.env.close()


def time_vector(env_id: str, num_envs: int, steps: int, seed: int = 0,
                **kwargs: object) -> float:
    """Env-steps per wall second of the native vector env (``vector_entry_point``).

    :param num_envs: batch size. :param steps: batched steps timed (after 10 warm-up).
    """
    timer = VectorTimer(env_id, num_envs, seed, **kwargs)
    timer.rate(10)
    rate = timer.rate(steps)
    timer.close()
    return rate


def _race(first: VectorTimer, second: VectorTimer, steps: int, rounds: int
          ) -> tuple[float, float, float | None, int]:
    """Time two vector envs in alternation (median of ``rounds``, each timing ``steps``
    batched steps and at least :data:`MIN_TIMING_S`), then close both. Returns (first's
    rate, second's rate, cores' worth other processes used meanwhile, threads of the
    first's last step)."""
    with _others_meanwhile() as others:
        rates = _interleaved({"first": lambda: first.rate(steps, MIN_TIMING_S),
                              "second": lambda: second.rate(steps, MIN_TIMING_S)}, rounds)
    threads = first.env.unwrapped.last_step_threads
    first.close()
    second.close()
    return rates["first"], rates["second"], others[0], threads


def _mid_action(space: gym.Space) -> np.ndarray | int:
    if isinstance(space, gym.spaces.Discrete):
        return 1
    assert isinstance(space, gym.spaces.Box)
    return (0.1 * np.ones(space.shape)).astype(space.dtype)


def _interleaved(timers: dict[str, Callable[[], float]], rounds: int) -> dict[str, float]:
    """Median of each timing over ``rounds`` rounds, the timings alternating in each."""
    values: dict[str, list[float]] = {name: [] for name in timers}
    for _ in range(rounds):
        for name, timing in timers.items():
            values[name].append(timing())
    return {name: statistics.median(v) for name, v in values.items()}


@contextlib.contextmanager
def _others_meanwhile() -> Iterator[list[float | None]]:
    """Yields a list that holds, after the block, the cores' worth of CPU other processes
    used during it (None where ``/proc/stat`` cannot be read)."""
    idle = IdleCores()
    result: list[float | None] = [None]
    before = idle.sample()
    try:
        yield result
    finally:
        after = idle.sample()
        if before is not None and after is not None:
            result[0] = IdleCores.between(before, after)


def _cores(others: float | None) -> str:
    return "unknown" if others is None else f"{others:.2f} cores"


# Says it is running (a line on stdout), then keeps one core busy until killed.
_BUSY_LOOP = "import sys\nprint(flush=True)\nsys.stdout.close()\nwhile True:\n    pass\n"


@contextlib.contextmanager
def busy_process() -> Iterator[subprocess.Popen]:
    """Run one busy-loop Python process (one core's worth of load) during the block.

    It is running before the block starts and is killed when the block ends, also on
    an error or Ctrl-C.
    """
    proc = subprocess.Popen([sys.executable, "-c", _BUSY_LOOP], stdout=subprocess.PIPE,
                            stdin=subprocess.DEVNULL)
    try:
        assert proc.stdout is not None
        proc.stdout.readline()  # the loop is about to start
        yield proc
    finally:
        proc.kill()
        proc.wait()


def vector_under_load(num_envs: int, steps: int, rounds: int, settle_s: float = 0.6,
                      env_id: str = ENV_ID) -> tuple[float, float, float | None, int]:
    """With one busy process running: the vector env's env-steps/s with its thread count
    chosen per step, and on one thread, at ``num_envs`` envs.

    The busy process runs from before the warm-up (``settle_s`` of steps, long enough
    for the thread choice to measure it) to the end. Returns (automatic rate, one-thread
    rate, cores' worth other processes used meanwhile, threads of the last step).

    :param env_id: ``PAM-Track-v0`` (default) or ``PAM-Joint-v0``: an env whose native
        vector env takes ``num_threads``.
    """
    with busy_process():
        auto = VectorTimer(env_id, num_envs)
        single = VectorTimer(env_id, num_envs, num_threads=1)
        end = time.perf_counter() + settle_s
        while time.perf_counter() < end:
            auto.rate(1)
            single.rate(1)
        return _race(auto, single, steps, rounds)


def joint_against_track(num_envs: int, steps: int, rounds: int
                        ) -> tuple[float, float, float | None, int]:
    """Env-steps per second of PAM-Joint-v0's native vector env and of PAM-Track-v0's, at
    ``num_envs`` envs each, both with their thread count chosen per step, timed in
    alternation (median of ``rounds``; each timing at least :data:`MIN_TIMING_S`).

    Each steps a constant action of 0.1 (the joint: on both valves) on random references;
    episodes that end autoreset, as in training. Returns (joint rate, rig rate, cores'
    worth other processes used meanwhile, threads of the joint's last step).
    """
    return _race(VectorTimer(JOINT_ENV_ID, num_envs), VectorTimer(ENV_ID, num_envs), steps,
                 rounds)


def study_throughput(samples: int, experiment: str, rounds: int
                     ) -> tuple[float, float, int, float | None]:
    """Env-steps per second of a Monte Carlo study's cases and of the raw vector env.

    The study: :data:`TARGET_CONTROLLERS` on ``experiment``, the nominal plant and
    ``samples`` sampled ones (:func:`pam_gym.eval.studies.monte_carlo`, seed 0); all
    the cases of a controller run as one batch (:func:`pam_gym.eval.cases.run_cases`),
    env-steps counted from each case's simulated time. The raw env: the same rigs
    (plants and lab settings) in one native vector env of the same batch size, stepped
    with a constant action for as many steps as the experiment. Both are timed once to
    compile, then ``rounds`` times alternately (median). Returns (study rate, raw rate,
    batch size, cores' worth other processes used meanwhile).
    """
    from pam_gym.eval.cases import run_cases
    from pam_gym.eval.experiments import get_experiment
    from pam_gym.eval.studies import monte_carlo
    from pam_gym.vector_env import PAMTrackVectorEnv

    exp = get_experiment(experiment)
    study = monte_carlo(list(TARGET_CONTROLLERS), samples, experiments=[exp.id])
    cases = list(study.cases())
    batch = len(study.points)
    rigs = [c for c in cases if c.controller == TARGET_CONTROLLERS[0]]
    hz = study.control_hz
    n_steps = round(exp.duration_s * hz)

    def study_rate() -> float:
        start = time.perf_counter()
        rows = run_cases(cases, batch_size=batch)
        wall = time.perf_counter() - start
        sim_s = sum(r["sim_time_s"] for r in rows if math.isfinite(r["sim_time_s"]))
        return sim_s * hz / wall

    raw = PAMTrackVectorEnv(num_envs=batch, reference=exp.reference_id,
                            params=[c.params for c in rigs], fidelity=[c.lab for c in rigs],
                            control_hz=hz)
    actions = np.full((batch, 1), 0.1, np.float32)

    def raw_rate() -> float:
        raw.reset(seed=[c.noise_seed for c in rigs])
        start = time.perf_counter()
        for _ in range(n_steps):
            raw.step(actions)
        return batch * n_steps / (time.perf_counter() - start)

    study_rate()  # compile and warm up both
    raw_rate()
    with _others_meanwhile() as others:
        rates = _interleaved({"study": study_rate, "raw": raw_rate}, rounds)
    raw.close()
    return rates["study"], rates["raw"], batch, others[0]


def eval_speedup(experiments: Sequence[str], seeds: int, rounds: int
                 ) -> tuple[float, float, float | None, float, int]:
    """Wall seconds of ``pam-eval --controller pismc smc pid --seeds N`` on
    ``experiments``: through the batched suite, and one episode after the other.

    Both are :func:`pam_gym.eval.run_suite` (what pam-eval runs): batched, and with
    ``batched=False``, every run alone through :func:`pam_gym.eval.runner.run_episode`,
    the path before batching. The batched suite is also timed with numba's thread count
    set to 1, which keeps its compiled lanes on one thread
    (:func:`pam_gym.eval.batched.lane_threads`). All once to compile, then ``rounds``
    times alternately (median). Returns (batched s, one-by-one s, cores' worth other
    processes used meanwhile, batched on one lane thread s, lane threads of the batched
    suite).
    """
    import numba

    from pam_gym.eval.batched import lane_threads
    from pam_gym.eval.experiments import get_experiment
    from pam_gym.eval.suite import run_suite

    exps = [get_experiment(e).id for e in experiments]

    def suite(batched: bool, exps: Sequence[str] = exps, seeds: int = seeds) -> float:
        start = time.perf_counter()
        run_suite(list(TARGET_CONTROLLERS), list(exps), seeds=seeds, keep_traces=False,
                  progress=False, batched=batched)
        return time.perf_counter() - start

    def one_lane_thread() -> float:
        before = numba.get_num_threads()
        numba.set_num_threads(1)
        try:
            return suite(True)
        finally:
            numba.set_num_threads(before)

    shortest = [min(exps, key=lambda e: get_experiment(e).duration_s)]
    suite(True, shortest, 1)  # compiled, imported, warm
    suite(False, shortest, 1)
    with _others_meanwhile() as others:
        times = _interleaved({"batched": lambda: suite(True),
                              "one_by_one": lambda: suite(False),
                              "one_lane_thread": one_lane_thread}, rounds)
    threads = lane_threads(len(TARGET_CONTROLLERS))
    return (times["batched"], times["one_by_one"], others[0], times["one_lane_thread"],
            threads)


def _positive(name: str, value: int) -> str | None:
    return None if value >= 1 else f"pam-bench: --{name} = {value} must be >= 1"


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print the figures and targets (see the module docstring)."""
    from pam_gym.eval.experiments import EXPERIMENT_IDS

    parser = argparse.ArgumentParser(prog="pam-bench", description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=20000, help="single-env steps per round")
    parser.add_argument("--vec-steps", type=int, default=200, help="vector steps per round")
    parser.add_argument("--num-envs", type=int, default=4096, help="vector batch size")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved rounds (median)")
    parser.add_argument("--study-samples", type=int, default=63,
                        help="sampled plants of the study target (plus the nominal one)")
    parser.add_argument("--study-experiment", default="sine_1hz", choices=EXPERIMENT_IDS,
                        help="experiment of the study target")
    parser.add_argument("--eval-experiments", nargs="+", default=list(EXPERIMENT_IDS),
                        choices=EXPERIMENT_IDS, metavar="EXPERIMENT",
                        help="experiments of the evaluation target (default: all five, as "
                             "pam-eval)")
    parser.add_argument("--eval-seeds", type=int, default=3, help="seeds of the evaluation target")
    args = parser.parse_args(argv)
    for name in ("steps", "vec_steps", "num_envs", "rounds", "study_samples", "eval_seeds"):
        err = _positive(name.replace("_", "-"), getattr(args, name))
        if err:
            print(err, file=sys.stderr)
            return 2
    n = args.num_envs
    dt = gym.make(ENV_ID).unwrapped.dt  # control period of the default env, s

    with _others_meanwhile() as others:
        single = _interleaved({"pam": lambda: time_single(ENV_ID, args.steps),
                               "cart": lambda: time_single("CartPole-v1", args.steps)},
                              args.rounds)
    print(f"single env step   {ENV_ID} {single['pam'] * 1e6:8.2f} us   CartPole-v1 "
          f"{single['cart'] * 1e6:8.2f} us   ratio {single['pam'] / single['cart']:5.2f} "
          f"(target <= 1.0)")
    print(f"  real-time factor {dt / single['pam']:10.0f} x; other processes used "
          f"{_cores(others[0])} meanwhile")

    pam, cart, load, threads = _race(VectorTimer(ENV_ID, n), VectorTimer("CartPole-v1", n),
                                     args.vec_steps, args.rounds)
    print(f"vector env x{n}  {ENV_ID} {pam / 1e6:8.2f} M env-steps/s   "
          f"CartPole-v1 {cart / 1e6:8.2f} M env-steps/s   ratio "
          f"{pam / cart:5.2f} (target >= 0.5, idle machine)")
    print(f"  real-time factor {pam * dt:10.0f} x (all envs); {threads} thread(s); "
          f"other processes used {_cores(load)} meanwhile")

    joint, track, load, threads = joint_against_track(n, args.vec_steps, args.rounds)
    print(f"joint vector env x{n}  {JOINT_ENV_ID} {joint / 1e6:8.2f} M env-steps/s   "
          f"{ENV_ID} {track / 1e6:8.2f} M env-steps/s   ratio {joint / track:5.2f} "
          "(no target: the cost of the second muscle)")
    print(f"  real-time factor {joint * dt:10.0f} x (all envs); {threads} thread(s); "
          f"other processes used {_cores(load)} meanwhile")

    print("under load: one busy-loop process running")
    loaded = [(ENV_ID, size) for size in dict.fromkeys((SMALL_BATCH, n))] + [(JOINT_ENV_ID, n)]
    for env_id, size in loaded:
        auto, one, load, threads = vector_under_load(size, args.vec_steps, args.rounds,
                                                     env_id=env_id)
        label = "vector env" if env_id == ENV_ID else f"joint vector env ({JOINT_ENV_ID})"
        print(f"{label} x{size}  chosen threads {auto / 1e6:8.2f} M env-steps/s   "
              f"1 thread {one / 1e6:8.2f} M env-steps/s   ratio {auto / one:5.2f} "
              "(target >= 0.9)")
        print(f"  {threads} thread(s) chosen; other processes used {_cores(load)} meanwhile")

    rate, raw, batch, load = study_throughput(args.study_samples, args.study_experiment,
                                              max(1, args.rounds // 2))
    print(f"study throughput  {len(TARGET_CONTROLLERS)} controllers x {batch} plants on "
          f"{args.study_experiment}: {rate / 1e6:6.3f} M env-steps/s   raw vector env "
          f"x{batch} {raw / 1e6:6.3f} M env-steps/s   ratio {rate / raw:5.2f} "
          "(target >= 0.25)")
    print(f"  other processes used {_cores(load)} meanwhile")

    batched, scalar, load, one_thread, threads = eval_speedup(
        args.eval_experiments, args.eval_seeds, max(1, args.rounds // 2))
    print(f"pam-eval speed-up --controller {' '.join(TARGET_CONTROLLERS)} --seeds "
          f"{args.eval_seeds} on {' '.join(args.eval_experiments)}: batched {batched:6.2f} s"
          f"   one by one {scalar:6.2f} s   ratio {scalar / batched:5.1f} (target >= 10)")
    print(f"  batched with its lanes on {threads} thread(s); on 1 thread {one_thread:6.2f} s "
          f"(ratio {scalar / one_thread:5.1f}); other processes used {_cores(load)} meanwhile")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
