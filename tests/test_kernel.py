"""The batched step kernel: the lockstep RK4 is dynamics.advance bit for bit, the cached
reference segment is the searched one, and the numbers never depend on the thread count."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from pam_gym import kernel
from pam_gym.dynamics import advance, substeps_for
from pam_gym.kernel import INFO_KEYS
from pam_gym.params import preset
from pam_gym.randomization import DomainRandomization
from pam_gym.references import find_segment, next_segment, random_reference
from pam_gym.valve import spool_decay
from pam_gym.vector_env import PAMTrackVectorEnv

needs_two_threads = pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2,
                                       reason="needs NUMBA_NUM_THREADS >= 2")


def _random_rigs(n: int, rng: np.random.Generator):
    """n envs' sim vectors and plants: randomised plants (so different sub-step counts),
    random states, commands and spool lags (some without lag)."""
    base = preset("reconstructed")
    dist = DomainRandomization()
    sims = np.zeros((n, kernel.N_SIM))
    params = np.zeros((n, base.as_array().size))
    for e in range(n):
        plant = dist.sample(rng, base, None)[0] if e % 3 else base
        params[e] = plant.as_array()
        n_sub, h = substeps_for(1e-3 * (1 + e % 4), params[e])
        sim = sims[e]
        sim[kernel.X] = rng.uniform(0.0, 0.035)
        sim[kernel.V] = rng.uniform(-0.1, 0.1)
        sim[kernel.P] = rng.uniform(plant.Patm, plant.Ps)
        sim[kernel.U_SPOOL] = rng.uniform(-2.5, 2.5)
        sim[kernel.VOLTAGE] = rng.uniform(-2.5, 2.5)
        sim[kernel.H] = h
        sim[kernel.N_SUB] = n_sub
        sim[kernel.SUBSTEPS] = 0.0 if e % 7 == 5 else n_sub  # some envs do not integrate
        sim[kernel.SPOOL_HALF] = 0.0 if e % 5 == 0 else spool_decay(0.5 * h, 109.0)
        if sim[kernel.SPOOL_HALF] == 0.0:
            sim[kernel.U_SPOOL] = sim[kernel.VOLTAGE]  # as _begin_step sets it
    return sims, params


def test_lockstep_integration_is_advance_bit_for_bit_for_every_env_of_a_block():
    rng = np.random.default_rng(3)
    sims, params = _random_rigs(23, rng)
    assert len(set(sims[:, kernel.SUBSTEPS])) >= 3  # the lanes of a block differ
    expected = sims.copy()
    for e in range(sims.shape[0]):
        sim = expected[e]
        if sim[kernel.SUBSTEPS] > 0:
            advance(sim[kernel.X:kernel.U_SPOOL + 1], sim[kernel.VOLTAGE], sim[kernel.H],
                    int(sim[kernel.N_SUB]), sim[kernel.SPOOL_HALF], params[e])
    got = sims.copy()
    for e0 in range(0, sims.shape[0], kernel.LANES):
        e1 = min(e0 + kernel.LANES, sims.shape[0])
        kernel._integrate(got, params, e0, e1, np.empty((kernel._N_SCRATCH, kernel.LANES)))
    np.testing.assert_array_equal(got, expected)  # envs with SUBSTEPS = 0 untouched too


def test_the_cached_segment_moves_on_to_the_segment_the_search_finds():
    rng = np.random.default_rng(0)
    for _ in range(20):
        ref = random_reference(rng, 3.0)
        k = find_segment(ref.breaks, 0.0)
        for t in np.arange(0, 3500) * 1e-3:  # past the end: the last segment
            k = next_segment(ref.breaks, k, t)
            assert k == find_segment(ref.breaks, t)
        assert k == ref.coefs.shape[0] - 1


def _trajectory(num_threads, n=70, steps=700, **kwargs):
    venv = PAMTrackVectorEnv(num_envs=n, num_threads=num_threads, **kwargs)
    obs, info = venv.reset(seed=17)
    record = [obs.copy()] + [info[k].copy() for k in INFO_KEYS]
    actions = np.random.default_rng(5).uniform(-1.2, 1.2, (steps, n, 1))
    threads = set()
    for a in actions:
        obs, reward, term, trunc, info = venv.step(a)
        threads.add(venv.last_step_threads)
        record += [obs, reward, term, trunc] + [info[k] for k in INFO_KEYS]
    return record, threads


@needs_two_threads
def test_serial_and_parallel_steps_give_the_same_numbers_bit_for_bit():
    # Randomised plants (different sub-steps per env), 0.5 s episodes: autoresets and
    # noise-block refills at different steps in different envs; 70 envs: a last block
    # of 2 and two threads' shares of different sizes.
    kwargs = {"randomize": True, "random_duration_s": 0.5}
    serial, used_serial = _trajectory(1, **kwargs)
    parallel, used_parallel = _trajectory(2, **kwargs)
    assert used_serial == {1} and used_parallel == {2}
    assert len(serial) == len(parallel)
    for a, b in zip(serial, parallel, strict=True):
        np.testing.assert_array_equal(a, b)
    chosen, _ = _trajectory(None, **kwargs)  # whatever the policy chose, step by step
    for a, b in zip(serial, chosen, strict=True):
        np.testing.assert_array_equal(a, b)


@needs_two_threads
def test_a_step_with_other_thread_counts_leaves_the_callers_numba_setting_alone():
    venv = PAMTrackVectorEnv(num_envs=8, num_threads=2)
    venv.reset(seed=0)
    before = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        venv.step(np.zeros((8, 1)))
        assert venv.last_step_threads == 2
        assert numba.get_num_threads() == 1
    finally:
        numba.set_num_threads(before)


def test_the_batch_report_gives_each_info_key_its_row_of_out_and_the_rewards_last():
    out = np.arange(len(kernel.REPORT_SLOTS) * 5, dtype=np.float64).reshape(-1, 5)
    rewards, info = kernel.read_batch_report(out)
    assert tuple(info) == INFO_KEYS
    for r, key in enumerate(INFO_KEYS):
        assert kernel.REPORT_SLOTS[r] == kernel.INFO_SLOTS[key]
        np.testing.assert_array_equal(info[key], out[r])
    assert kernel.REPORT_SLOTS[-1] == kernel.REWARD
    np.testing.assert_array_equal(rewards, out[-1])


def test_a_lab_step_reads_and_writes_only_the_slots_before_the_rigs():
    # The lab path's slots come first (the module's table), so that a lab env's step
    # touches the first cache lines of its row: the rig's slots and the delay ring are
    # neither read (NaN there changes nothing) nor written.
    envs = [PAMTrackVectorEnv(num_envs=9, randomize=True, random_duration_s=0.2,
                              error_integral=True, num_threads=1) for _ in range(2)]
    actions = np.random.default_rng(2).uniform(-1.2, 1.2, (400, 9, 1))
    for env in envs:
        env.reset(seed=4)
    envs[1]._sims[:, kernel.RIG_Q:] = np.nan
    for a in actions:  # through autoresets and noise refills
        results = [env.step(a) for env in envs]
        for got, expected in zip(results[1][:4], results[0][:4], strict=True):
            np.testing.assert_array_equal(got, expected)
    assert np.isnan(envs[1]._sims[:, kernel.RIG_Q:]).all()
    # ... and they fit in six 64-byte cache lines from any 16-byte aligned row start
    assert kernel.ERR_INT < kernel.RIG_Q and kernel.RIG_Q * 8 <= 6 * 64 - 16
