"""PAM-Joint-v0, the scalar env: API conformance, seeding, the rest it starts from,
episode ends, the spaces, info, reward and rendering as documented, and bad input refused."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded

import pam_gym.registration
from pam_gym.joint import JointParams, holding_pressures
from pam_gym.joint_env import PAMJointEnv
from pam_gym.joint_kernel import INFO_KEYS, NOISE_BLOCK
from pam_gym.joint_lab import ANGLE_NOISE_RAD, ANGLE_QUANTUM_RAD
from pam_gym.joint_observation import (
    JOINT_OBS_BOUNDS,
    JOINT_OBS_SIZE,
    OBS_THETA_MEAS,
    OBS_THETA_REF,
    REWARD_ANGLE_SCALE_RAD,
    decode_joint,
)
from pam_gym.joint_randomization import JointRandomization
from pam_gym.joint_references import JOINT_REFERENCE_IDS, paper_joint_reference
from pam_gym.joint_render import FRAME_SHAPE
from pam_gym.randomization import DomainRandomization
from pam_gym.references import PAPER_REFERENCE_IDS, hold, make_reference
from pam_gym.registration import JOINT_ENV_ID

pam_gym.registration.register_envs()


def _rollout(env: PAMJointEnv, seed: int, steps: int, actions_seed: int = 1):
    obs, info = env.reset(seed=seed)
    actions = np.random.default_rng(actions_seed).uniform(-0.3, 0.3, (steps, 2))
    out = [obs]
    rewards = []
    for a in actions.astype(np.float32):
        obs, r, term, trunc, info = env.step(a)
        out.append(obs)
        rewards.append(r)
        if term or trunc:
            break
    return np.array(out), np.array(rewards)


# --- API conformance ------------------------------------------------------------------
@pytest.mark.parametrize("kwargs", [{}, {"reference": "sine_1hz", "fidelity": "ideal"},
                                    {"randomize": True}])
def test_gymnasium_env_checker_passes_without_warnings(kwargs):
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make(JOINT_ENV_ID, **kwargs).unwrapped)


def test_stable_baselines3_env_checker_passes_without_warnings():
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make(JOINT_ENV_ID).unwrapped, warn=True)


def test_make_builds_the_joint_env_without_a_time_limit():
    assert JOINT_ENV_ID == "PAM-Joint-v0"
    env = gym.make("pam_gym:PAM-Joint-v0")
    assert isinstance(env.unwrapped, PAMJointEnv)
    assert gym.spec(JOINT_ENV_ID).max_episode_steps is None


def test_spaces_are_the_documented_boxes():
    env = PAMJointEnv()
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    assert env.observation_space.shape == (JOINT_OBS_SIZE,) == (11,)
    np.testing.assert_array_equal(env.observation_space.high, JOINT_OBS_BOUNDS)


# --- seeding ----------------------------------------------------------------------------
def test_same_seed_reproduces_an_episode_bit_for_bit_across_noise_refills():
    steps = NOISE_BLOCK + 100
    a_obs, a_rew = _rollout(PAMJointEnv(), 5, steps)
    b_obs, b_rew = _rollout(PAMJointEnv(), 5, steps)
    assert len(a_obs) == steps + 1  # the rollout crossed a noise refill
    np.testing.assert_array_equal(a_obs, b_obs)
    np.testing.assert_array_equal(a_rew, b_rew)
    c_obs, _ = _rollout(PAMJointEnv(), 6, steps)
    assert not np.array_equal(a_obs, c_obs)


def test_randomize_draws_a_joint_per_reset_the_seed_reproduces():
    env = PAMJointEnv(randomize=True)
    env.reset(seed=3)
    first = env.joint
    env.reset()
    assert env.joint != first
    env.reset(seed=3)
    assert env.joint == first


# --- the start and the episode's end -----------------------------------------------------
@pytest.mark.parametrize("ref_id", PAPER_REFERENCE_IDS)
def test_reset_at_rest_holds_still_at_the_references_start(ref_id):
    env = PAMJointEnv(reference=ref_id)
    obs, info = env.reset(seed=0)
    theta0 = paper_joint_reference(ref_id, JointParams())(0.0)[0]
    assert info["theta"] == info["theta_ref"] == theta0
    g1, g2 = holding_pressures(JointParams(), theta0, 200e3)
    assert info["pressure1"] - 101300.0 == pytest.approx(g1, abs=1e-6)
    assert info["pressure2"] - 101300.0 == pytest.approx(g2, abs=1e-6)
    for _ in range(200):  # valves closed: the link stays where it was put
        obs, _, term, trunc, info = env.step(np.zeros(2, np.float32))
        assert not term
        assert abs(info["theta"] - theta0) < 1e-9
        measured = decode_joint(obs).theta_meas
        assert abs(measured - theta0) < 6 * ANGLE_NOISE_RAD + ANGLE_QUANTUM_RAD


def test_the_paper_references_map_onto_the_joint_through_x0_and_r():
    joint = JointParams()
    for ref_id in PAPER_REFERENCE_IDS:
        x = make_reference(ref_id).evaluate(np.linspace(0.0, 5.0, 51))
        theta = paper_joint_reference(ref_id, joint).evaluate(np.linspace(0.0, 5.0, 51))
        np.testing.assert_allclose(theta[:, 0], (x[:, 0] - joint.x0) / joint.r, atol=1e-12)
        np.testing.assert_allclose(theta[:, 1:], x[:, 1:] / joint.r, rtol=1e-12, atol=1e-9)
    assert set(JOINT_REFERENCE_IDS) == {*PAPER_REFERENCE_IDS, "random"}


def test_random_references_stay_within_theta_max():
    env = PAMJointEnv(random_duration_s=4.0)
    for seed in range(8):
        env.reset(seed=seed)
        values = env.reference.evaluate(np.linspace(0.0, 4.0, 401))[:, 0]
        assert np.all(np.abs(values) <= JointParams().theta_max + 1e-12)


def test_episode_truncates_at_the_references_end_and_refuses_more_steps():
    env = PAMJointEnv(reference=hold(0.2, 0.05))
    env.reset(seed=0)
    for k in range(50):
        _, _, term, trunc, info = env.step(np.zeros(2))
        assert trunc == (k == 49) and not term
    assert info["t"] == pytest.approx(0.05)
    with pytest.raises(ResetNeeded, match="truncated"):
        env.step(np.zeros(2))


def test_driving_the_link_out_of_the_contraction_range_terminates():
    env = PAMJointEnv(reference="sine_1hz", fidelity="ideal")
    env.reset(seed=0)
    for _ in range(2000):
        _, _, term, trunc, info = env.step(np.array([1.0, -1.0]))
        if term:
            break
    assert term and not trunc
    joint = JointParams()
    assert joint.x0 - joint.r * info["theta"] < 0.0  # muscle 2 would be stretched
    with pytest.raises(ResetNeeded, match="terminated"):
        env.step(np.zeros(2))


def test_the_step_that_leaves_the_range_pays_every_step_left_at_the_worst_error():
    env = PAMJointEnv(reference="sine_1hz", fidelity="ideal")
    env.reset(seed=0)
    rewards = []
    for _ in range(2000):
        _, r, term, _, info = env.step(np.array([1.0, -1.0]))
        rewards.append(r)
        if term:
            break
    assert term
    steps_left = 6000 - len(rewards) + 1  # sine_1hz: 6 s at 1 kHz; this step and after
    joint = JointParams()
    limit = min(joint.x0, joint.workspace_m - joint.x0) / joint.r
    assert limit == pytest.approx(0.794, abs=1e-3)  # docs/joint.md
    worst = 2.0 * limit / REWARD_ANGLE_SCALE_RAD + 0.01 * 2.0 + 0.05 * 8.0
    base = (-abs(info["theta"] - info["theta_ref"]) / REWARD_ANGLE_SCALE_RAD
            - 0.01 * 2.0)  # full actions, held since the first step: no chatter term
    assert rewards[-1] == pytest.approx(base - steps_left * worst, rel=1e-12)
    assert min(rewards[:-1]) > -worst  # no penalty before: an in-range step costs less
    # staying in range from this step to the end would have returned more than -worst a
    # step, whatever the actions: terminating is never the better choice
    assert rewards[-1] < -steps_left * worst


def test_step_before_reset_raises_reset_needed():
    with pytest.raises(ResetNeeded):
        PAMJointEnv().step(np.zeros(2))


# --- what a step reports ------------------------------------------------------------------
def test_info_reward_and_observation_are_as_documented():
    env = PAMJointEnv(reference="sine_1hz", fidelity="ideal")
    _, info = env.reset(seed=0)
    assert tuple(info) == INFO_KEYS
    obs, reward, _, _, info = env.step(np.array([0.5, -2.0], np.float32))
    assert (info["voltage1"], info["voltage2"]) == (1.25, -2.5)  # clipped, times u_max
    assert info["spool_voltage1"] == 1.25  # ideal: no lag
    assert info["t"] == 0.001
    m = decode_joint(obs)
    assert m.theta_meas == pytest.approx(info["theta"], rel=1e-6)  # ideal: exact readings
    assert m.p1_meas == pytest.approx(info["pressure1"] - 101300.0, rel=1e-6)
    assert (m.u1_prev, m.u2_prev) == (0.5, -1.0)
    assert obs[OBS_THETA_REF] == np.float32(info["theta_ref"] / 2.0)
    expected = (-abs(info["theta"] - info["theta_ref"]) / REWARD_ANGLE_SCALE_RAD
                - 0.01 * (0.25 + 1.0) - 0.05 * (0.25 + 1.0))
    assert reward == pytest.approx(expected, rel=1e-12)
    assert obs[OBS_THETA_MEAS] == np.float32(info["theta"] / 2.0)


# --- bad input ----------------------------------------------------------------------------
@pytest.mark.parametrize("action, error, match", [
    (np.zeros(1), ValueError, "shape"),
    (np.zeros(3), ValueError, "shape"),
    (np.zeros((2, 1)), ValueError, "shape"),
    (0.5, ValueError, "shape"),
    ("up", TypeError, "not a real number"),
    ([True, False], TypeError, "not a real number"),
    (None, TypeError, "not a real number"),
    (np.array([np.nan, 0.0]), ValueError, "not finite"),
    ([0.0, math.inf], ValueError, "not finite"),
])
def test_a_bad_action_is_refused_and_changes_nothing(action, error, match):
    env = PAMJointEnv()
    env.reset(seed=0)
    before = env._sim.copy()
    with pytest.raises(error, match=match):
        env.step(action)
    np.testing.assert_array_equal(env._sim[:11], before[:11])
    env.step([0.1, -0.1])  # lists are fine, and the env goes on


@pytest.mark.parametrize("kwargs, match", [
    ({"fidelity": "rig"}, "unknown joint fidelity"),
    ({"params": {"q": 1.0}}, "unknown joint parameter"),
    ({"params": {"r": 0.05}}, "contraction range"),
    ({"params": 3}, "must be a pam_gym.joint.JointParams"),
    ({"randomize": "yes"}, "randomize"),
    ({"render_mode": "human"}, "render_mode"),
    ({"reference": "nope"}, "unknown reference"),
    ({"reference": hold(0.7, 1.0)}, "outside"),
    ({"control_hz": 0.0}, "control_hz"),
    ({"co_contraction_pa": 900e3}, "co_contraction_pa"),
    ({"co_contraction_pa": "200"}, "co_contraction_pa"),
    ({"reward_weights": (0.1,)}, "reward_weights"),
    ({"random_max_rest_s": 0.0}, "random_max_rest_s"),
    ({"randomize": JointRandomization(pulley_radius_mm=(18.0, 30.0))}, "Narrow that range"),
    ({"randomize": JointRandomization(link_mass_kg=(0.1, 8.0))}, "holding theta"),
])
def test_bad_arguments_raise_value_error_saying_what_is_wrong(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PAMJointEnv(**kwargs)


def test_a_muscle_randomisation_of_what_the_joint_lacks_is_refused():
    with pytest.raises(ValueError, match="position_noise_um"):
        JointRandomization(muscle=DomainRandomization(payload_kg=None, stiffness_n_per_mm=None))


def test_bad_seeds_and_options_are_refused():
    env = PAMJointEnv()
    with pytest.raises(TypeError):
        env.reset(seed=1.5)
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset(options={"speed": 1})
    with pytest.raises(ValueError, match="unknown reference"):
        env.reset(options={"reference": "nope"})


# --- params and rendering -------------------------------------------------------------------
def test_params_take_a_joint_overrides_or_a_muscle_preset():
    assert PAMJointEnv(params={"m": 0.5}).joint.m == 0.5
    assert PAMJointEnv(params=JointParams(b_j=0.02)).joint.b_j == 0.02
    env = PAMJointEnv(params="geometry_fixed")
    assert env.joint.muscle == JointParams(muscle="geometry_fixed").muscle


def test_rgb_array_render_is_a_uint8_frame_of_the_documented_shape():
    env = PAMJointEnv(render_mode="rgb_array", reference="sine_1hz")
    env.reset(seed=0)
    for _ in range(30):
        env.step(np.array([0.2, -0.2]))
    frame = env.render()
    assert frame.shape == FRAME_SHAPE == (400, 720, 3) and frame.dtype == np.uint8
    assert frame.std() > 10  # a picture, not a blank
    env.close()


def test_render_without_mode_warns_and_returns_none():
    env = PAMJointEnv()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None
