"""The native vector env of PAM-Track-v0: shapes, NEXT_STEP autoreset, and that env i is
bit for bit the scalar env seeded s + i."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import pam_gym.registration
from pam_gym import kernel
from pam_gym.env import PAMTrackEnv
from pam_gym.errors import SimulationError
from pam_gym.kernel import INFO_KEYS
from pam_gym.references import hold
from pam_gym.vector_env import PAMTrackVectorEnv

pam_gym.registration.register_envs()


def _compare_with_scalar_envs(n: int, steps: int, seed: int, **kwargs) -> None:
    """Step a vector env and n scalar envs with the same actions; assert bit equality."""
    venv = PAMTrackVectorEnv(num_envs=n, **kwargs)
    envs = [PAMTrackEnv(**kwargs) for _ in range(n)]
    v_obs, v_info = venv.reset(seed=seed)
    for i, env in enumerate(envs):
        obs, info = env.reset(seed=seed + i)
        assert np.array_equal(obs, v_obs[i])
        assert [info[k] for k in INFO_KEYS] == [v_info[k][i] for k in INFO_KEYS]
    actions = np.random.default_rng(99).uniform(-1.3, 1.3, (steps, n, 1)).astype(np.float32)
    ended = [False] * n
    n_autoresets = 0
    for a in actions:
        v_obs, v_rew, v_term, v_trunc, v_info = venv.step(a)
        for i, env in enumerate(envs):
            if ended[i]:  # NEXT_STEP: the vector env resets it now; the scalar env too
                obs, info = env.reset()
                rew, term, trunc = 0.0, False, False
                n_autoresets += 1
            else:
                obs, rew, term, trunc, info = env.step(a[i])
            ended[i] = term or trunc
            assert np.array_equal(obs, v_obs[i])
            assert rew == v_rew[i]
            assert (term, trunc) == (v_term[i], v_trunc[i])
            assert [info[k] for k in INFO_KEYS] == [v_info[k][i] for k in INFO_KEYS]
    assert n_autoresets >= n  # the comparison crossed episode boundaries


def test_env_i_is_bit_for_bit_the_scalar_env_seeded_s_plus_i():
    # 0.6 s random references at 1 kHz: 600-step episodes, so 1400 steps cross autoresets
    # and noise-block refills (512 rows) at different times in different envs.
    _compare_with_scalar_envs(3, 1400, seed=11, random_duration_s=0.6)


def test_env_i_matches_the_scalar_env_with_domain_randomisation_at_100_hz():
    _compare_with_scalar_envs(2, 250, seed=5, randomize=True, control_hz=100.0,
                              random_duration_s=1.0)


def test_make_vec_builds_the_native_env_with_4096_envs():
    venv = gym.make_vec("PAM-Track-v0", num_envs=4096)
    assert isinstance(venv, PAMTrackVectorEnv)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, info = venv.reset(seed=0)
    assert obs.shape == (4096, 9) and obs.dtype == np.float32
    obs, rew, term, trunc, info = venv.step(np.zeros((4096, 1), np.float32))
    assert obs.shape == (4096, 9) and obs.dtype == np.float32
    assert rew.shape == (4096,) and rew.dtype == np.float64
    assert term.dtype == np.bool_ and trunc.dtype == np.bool_ and term.shape == (4096,)
    for key in INFO_KEYS:
        assert info[key].shape == (4096,)
        assert info[f"_{key}"].all()
    assert venv.observation_space.contains(obs)
    assert venv.action_space.shape == (4096, 1)
    assert len({r.name for r in venv.references}) > 1  # every env drew its own reference


def test_next_step_autoreset_returns_the_first_observation_with_zero_reward():
    short = hold(20e-3, 0.005, name="short")  # 5 steps at 1 kHz
    venv = PAMTrackVectorEnv(num_envs=2, reference=short, fidelity="ideal")
    first_obs, _ = venv.reset(seed=0)
    push = np.ones((2, 1), np.float32)
    for k in range(1, 6):
        obs, rew, term, trunc, info = venv.step(push)
        assert trunc.all() == (k == 5) and not term.any()
    obs, rew, term, trunc, info = venv.step(push)
    assert np.array_equal(obs, first_obs)
    assert np.array_equal(rew, [0.0, 0.0])
    assert not term.any() and not trunc.any()
    assert np.array_equal(info["t"], [0.0, 0.0]) and np.array_equal(info["voltage"], [0, 0])
    obs, rew, term, trunc, info = venv.step(push)  # and the new episode runs
    assert np.array_equal(info["t"], [1e-3, 1e-3]) and np.array_equal(info["voltage"], [2.5, 2.5])


def test_reset_accepts_a_list_of_seeds():
    a = PAMTrackVectorEnv(num_envs=2)
    b = PAMTrackVectorEnv(num_envs=2)
    obs_a, _ = a.reset(seed=[5, 6])
    obs_b, _ = b.reset(seed=5)
    assert np.array_equal(obs_a, obs_b)
    with pytest.raises(ValueError, match="one per env"):
        a.reset(seed=[1, 2, 3])


def test_reference_option_sets_every_env_or_one_per_env():
    venv = PAMTrackVectorEnv(num_envs=2)
    venv.reset(seed=0, options={"reference": "sine_1hz"})
    assert [r.name for r in venv.references] == ["sine_1hz", "sine_1hz"]
    venv.reset()
    assert [r.name for r in venv.references] == ["sine_1hz", "sine_1hz"]  # kept
    venv.reset(options={"reference": ["step", "poly7"]})
    assert [r.name for r in venv.references] == ["step", "poly7"]
    with pytest.raises(ValueError, match="unknown reference"):
        venv.reset(options={"reference": "sine_3hz"})


def test_non_finite_action_raises_and_steps_no_env():
    venv = PAMTrackVectorEnv(num_envs=3, reference="step")
    venv.reset(seed=0)
    with pytest.raises(ValueError, match=r"action of env 1 = nan is not finite"):
        venv.step(np.array([[0.0], [math.nan], [0.0]], np.float32))
    _, _, _, _, info = venv.step(np.zeros((3, 1), np.float32))
    assert np.array_equal(info["t"], [1e-3] * 3)


def test_out_of_range_actions_are_clipped_per_env():
    venv = PAMTrackVectorEnv(num_envs=2, reference="step")
    venv.reset(seed=0)
    _, _, _, _, info = venv.step(np.array([[4.0], [-9.0]], np.float32))
    assert np.array_equal(info["voltage"], [2.5, -2.5])


def test_non_finite_state_raises_simulation_error_naming_the_env():
    venv = PAMTrackVectorEnv(num_envs=3, reference="step")
    venv.reset(seed=0)
    venv._sims[2, kernel.P] = math.inf
    with pytest.raises(SimulationError, match="in env 2"):
        venv.step(np.zeros((3, 1), np.float32))
    with pytest.raises(gym.error.ResetNeeded):
        venv.step(np.zeros((3, 1), np.float32))


def test_randomised_plants_differ_between_envs_and_repeat_with_the_seed():
    venv = PAMTrackVectorEnv(num_envs=4, randomize=True, reference="step")
    venv.reset(seed=3)
    masses = [p.M for p in venv.plants]
    assert len(set(masses)) == 4 and all(0.45 <= m <= 1.35 for m in masses)
    venv.reset(seed=3)
    assert [p.M for p in venv.plants] == masses
    assert np.array_equal(venv._params[1], venv.plants[1].as_array())


def test_rgb_array_render_gives_a_frame_per_rendered_env():
    venv = PAMTrackVectorEnv(num_envs=6, reference="sine_1hz", render_mode="rgb_array")
    venv.reset(seed=0)
    for _ in range(5):
        venv.step(np.zeros((6, 1), np.float32))
    frames = venv.render()
    assert len(frames) == 4
    assert all(f.shape == (400, 720, 3) and f.dtype == np.uint8 for f in frames)
    venv.close()


@pytest.mark.parametrize("num_envs", [0, -1, 2.5, True])
def test_bad_num_envs_raises_value_error(num_envs):
    with pytest.raises(ValueError, match="num_envs"):
        PAMTrackVectorEnv(num_envs=num_envs)


def test_wrong_action_shape_raises_value_error():
    venv = PAMTrackVectorEnv(num_envs=2, reference="step")
    venv.reset(seed=0)
    with pytest.raises(ValueError, match="shape"):
        venv.step(np.zeros((3, 1), np.float32))
