"""The thread count of a vector env step: one thread for small batches and on busy
cores, one per idle core otherwise, a fixed count when asked; the load measurement."""

from __future__ import annotations

import re
import subprocess
import sys
import time

import numba
import numpy as np
import pytest

from pam_gym import threads
from pam_gym.threads import PARALLEL_MIN_ENVS, IdleCores, ThreadPolicy
from pam_gym.vector_env import PAMTrackVectorEnv


class _Load(IdleCores):
    """IdleCores on ``cores`` cores that reports a fixed load of other processes."""

    def __init__(self, others: float | None, cores: int = 2) -> None:
        super().__init__()
        self.cores = list(range(cores))
        self._fixed = others

    def others(self) -> float | None:
        return self._fixed


def _policy(others: float | None, cores: int = 2, num_threads: int | None = None):
    policy = ThreadPolicy(num_threads, idle=_Load(others, cores))
    return policy


def test_small_batches_step_on_one_thread_whatever_the_idle_cores():
    assert _policy(0.0).threads_for(PARALLEL_MIN_ENVS - 1) == 1
    assert _policy(0.0).threads_for(1) == 1


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 numba threads")
def test_a_large_batch_uses_the_idle_cores_only():
    n = PARALLEL_MIN_ENVS
    assert _policy(0.0).threads_for(n) == 2
    assert _policy(0.2).threads_for(n) == 2  # a core 20 % busy still counts as idle
    assert _policy(0.3).threads_for(n) == 1  # ... 30 % busy does not
    assert _policy(1.0).threads_for(n) == 1  # one busy process: one thread
    assert _policy(2.0).threads_for(n) == 1  # both cores busy: still one, never zero
    assert _policy(None).threads_for(n) == 1  # load not known yet: one thread


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 numba threads")
def test_the_thread_count_never_exceeds_numbas_setting_or_the_allowed_cores():
    n = PARALLEL_MIN_ENVS
    assert _policy(0.0, cores=1).threads_for(n) == 1
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        assert _policy(0.0).threads_for(n) == 1
    finally:
        numba.set_num_threads(before)


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs 2 numba threads")
def test_a_stalled_parallel_step_sends_the_env_back_to_one_thread():
    n = PARALLEL_MIN_ENVS
    policy = _policy(0.0)
    assert policy.timed(n) and not policy.timed(n - 1)
    policy.record(1, n, n * 1e-6)  # one thread: 1 us per env-step
    assert policy.threads_for(n) == 2
    policy.record(2, n, n * 0.8e-6)  # a parallel step as it should be
    assert policy.threads_for(n) == 2
    policy.record(2, n, n * 3e-6)  # 3x slower than one thread: stalled
    assert policy.threads_for(n) == 1
    assert not ThreadPolicy(2).timed(n)  # a fixed count is not second-guessed


def test_a_fixed_thread_count_is_used_for_every_batch_and_load():
    assert _policy(2.0, num_threads=1).threads_for(10_000) == 1
    if numba.config.NUMBA_NUM_THREADS >= 2:
        assert _policy(2.0, num_threads=2).threads_for(3) == 2


@pytest.mark.parametrize("bad", [0, -1, numba.config.NUMBA_NUM_THREADS + 1])
def test_num_threads_out_of_range_is_refused_naming_the_limit(bad):
    with pytest.raises(ValueError, match=f"num_threads = {bad} must be between 1 and "
                                         f"numba's thread count NUMBA_NUM_THREADS"):
        PAMTrackVectorEnv(num_envs=2, num_threads=bad)


@pytest.mark.parametrize("bad", [1.0, "2", True])
def test_num_threads_that_is_not_an_integer_is_a_type_error(bad):
    with pytest.raises(TypeError, match="num_threads = .* must be an integer >= 1, or None"):
        PAMTrackVectorEnv(num_envs=2, num_threads=bad)


def test_numpy_integer_thread_counts_are_accepted():
    venv = PAMTrackVectorEnv(num_envs=2, num_threads=np.int64(1))
    venv.reset(seed=0)
    venv.step(np.zeros((2, 1)))
    assert venv.last_step_threads == 1


def test_between_is_the_busy_time_of_the_cores_less_this_process_per_wall_second():
    # 1 s wall; the cores were busy 1.5 s, 0.4 s of it this process: 1.1 cores others'.
    assert IdleCores.between((10.0, 100.0, 5.0), (11.0, 101.5, 5.4)) == pytest.approx(1.1)
    assert IdleCores.between((10.0, 100.0, 5.0), (11.0, 100.2, 5.4)) == 0.0  # never < 0
    assert IdleCores.between((10.0, 100.0, 5.0), (10.0, 100.0, 5.0)) == 0.0


def test_the_load_is_unknown_until_a_first_window_is_complete():
    idle = IdleCores(window_s=0.2)
    if idle.sample() is None:
        pytest.skip("no /proc/stat here")
    assert idle.others() is None
    assert idle.idle() == 0  # unknown: no idle core is assumed


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc/stat")
def test_a_busy_process_is_seen_as_load():
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        time.sleep(0.3)  # started and spinning
        idle = IdleCores(window_s=0.5)
        idle.others()
        time.sleep(0.6)  # this process sleeps: the load is the busy one's (and others')
        others = idle.others()
    finally:
        busy.kill()
        busy.wait()
    assert others is not None and others >= 0.5


def test_the_measuring_command_prints_serial_and_parallel_times_per_batch_size(capsys):
    status = threads.main(["--sizes", "4,8", "--rounds", "1"])
    out = capsys.readouterr()
    if numba.config.NUMBA_NUM_THREADS < 2 or len(threads.allowed_cores()) < 2:
        assert status == 2 and "only one thread" in out.err
        return
    assert status == 0
    rows = [line.split() for line in out.out.splitlines() if line.split()[:1] in (["4"], ["8"])]
    assert [r[0] for r in rows] == ["4", "8"]
    for row in rows:
        serial, parallel, speedup = map(float, row[1:])
        assert serial > 0 and parallel > 0 and speedup == pytest.approx(serial / parallel,
                                                                        abs=0.01)
    assert f"PARALLEL_MIN_ENVS = {PARALLEL_MIN_ENVS}" in out.out
    ceiling = re.search(r"arithmetic only \(powers, no memory traffic\): 1 thread ([0-9.]+) ms, "
                        r"\d+ threads ([0-9.]+) ms, speed-up ([0-9.]+)", out.out)
    assert ceiling and float(ceiling.group(3)) == pytest.approx(
        float(ceiling.group(1)) / float(ceiling.group(2)), abs=0.02)


def test_the_measuring_command_refuses_bad_sizes(capsys):
    assert threads.main(["--sizes", "4,x"]) == 2
    assert "--sizes '4,x'" in capsys.readouterr().err
