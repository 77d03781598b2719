"""The optional observation field ``error_integral`` and the long-rest training family.

Off by default (the nine fields, bit for bit as before the option existed), the same in
the scalar env, the native vector env and SB3's NativeVecEnv, and rebuilt by the policy
controller from the nine fields it is given.
"""

from __future__ import annotations

import hashlib

import gymnasium as gym
import numpy as np
import pytest

import pam_gym  # noqa: F401
from pam_gym.observation import (
    ERROR_INTEGRAL_LIMIT,
    ERROR_INTEGRAL_SCALE,
    OBS_ERROR_INTEGRAL,
    OBS_ERROR_MEAS,
    OBS_SIZE,
    observation_bounds,
    observation_fields,
    observation_size,
)
from pam_gym.references import random_reference
from pam_gym.vector_env import PAMTrackVectorEnv

# sha256 of the default env's observations and rewards over 400 steps at 100 Hz, lab and
# rig fidelity (``_digest``), computed with the code before the option existed.
DEFAULT_DIGEST = "b6bdceaf76f00c40fff46bba78dd27f7b6e7f3ebdb8dd42419f1b56bdcdc1a79"


def _action(k: int) -> np.ndarray:
    return np.array([0.4 * np.sin(k / 15.0)], np.float32)


def _digest(**kw) -> str:
    h = hashlib.sha256()
    for fid in ("lab", "rig"):
        env = gym.make("PAM-Track-v0", fidelity=fid, control_hz=100.0,
                       disable_env_checker=True, **kw)
        obs, _ = env.reset(seed=7)
        h.update(obs[:OBS_SIZE].tobytes())
        for k in range(400):
            obs, r, *_ = env.step(_action(k))
            h.update(obs[:OBS_SIZE].tobytes())
            h.update(np.float64(r).tobytes())
    return h.hexdigest()


def test_the_default_observation_and_rewards_are_unchanged_bit_for_bit():
    env = gym.make("PAM-Track-v0")
    assert env.observation_space.shape == (OBS_SIZE,) == (9,)
    assert _digest() == DEFAULT_DIGEST


def test_with_the_option_the_first_nine_fields_and_the_rewards_are_the_default_ones():
    # the option adds a field and changes nothing else
    assert _digest(error_integral=True) == DEFAULT_DIGEST


def test_the_tenth_field_is_the_clamped_running_sum_of_the_measured_error():
    env = gym.make("PAM-Track-v0", control_hz=100.0, error_integral=True)
    assert env.observation_space.shape == (10,)
    np.testing.assert_array_equal(env.observation_space.high, observation_bounds(True))
    obs, _ = env.reset(seed=1)
    assert obs[OBS_ERROR_INTEGRAL] == 0.0  # I_0 = 0 at the reset
    integral = 0.0
    hit_limit = False
    for k in range(600):
        obs, *_ = env.step(_action(k) + 0.3)  # a biased open loop: the sum winds up
        e = float(obs[OBS_ERROR_MEAS]) * 1e-3  # float32 of the error in mm
        integral = min(max(integral + e * 0.01, -ERROR_INTEGRAL_LIMIT), ERROR_INTEGRAL_LIMIT)
        hit_limit |= abs(integral) == ERROR_INTEGRAL_LIMIT
        assert obs[OBS_ERROR_INTEGRAL] == pytest.approx(integral / ERROR_INTEGRAL_SCALE,
                                                        rel=1e-5, abs=1e-4)
        assert env.observation_space.contains(obs)
    assert hit_limit  # the anti-windup clamp was reached and held
    obs, _ = env.reset(seed=2)
    assert obs[OBS_ERROR_INTEGRAL] == 0.0  # reset at every episode start


def test_the_layout_of_the_optional_field_lives_in_observation():
    fields = observation_fields(True)
    assert fields[:OBS_SIZE] == observation_fields(False)
    assert fields[OBS_ERROR_INTEGRAL][0] == "error_integral"
    assert observation_size(True) == OBS_SIZE + 1 == len(fields)
    assert ERROR_INTEGRAL_SCALE == 1e-4 and ERROR_INTEGRAL_LIMIT == pytest.approx(0.01)


def test_the_native_vector_env_gives_every_env_the_scalar_envs_observations_bit_for_bit():
    n = 3
    venv = PAMTrackVectorEnv(n, control_hz=100.0, error_integral=True, random_duration_s=2.0)
    envs = [gym.make("PAM-Track-v0", control_hz=100.0, error_integral=True,
                     random_duration_s=2.0) for _ in range(n)]
    assert venv.single_observation_space.shape == (10,)
    vo, _ = venv.reset(seed=11)
    so = [e.reset(seed=11 + i)[0] for i, e in enumerate(envs)]
    ended = 0
    done_before = np.zeros(n, dtype=bool)
    for k in range(450):  # 4.5 s: episodes of 2 s end and restart (NEXT_STEP autoreset)
        np.testing.assert_array_equal(vo, np.array(so))
        a = np.array([_action(k + i) for i in range(n)])
        vo, _, term, trunc, _ = venv.step(a)
        for i, e in enumerate(envs):
            if done_before[i]:
                so[i] = e.reset()[0]
            else:
                so[i], *_ = e.step(a[i])
        done_before = term | trunc
        ended += int(done_before.any())
    assert ended


def test_sb3_native_vec_env_carries_the_tenth_field_to_terminal_observations():
    pytest.importorskip("stable_baselines3")
    from pam_gym.baselines.vec_env import NativeVecEnv

    venv = NativeVecEnv(2, control_hz=100.0, error_integral=True, random_duration_s=0.5)
    env = gym.make("PAM-Track-v0", control_hz=100.0, error_integral=True,
                   random_duration_s=0.5)
    assert venv.observation_space.shape == (10,)
    venv.seed(5)
    obs = venv.reset()
    o, _ = env.reset(seed=5)
    np.testing.assert_array_equal(obs[0], o)
    for k in range(50):
        a = np.array([_action(k), _action(k)])
        obs, _, dones, infos = venv.step(a)
        o, _, term, trunc, _ = env.step(a[0])
        if k < 49:
            np.testing.assert_array_equal(obs[0], o)
    assert dones.all() and (term or trunc)
    np.testing.assert_array_equal(infos[0]["terminal_observation"], o)
    assert obs[0, OBS_ERROR_INTEGRAL] == 0.0  # the new episode's first observation


def test_a_bad_option_value_is_refused_naming_it():
    with pytest.raises(ValueError, match="error_integral = 1 must be True or False"):
        gym.make("PAM-Track-v0", error_integral=1)
    with pytest.raises(ValueError, match=r"random_max_rest_s = 0.1 s must be >= 0.2 s"):
        gym.make("PAM-Track-v0", random_max_rest_s=0.1)
    with pytest.raises(ValueError, match="max_rest_s = 0.05 s must be >= 0.2 s"):
        random_reference(np.random.default_rng(0), 10.0, max_rest_s=0.05)


def test_the_default_rest_draws_the_same_references_and_a_long_one_rests_longer():
    longest = {3.0: 0.0, 10.0: 0.0}
    for seed in range(60):
        a = random_reference(np.random.default_rng(seed), 25.0)
        b = random_reference(np.random.default_rng(seed), 25.0, max_rest_s=3.0)
        np.testing.assert_array_equal(a.breaks, b.breaks)
        np.testing.assert_array_equal(a.coefs, b.coefs)
        for rest in longest:
            r = random_reference(np.random.default_rng(seed), 25.0, max_rest_s=rest)
            if r.name == "random_moves":  # a rest is a constant segment
                flat = np.all(r.coefs[:, 1:] == 0.0, axis=1)
                lengths = np.diff(r.breaks)[flat]
                assert np.all(lengths[1:] <= rest + 1e-12)  # the first: the initial hold
                longest[rest] = max(longest[rest], lengths[1:].max(initial=0.0))
    assert longest[3.0] <= 3.0 < 8.0 < longest[10.0] <= 10.0


def test_the_env_draws_long_rests_when_asked():
    env = gym.make("PAM-Track-v0", random_max_rest_s=10.0, random_duration_s=15.0)
    seen = 0.0
    for seed in range(40):
        env.reset(seed=seed)
        ref = env.unwrapped.reference
        if ref.name == "random_moves":
            flat = np.all(ref.coefs[:, 1:] == 0.0, axis=1)
            seen = max(seen, np.diff(ref.breaks)[flat][1:].max(initial=0.0))
    assert 3.0 < seen <= 10.0


def test_decode_reads_the_nine_fields_of_an_observation_with_the_integral():
    from pam_gym.observation import decode

    env = gym.make("PAM-Track-v0", error_integral=True)
    obs, _ = env.reset(seed=0)
    assert decode(obs) == decode(obs[:OBS_SIZE])
    batch = np.stack([obs, obs])
    np.testing.assert_array_equal(decode(batch).x_meas, decode(batch[:, :OBS_SIZE]).x_meas)
