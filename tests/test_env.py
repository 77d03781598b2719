"""PAM-Track-v0, the scalar env: the contract of its docstring, held by tests."""

from __future__ import annotations

import math
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.error import ResetNeeded
from hypothesis import given, settings
from hypothesis import strategies as st

import pam_gym.registration
from pam_gym import kernel
from pam_gym.dynamics import advance, equilibrium_pressure, substeps_for
from pam_gym.env import PAMTrackEnv
from pam_gym.errors import SimulationError
from pam_gym.kernel import INFO_KEYS
from pam_gym.observation import OBS_SCALES, reward
from pam_gym.params import preset
from pam_gym.references import PAPER_OFFSET_M, hold, make_reference, sine

pam_gym.registration.register_envs()

ENV_ID = "PAM-Track-v0"


def _run(env: gym.Env, actions: np.ndarray, seed: int | None = 0):
    """Reset (with seed) and step through ``actions``: stacked obs, rewards, info values."""
    obs, info = env.reset(seed=seed)
    all_obs, rewards, infos = [obs], [], [[info[k] for k in INFO_KEYS]]
    for a in actions:
        obs, r, terminated, truncated, info = env.step(a)
        all_obs.append(obs)
        rewards.append(r)
        infos.append([info[k] for k in INFO_KEYS])
        if terminated or truncated:
            break
    return np.array(all_obs), np.array(rewards), np.array(infos)


def _actions(n: int, seed: int = 1) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-1.0, 1.0, (n, 1)).astype(np.float32)


# --- API conformance ------------------------------------------------------------------
@pytest.mark.parametrize(
    "kwargs", [{}, {"reference": "sine_1hz", "fidelity": "ideal"}, {"randomize": True},
               {"fidelity": "rig", "randomize": True}]
)
def test_gymnasium_env_checker_passes_without_warnings(kwargs):
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env = gym.make(ENV_ID, **kwargs)
        check_env(env.unwrapped)


def test_stable_baselines3_env_checker_passes_without_warnings():
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(gym.make(ENV_ID).unwrapped, warn=True)


def test_make_accepts_module_prefixed_id_and_adds_no_time_limit():
    env = gym.make("pam_gym:PAM-Track-v0", reference="step")
    assert isinstance(env.unwrapped, PAMTrackEnv)
    assert env.spec.max_episode_steps is None
    wrapper = env
    while wrapper is not wrapper.unwrapped:
        assert not isinstance(wrapper, gym.wrappers.TimeLimit)
        wrapper = wrapper.env


def test_spaces_are_the_documented_boxes():
    env = PAMTrackEnv()
    assert env.action_space == gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    assert env.observation_space.shape == (9,)
    assert env.observation_space.dtype == np.float32
    np.testing.assert_array_equal(
        env.observation_space.high, [2, 2, 2, 5, 20, 200, 100, 100, 1]
    )


def test_step_before_reset_raises_reset_needed():
    with pytest.raises(ResetNeeded):
        PAMTrackEnv().step(np.zeros(1, np.float32))


# --- determinism ----------------------------------------------------------------------
def test_same_seed_reproduces_an_episode_bit_for_bit_across_noise_refills():
    actions = _actions(kernel.NOISE_BLOCK + 150)  # crosses one refill of the noise block
    env = PAMTrackEnv(randomize=True)
    first = _run(env, actions, seed=7)
    second = _run(env, actions, seed=7)
    other = _run(PAMTrackEnv(randomize=True), actions, seed=8)
    for a, b in zip(first, second, strict=True):
        assert np.array_equal(a, b)
    assert not np.array_equal(first[0][: len(other[0])], other[0][: len(first[0])])


def test_reset_without_seed_draws_a_new_random_reference():
    env = PAMTrackEnv()
    env.reset(seed=3)
    refs = [env.reference]
    for _ in range(3):
        env.reset()
        refs.append(env.reference)
    assert len({r.coefs.tobytes() + r.sines.tobytes() + r.breaks.tobytes() for r in refs}) == 4
    env.reset(seed=3)
    assert np.array_equal(env.reference.coefs, refs[0].coefs)


def test_reset_option_switches_the_reference_and_keeps_it_for_later_resets():
    env = PAMTrackEnv(reference="sine_1hz", fidelity="ideal")
    env.reset(seed=0)
    assert env.reference.name == "sine_1hz"
    _, info = env.reset(options={"reference": "step"})
    assert env.reference.name == "step"
    assert info["x_ref"] == pytest.approx(PAPER_OFFSET_M)
    env.reset()
    assert env.reference.name == "step"
    custom = hold(20e-3, 0.1, name="custom")
    env.reset(options={"reference": custom})
    assert env.reference is custom


def test_unknown_reset_option_is_refused():
    with pytest.raises(ValueError, match="reset option"):
        PAMTrackEnv().reset(seed=0, options={"x_init": 0.0})


# --- starting state, measurements, info -----------------------------------------------
@pytest.mark.parametrize("ref_id", ["sine_0.5hz", "poly7", "step"])
def test_reset_starts_at_rest_in_static_equilibrium_at_the_reference_start(ref_id):
    env = PAMTrackEnv(reference=ref_id, fidelity="ideal")
    obs, info = env.reset(seed=0)
    p = preset().as_array()
    x0 = make_reference(ref_id)(0.0)[0]
    assert info["x"] == x0 == info["x_ref"]
    assert info["x_dot"] == 0.0 and info["voltage"] == 0.0 and info["t"] == 0.0
    assert info["pressure"] == equilibrium_pressure(x0, p)
    assert obs[0] == obs[2]  # x_meas == x_ref exactly under ideal fidelity
    assert obs[6] == 0.0 and obs[7] == 0.0 and obs[8] == 0.0
    # At rest with the valve closed it stays put (static equilibrium).
    _, _, _, _, info = env.step(np.zeros(1, np.float32))
    assert abs(info["x"] - x0) < 1e-9 and abs(info["x_dot"]) < 1e-6


def test_ideal_fidelity_measures_the_true_state_exactly():
    env = PAMTrackEnv(reference="sine_1hz", fidelity="ideal")
    obs, info = env.reset(seed=0)
    x_prev = info["x"]
    for a in _actions(50):
        obs, _, _, _, info = env.step(a)
        expected = np.array(
            [
                info["x"],
                info["pressure"] - preset().Patm,
                info["x_ref"],
                *make_reference("sine_1hz")(info["t"])[1:],
                info["x"] - info["x_ref"],
                (info["x"] - x_prev) / 1e-3,
                float(a[0]),
            ]
        ) / OBS_SCALES
        np.testing.assert_array_equal(obs, expected.astype(np.float32))
        x_prev = info["x"]


def test_lab_fidelity_readings_are_quantised_and_noisy():
    env = PAMTrackEnv(reference="sine_1hz")
    lab = env.lab
    obs, info = env.reset(seed=0)
    errors = []
    for a in _actions(200):
        obs, _, _, _, info = env.step(a)
        x_meas = float(np.float64(obs[0]) * 0.04)
        codes = x_meas / lab.position_quantum_m
        assert abs(codes - round(codes)) < 1e-3  # a whole number of DAQ codes
        errors.append(x_meas - info["x"])
    errors = np.array(errors)
    assert np.std(errors) > 1e-6 and np.max(np.abs(errors)) < 20e-6


def test_info_has_the_documented_keys_and_si_values():
    env = PAMTrackEnv(reference="sine_1hz", control_hz=500.0)
    p = preset()
    _, info = env.reset(seed=0)
    assert tuple(info) == INFO_KEYS
    for k, a in enumerate(_actions(20), start=1):
        _, _, _, _, info = env.step(a)
        assert tuple(info) == INFO_KEYS
        assert info["t"] == k / 500.0
        assert info["voltage"] == float(a[0]) * 2.5
        assert p.Patm <= info["pressure"] <= p.Ps
        assert info["x_ref"] == make_reference("sine_1hz")(info["t"])[0]
        assert all(isinstance(v, float) for v in info.values())


def test_reward_uses_the_true_contraction_and_the_reference_at_the_new_time():
    env = PAMTrackEnv(reference="sine_1hz")
    env.reset(seed=0)
    a_prev = 0.0
    for a in _actions(30):
        _, r, _, _, info = env.step(a)
        assert r == reward(info["x"], info["x_ref"], float(a[0]), a_prev, 0.01, 0.05)
        a_prev = float(a[0])


def test_one_step_at_100_hz_is_twenty_half_millisecond_substeps_of_the_shared_physics():
    env = PAMTrackEnv(reference="step", fidelity="ideal", control_hz=100.0)
    _, info = env.reset(seed=0)
    assert substeps_for(0.01) == (20, 0.01 / 20)
    state = np.array([info["x"], 0.0, info["pressure"], 0.0])
    a = np.array([0.6], np.float32)
    advance(state, float(a[0]) * 2.5, 0.01 / 20, 20, 0.0, preset().as_array())
    _, _, _, _, info = env.step(a)
    assert [info["x"], info["x_dot"], info["pressure"]] == state[:3].tolist()
    assert info["t"] == 0.01


# --- episode end ----------------------------------------------------------------------
@pytest.mark.parametrize(
    ("ref_id", "control_hz", "steps"),
    [
        ("sine_1hz", 1000.0, 6000),
        ("sine_1hz", 100.0, 600),
        ("sine_0.5hz", 100.0, 1000),
        ("poly7", 100.0, 1050),
        ("poly7_rest", 100.0, 2550),
        ("step", 1000.0, 6000),
    ],
)
def test_episode_truncates_at_the_end_of_the_paper_reference(ref_id, control_hz, steps):
    env = PAMTrackEnv(reference=ref_id, fidelity="ideal", control_hz=control_hz)
    env.reset(seed=0)
    a = np.zeros(1, np.float32)
    for k in range(1, steps + 1):
        _, _, terminated, truncated, info = env.step(a)
        assert not terminated
        assert truncated == (k == steps)
    assert info["t"] == pytest.approx(make_reference(ref_id).duration_s)


def test_random_references_last_random_duration_s():
    env = PAMTrackEnv(random_duration_s=0.25)
    env.reset(seed=0)
    truncated, k = False, 0
    while not truncated:
        _, _, _, truncated, _ = env.step(np.zeros(1, np.float32))
        k += 1
    assert k == 250


def test_leaving_the_physical_range_terminates_a_soft_plant_driven_hard():
    # k = 1.5 N/mm: the supply can contract this plant beyond 60 mm.
    env = PAMTrackEnv(reference="step", fidelity="ideal", params={"k": 1500.0})
    env.reset(seed=0)
    for _ in range(5000):
        _, _, terminated, truncated, info = env.step(np.ones(1, np.float32))
        if terminated:
            break
    assert terminated and not truncated
    assert info["x"] > kernel.X_MAX_M


def test_a_state_below_minus_5_mm_terminates():
    env = PAMTrackEnv(reference="step", fidelity="ideal")
    env.reset(seed=0)
    env._sim[kernel.X] = -6e-3
    _, _, terminated, _, info = env.step(np.zeros(1, np.float32))
    assert terminated and info["x"] < kernel.X_MIN_M


def test_a_non_finite_state_raises_simulation_error_with_state_and_command():
    env = PAMTrackEnv(reference="step")
    env.reset(seed=0)
    env._sim[kernel.V] = math.nan
    with pytest.raises(SimulationError, match=r"v = nan m/s.*command u = 1\.25 V"):
        env.step(np.array([0.5], np.float32))
    with pytest.raises(ResetNeeded):
        env.step(np.zeros(1, np.float32))
    obs, _ = env.reset(seed=0)
    assert np.all(np.isfinite(obs))
    assert issubclass(SimulationError, RuntimeError)


# --- actions --------------------------------------------------------------------------
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_action_raises_value_error_naming_it(bad):
    env = PAMTrackEnv(reference="step")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=f"action = {bad!r} is not finite"):
        env.step(np.array([bad], np.float32))
    _, _, _, _, info = env.step(np.zeros(1, np.float32))  # nothing was changed
    assert info["t"] == 1e-3


@pytest.mark.parametrize(("action", "volts", "u_prev"), [(7.0, 2.5, 1.0), (-3.0, -2.5, -1.0)])
def test_out_of_range_action_is_clipped_to_the_valve_range(action, volts, u_prev):
    env = PAMTrackEnv(reference="step")
    env.reset(seed=0)
    obs, _, _, _, info = env.step(np.array([action], np.float32))
    assert info["voltage"] == volts
    assert obs[8] == u_prev


def test_action_accepts_lists_and_refuses_wrong_sizes():
    env = PAMTrackEnv(reference="step")
    env.reset(seed=0)
    _, _, _, _, info = env.step([0.2])
    assert info["voltage"] == pytest.approx(0.5)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(2, np.float32))


# --- bad arguments --------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"reference": "sine_2hz"}, "unknown reference"),
        ({"reference": 3}, "reference must be"),
        ({"reference": sine(0.1, 0.01, 1.0, 1.0)}, "outside the physical range"),
        ({"fidelity": "perfect"}, "unknown fidelity"),
        ({"params": {"mass": 1.0}}, "unknown plant parameter"),
        ({"params": "paper_as_printed"}, "cannot be simulated"),
        ({"params": {"M": -1.0}}, "parameter M"),
        ({"control_hz": 0.0}, "control_hz"),
        ({"control_hz": -5.0}, "control_hz"),
        ({"control_hz": 20000.0}, "control_hz"),
        ({"control_hz": math.nan}, "control_hz"),
        ({"control_hz": "fast"}, "control_hz"),
        ({"reward_weights": (-1.0, 0.0)}, "w_u"),
        ({"reward_weights": 0.1}, "reward_weights"),
        ({"random_duration_s": 0.0}, "random_duration_s"),
        ({"randomize": "yes"}, "randomize"),
        ({"render_mode": "ansi"}, "render_mode"),
    ],
)
def test_bad_arguments_raise_value_error_saying_what_is_wrong(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PAMTrackEnv(**kwargs)


# --- rendering ------------------------------------------------------------------------
def test_rgb_array_render_is_a_uint8_picture_of_the_rig():
    env = PAMTrackEnv(reference="sine_1hz", render_mode="rgb_array")
    env.reset(seed=0)
    for a in _actions(30):
        env.step(a)
    frame = env.render()
    assert frame.shape == (400, 720, 3) and frame.dtype == np.uint8
    assert frame.min() < 50 and frame.max() > 200  # not blank
    env.close()


def test_render_without_mode_warns_and_returns_none():
    env = PAMTrackEnv()
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


def test_frames_meet_what_record_video_needs():
    env = gym.make(ENV_ID, reference="step", render_mode="rgb_array")
    assert env.metadata["render_fps"] == 50
    env.reset(seed=0)
    frames = [env.render()]
    for _ in range(3):
        env.step(np.zeros(1, np.float32))
        frames.append(env.render())
    assert all(f.shape == (400, 720, 3) and f.dtype == np.uint8 for f in frames)
    assert not np.array_equal(frames[0], frames[-1])  # the clock in the title moved
    env.close()


def test_record_video_writes_an_mp4(tmp_path):
    pytest.importorskip("moviepy", reason="RecordVideo needs moviepy (gymnasium[other])")
    env = gym.make(ENV_ID, reference="step", render_mode="rgb_array", control_hz=100.0)
    video = gym.wrappers.RecordVideo(env, str(tmp_path / "videos"),
                                     episode_trigger=lambda e: e == 0, disable_logger=True)
    video.reset(seed=0)
    for _ in range(10):
        video.step(np.zeros(1, np.float32))
    video.close()
    assert list((tmp_path / "videos").glob("*.mp4"))


def test_human_render_mode_draws_without_error():
    import matplotlib

    matplotlib.use("Agg")
    env = PAMTrackEnv(reference="step", render_mode="human", control_hz=100.0)
    env.reset(seed=0)
    for _ in range(3):
        env.step(np.zeros(1, np.float32))
    assert env.render() is None
    env.close()


# --- property: any action sequence keeps the plant physical ----------------------------
@settings(max_examples=25, deadline=None)
@given(
    actions=st.lists(st.floats(-1.0, 1.0, width=32), min_size=1, max_size=300),
    overrides=st.sampled_from(
        [{}, {"M": 1.35}, {"k": 7600.0}, {"Ps": 491.3e3}, {"Cf": 0.28, "mu": 15.1e-3},
         {"T": 283.0, "Cf": 0.68}]
    ),
    seed=st.integers(0, 2**16),
)
def test_any_action_sequence_keeps_pressure_between_atmosphere_and_supply(
    actions, overrides, seed
):
    env = PAMTrackEnv(params=overrides)
    p = env.params
    obs, info = env.reset(seed=seed)
    for a in actions:
        assert np.all(np.isfinite(obs))
        assert all(math.isfinite(v) for v in info.values())
        assert p.Patm <= info["pressure"] <= p.Ps
        assert env.observation_space.contains(obs)
        obs, r, terminated, truncated, info = env.step(np.array([a], np.float32))
        assert math.isfinite(r)
        if terminated or truncated:
            break
    assert p.Patm <= info["pressure"] <= p.Ps


# --- the kernel's layout: sim slots, info fields, status bits ------------------------
def test_info_keys_are_the_documented_ones_and_read_report_follows_info_slots():
    assert INFO_KEYS == ("t", "x", "x_dot", "pressure", "x_ref", "voltage",
                         "spool_voltage")  # the manual
    sim = np.arange(kernel.N_SIM, dtype=np.float64) * 1.5 + 0.25
    reward_value, info = kernel.read_report(sim)
    assert tuple(info) == INFO_KEYS
    assert info == {key: sim[slot] for key, slot in kernel.INFO_SLOTS.items()}
    assert reward_value == sim[kernel.REWARD]
    assert kernel.REPORT_SLOTS == (*kernel.INFO_SLOTS.values(), kernel.REWARD)


def test_the_sim_slots_are_distinct_and_the_state_of_advance_is_contiguous():
    names = ("TIME X V P U_SPOOL X_REF VOLTAGE REWARD DT H N_SUB SPOOL_HALF POS_STD POS_Q "
             "PR_STD PR_Q W_U W_DU N_STEPS STEP NOISE_I X_MEAS_PREV ACTION_PREV PRE_X PRE_V "
             "PRE_P PRE_U RATE SEGMENT SUBSTEPS RIG_ON VALVE_CMD LAT_Q0 LAT_Q1 T_GAS F_H1 F_H2 "
             "F_H3 F_H4 F_FRIC LINE_STAGES RING_POS SPOOL_STATE ERR_INT").split()
    slots = [getattr(kernel, name) for name in names]
    slots += range(kernel.RIG_Q, kernel.RIG_Q + kernel.N_Q)  # the packed rig
    slots += range(kernel.RING, kernel.RING + kernel.DELAY_RING_SLOTS)  # the delay ring
    assert sorted(slots) == list(range(kernel.N_SIM))
    assert [kernel.X, kernel.V, kernel.P, kernel.U_SPOOL] == list(range(kernel.X, kernel.X + 4))


def test_status_bits_are_distinct_and_needs_handling_is_every_bit_but_the_end():
    bits = [kernel.TERMINATED, kernel.TRUNCATED, kernel.NOISE_EXHAUSTED, kernel.BAD_ACTION,
            kernel.NONFINITE]
    assert all(b > 0 and b & (b - 1) == 0 for b in bits) and len(set(bits)) == len(bits)
    assert kernel.NEEDS_HANDLING == sum(bits) - kernel.TERMINATED - kernel.TRUNCATED
