"""The native vector env of PAM-Joint-v0: make_vec builds it, env i is bit for bit the
scalar env seeded s + i (autoresets, noise refills, randomised and per-env joints), and
bad input is refused with nothing stepped."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import pam_gym.registration
from pam_gym.joint import JointParams
from pam_gym.joint_env import PAMJointEnv
from pam_gym.joint_kernel import INFO_KEYS, NOISE_BLOCK
from pam_gym.joint_render import FRAME_SHAPE
from pam_gym.joint_vector_env import PAMJointVectorEnv, throughput
from pam_gym.registration import JOINT_ENV_ID

pam_gym.registration.register_envs()


def _compare_with_scalar_envs(n: int, steps: int, seed: int, per_env: dict | None = None,
                              **kwargs) -> int:
    """Step a vector env and n scalar envs with the same actions; assert bit equality.
    Returns the number of autoresets seen."""
    per_env = per_env or {}
    venv = PAMJointVectorEnv(num_envs=n, **per_env, **kwargs)
    envs = [PAMJointEnv(**{k: v[i] for k, v in per_env.items()}, **kwargs) for i in range(n)]
    v_obs, v_info = venv.reset(seed=seed)
    for i, env in enumerate(envs):
        obs, info = env.reset(seed=seed + i)
        assert np.array_equal(obs, v_obs[i])
        assert [info[k] for k in INFO_KEYS] == [v_info[k][i] for k in INFO_KEYS]
    actions = np.random.default_rng(99).uniform(-1.3, 1.3, (steps, n, 2)).astype(np.float32)
    ended = [False] * n
    autoresets = 0
    for a in actions:
        v_obs, v_rew, v_term, v_trunc, v_info = venv.step(a)
        for i, env in enumerate(envs):
            if ended[i]:
                obs, info = env.reset()
                rew, term, trunc = 0.0, False, False
                autoresets += 1
            else:
                obs, rew, term, trunc, info = env.step(a[i])
            assert np.array_equal(obs, v_obs[i])
            assert rew == v_rew[i] and term == v_term[i] and trunc == v_trunc[i]
            assert [info[k] for k in INFO_KEYS] == [v_info[k][i] for k in INFO_KEYS]
            ended[i] = term or trunc
    return autoresets


def test_make_vec_builds_the_native_vector_env():
    venv = gym.make_vec(JOINT_ENV_ID, num_envs=3, vectorization_mode="vector_entry_point")
    assert isinstance(venv, PAMJointVectorEnv)
    assert venv.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert venv.action_space.shape == (3, 2) and venv.observation_space.shape == (3, 11)


def test_env_i_is_the_scalar_env_seeded_s_plus_i_through_autoresets_and_refills():
    # 0.6 s episodes over 700 steps: every env autoresets, and the noise block refills
    autoresets = _compare_with_scalar_envs(5, 700, 10, randomize=True, random_duration_s=0.6)
    assert autoresets >= 5
    assert 700 > NOISE_BLOCK


def test_per_env_joints_and_fidelities_match_scalar_envs_made_with_them():
    params = [JointParams(), {"m": 0.5}, JointParams(r=18e-3)]
    fidelity = ["lab", "ideal", "lab"]
    _compare_with_scalar_envs(3, 150, 4, per_env={"params": params, "fidelity": fidelity},
                              reference="sine_1hz")
    venv = PAMJointVectorEnv(3, params=params)
    venv.reset(seed=0)
    assert venv.joints[1].m == 0.5 and venv.joints[2].r == 18e-3


@pytest.mark.parametrize("threads", [1, 2])
def test_the_thread_count_changes_no_number(threads):
    def run(num_threads):
        venv = PAMJointVectorEnv(6, num_threads=num_threads, random_duration_s=0.2)
        out = [venv.reset(seed=1)[0]]
        rng = np.random.default_rng(0)
        for _ in range(300):
            out.append(venv.step(rng.uniform(-1, 1, (6, 2)))[0])
        return np.array(out)

    np.testing.assert_array_equal(run(threads), run(1))


@pytest.mark.parametrize("actions, error", [
    (np.zeros((3, 1)), ValueError),
    (np.zeros(6), ValueError),
    (np.zeros((2, 2)), ValueError),
    ([["a", "b"]] * 3, TypeError),
])
def test_bad_actions_are_refused_and_nothing_is_stepped(actions, error):
    venv = PAMJointVectorEnv(3)
    venv.reset(seed=0)
    before = venv._sims.copy()
    with pytest.raises(error, match="shape|real number"):
        venv.step(actions)
    bad = np.zeros((3, 2))
    bad[2, 1] = np.nan
    with pytest.raises(ValueError, match="env 2"):
        venv.step(bad)
    np.testing.assert_array_equal(venv._sims, before)


def test_bad_per_env_arguments_name_the_env():
    with pytest.raises(ValueError, match="env 1"):
        PAMJointVectorEnv(2, params=[None, {"r": 0.05}])
    with pytest.raises(ValueError, match="num_envs = 2"):
        PAMJointVectorEnv(2, fidelity=["lab"])
    with pytest.raises(ValueError, match="num_envs"):
        PAMJointVectorEnv(0)


def test_render_returns_frames_of_the_first_envs():
    venv = PAMJointVectorEnv(2, render_mode="rgb_array")
    venv.reset(seed=0)
    venv.step(np.zeros((2, 2)))
    frames = venv.render()
    assert len(frames) == 2 and all(f.shape == FRAME_SHAPE for f in frames)
    venv.close()


def test_throughput_counts_env_steps_per_second():
    assert throughput(4, 20) > 0.0
    with pytest.raises(ValueError, match="steps"):
        throughput(4, 0)


def test_the_throughput_command_prints_joint_and_track_rates_and_refuses_bad_sizes(capsys):
    from pam_gym.joint_checks import main, vector_throughputs

    rows = vector_throughputs((4,), 10, rounds=1)
    assert rows[0][0] == 4 and rows[0][1] > 0.0 and rows[0][2] > 0.0
    assert main(["--throughput", "--envs", "4", "--steps", "10"]) == 0
    assert "PAM-Joint-v0   PAM-Track-v0" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exit_info:
        main(["--throughput", "--envs", "0"])
    assert exit_info.value.code == 2
