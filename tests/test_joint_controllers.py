"""The classical controllers on PAM-Joint-v0: the differential drive, pismc_joint, pid_joint
(controllers/joint_drive.py, controllers/joint_position.py), smc_joint's batches
(controllers/joint_smc.py; its own tests: tests/test_joint_smc.py) and the compute-time command
(controllers/joint_speed.py)."""

from __future__ import annotations

import dataclasses

import gymnasium as gym
import numpy as np
import pytest

import pam_gym  # noqa: F401  (registers the envs)
from pam_gym import controllers
from pam_gym.controllers import joint_speed
from pam_gym.controllers.base import NonFiniteCommandError
from pam_gym.controllers.joint_drive import (
    DRIVE_COLUMNS,
    DRIVE_LAST,
    DriveGains,
    drive_constants,
    drive_step,
)
from pam_gym.controllers.pismc import PISMC
from pam_gym.joint import CO_CONTRACTION_PA
from pam_gym.joint_observation import (
    JOINT_OBS_INDEX,
    JOINT_OBS_SCALES,
    JOINT_OBS_SIZE,
    SCALE_PULLEY_M,
)
from pam_gym.observation import OBS_BOUNDS, OBS_INDEX, OBS_SCALES, OBS_SIZE
from pam_gym.references import hold

JOINT_NAMES = ("pismc_joint", "pid_joint", "smc_joint")
P_ATM = 101325.0
U_MAX = 2.5


def _joint_obs(p1_pa: float, p2_pa: float) -> np.ndarray:
    obs = np.zeros((1, JOINT_OBS_SIZE), np.float32)
    obs[0, JOINT_OBS_INDEX["p1_meas"]] = p1_pa / JOINT_OBS_SCALES[JOINT_OBS_INDEX["p1_meas"]]
    obs[0, JOINT_OBS_INDEX["p2_meas"]] = p2_pa / JOINT_OBS_SCALES[JOINT_OBS_INDEX["p2_meas"]]
    return obs


def _drive_once(obs: np.ndarray, u_v: float, gains: DriveGains | None = None):
    gains = DriveGains() if gains is None else gains
    st = np.zeros((obs.shape[0], DRIVE_COLUMNS + len(DRIVE_LAST)))
    out = np.zeros((obs.shape[0], 2), np.float32)
    bad = drive_step(obs, np.full(obs.shape[0], u_v), st, drive_constants(gains, 1e-3, U_MAX),
                     out)
    last = {k: st[:, DRIVE_COLUMNS + j] for j, k in enumerate(DRIVE_LAST)}
    return bad, out, last


# --- the drive's algebra ---------------------------------------------------------------
@pytest.mark.parametrize("u_v", [0.0, 0.3, -0.7])
@pytest.mark.parametrize("p_sum", [150e3, 200e3, 230e3])
def test_drive_applies_the_command_differentially_around_the_pressure_sum_command(
        u_v: float, p_sum: float) -> None:
    bad, out, last = _drive_once(_joint_obs(0.4 * p_sum, 0.6 * p_sum), u_v)
    assert bad == 0
    u1, u2, u_c = last["u1"][0], last["u2"][0], last["u_c"][0]
    assert abs(u_c) < U_MAX  # unclipped here
    assert u1 - u2 == pytest.approx(2.0 * u_v, abs=1e-12)
    assert u1 + u2 == pytest.approx(2.0 * u_c, abs=1e-12)
    assert out[0, 0] == np.float32(u1 / U_MAX) and out[0, 1] == np.float32(u2 / U_MAX)
    # u_c = -kp (P1 + P2 - S) - ki (P1 + P2 - S) dt on the first sample
    g = DriveGains()
    err = last["p_sum"][0] - CO_CONTRACTION_PA
    assert last["p_sum_error"][0] == err
    assert u_c == pytest.approx(-(g.sum_kp_v_per_pa * err + g.sum_ki_v_per_pa_s * err * 1e-3))
    assert np.sign(u_c) == -np.sign(err) or err == 0.0


def test_drive_clips_each_valve_to_its_range() -> None:
    # a low pressure sum asks u_c > 0; with u = 2 V valve 1 saturates, valve 2 does not
    bad, out, last = _drive_once(_joint_obs(10e3, 10e3), 2.0,
                                 DriveGains(sum_kp_v_per_pa=1e-5))
    assert bad == 0
    assert last["u_c"][0] == pytest.approx(1.8 + 0.018)  # kp and ki terms of 180 kPa
    assert last["u1"][0] == U_MAX and out[0, 0] == 1.0
    assert last["u2"][0] == pytest.approx(-0.182)
    assert out[0, 1] == np.float32(last["u2"][0] / U_MAX)
    # a huge sum error clips u_c itself, and then both valves
    _, out, last = _drive_once(_joint_obs(600e3, 600e3), -3.0)
    assert last["u_c"][0] == -U_MAX
    assert last["u1"][0] == -U_MAX and out[0, 0] == -1.0  # clip(-2.5 - 3)
    assert last["u2"][0] == pytest.approx(0.5)  # clip(-2.5 + 3)


def test_drive_marks_a_non_finite_command() -> None:
    bad, out, _ = _drive_once(np.vstack([_joint_obs(1e5, 1e5)] * 2), np.nan)
    assert bad == 2 and np.isnan(out).all()


# --- the pressure-sum loop on the env --------------------------------------------------
def test_pressure_sum_loop_settles_the_sum_to_the_set_point_holding_still() -> None:
    """From a start at 150 kPa, the loop (defaults, u = 0) brings the TRUE gauge sum to
    the 200 kPa set point: measured within 0.144 kPa over 1..2 s (seed 0), the link held
    at theta = 0 exactly (both valves get the same command on a symmetric joint)."""
    env = gym.make("PAM-Joint-v0", reference=hold(0.0, 3.0), co_contraction_pa=150e3)
    obs, info = env.reset(seed=0)
    gains = DriveGains()
    st = np.zeros((1, DRIVE_COLUMNS + len(DRIVE_LAST)))
    k = drive_constants(gains, env.unwrapped.dt, U_MAX)
    out = np.zeros((1, 2), np.float32)
    sums, thetas = [], []
    for _ in range(2000):
        drive_step(obs[None], np.zeros(1), st, k, out)
        obs, _, terminated, _, info = env.step(out[0])
        assert not terminated
        sums.append(info["pressure1"] + info["pressure2"] - 2 * P_ATM)
        thetas.append(info["theta"])
    sums = np.array(sums)
    assert sums[0] < 160e3
    assert np.abs(sums[1000:] - gains.sum_setpoint_pa).max() < 1e3
    assert np.abs(thetas).max() < 1e-9


# --- tracking ---------------------------------------------------------------------------
def _track(name: str, steps: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    env = gym.make("PAM-Joint-v0", reference="sine_0.5hz")
    ctrl = controllers.make(name)
    obs, info = env.reset(seed=seed)
    ctrl.reset(dt_s=env.unwrapped.dt, observation_space=env.observation_space,
               action_space=env.action_space)
    t, e = [], []
    for _ in range(steps):
        obs, _, terminated, _, info = env.step(ctrl.act(obs))
        assert not terminated
        t.append(info["t"])
        e.append(info["theta"] - info["theta_ref"])
    return np.array(t), np.array(e)


@pytest.mark.parametrize(("name", "bound_mm"), [("pismc_joint", 0.30), ("pid_joint", 0.035)])
def test_joint_laws_track_the_mapped_half_hertz_sine(name: str, bound_mm: float) -> None:
    """3 s of sine_0.5hz mapped onto the joint, seed 0: max |theta - theta_D| over 1..3 s,
    in mm of cable at the 20 mm pulley, measured 0.269 mm (pismc_joint) and 0.0297 mm
    (pid_joint); the bounds sit a little above."""
    t, e = _track(name, 3000)
    err_mm = np.abs(e[t >= 1.0 - 1e-9]).max() * SCALE_PULLEY_M * 1e3
    assert err_mm < bound_mm


def test_pismc_joint_runs_the_rigs_pismc_on_the_angle_carried_through_r() -> None:
    """The law's command is PISMC's own on the rig observation x = r theta (not a copy)."""
    env = gym.make("PAM-Joint-v0", reference="sine_1hz")
    obs, _ = env.reset(seed=3)
    ctrl = controllers.make("pismc_joint", kp=1.1)
    rig = PISMC(kp=1.1)
    rig_obs = gym.spaces.Box(-OBS_BOUNDS, OBS_BOUNDS, dtype=np.float32)
    ctrl.reset(dt_s=1e-3, observation_space=env.observation_space, action_space=env.action_space)
    rig.reset(dt_s=1e-3, observation_space=rig_obs,
              action_space=gym.spaces.Box(-1.0, 1.0, (1,), np.float32))
    pairs = (("x_meas", "theta_meas"), ("x_ref", "theta_ref"), ("v_ref", "omega_ref"),
             ("a_ref", "alpha_ref"), ("j_ref", "jerk_ref"))
    for _ in range(200):
        action = ctrl.act(obs)
        x = np.zeros(OBS_SIZE)
        for t_name, j_name in pairs:
            j = JOINT_OBS_INDEX[j_name]
            x[OBS_INDEX[t_name]] = (np.float64(obs[j]) * (JOINT_OBS_SCALES[j] * SCALE_PULLEY_M
                                                          / OBS_SCALES[OBS_INDEX[t_name]]))
        rig.act(x)
        assert ctrl.last["u"][0] == rig.last["u"][0]
        u1, u2 = ctrl.last["u1"][0], ctrl.last["u2"][0]
        if max(abs(u1), abs(u2)) < U_MAX:
            assert u1 - u2 == pytest.approx(2 * rig.last["u"][0], abs=1e-12)
        obs, *_ = env.step(action)


# --- batches ------------------------------------------------------------------------------
@pytest.mark.parametrize("name", JOINT_NAMES)
def test_scalar_act_equals_the_batched_act_bit_for_bit(name: str) -> None:
    n, steps = 3, 300
    venv = gym.make_vec("PAM-Joint-v0", num_envs=n, vectorization_mode="vector_entry_point",
                        reference="sine_1hz")
    batch = controllers.make(name)
    batch.reset_batch(n, dt_s=1e-3, observation_space=venv.single_observation_space,
                      action_space=venv.single_action_space)
    obs, _ = venv.reset(seed=5)
    seen, acts = [], []
    for _ in range(steps):
        a = batch.act_batch(obs)
        assert a.shape == (n, 2) and a.dtype == np.float32
        seen.append(obs.copy())
        acts.append(a)
        obs, *_ = venv.step(a)
    venv.close()
    seen_a, acts_a = np.array(seen), np.array(acts)
    for i in range(n):
        one = controllers.make(name)
        one.reset(dt_s=1e-3, observation_space=venv.single_observation_space,
                  action_space=venv.single_action_space)
        alone = np.array([one.act(o) for o in seen_a[:, i]])
        assert alone.shape == (steps, 2)
        np.testing.assert_array_equal(alone, acts_a[:, i])
    assert not np.array_equal(acts_a[:, 0], acts_a[:, 1])  # the rows did differ


# --- bad input ----------------------------------------------------------------------------
@pytest.mark.parametrize(("overrides", "match"), [
    ({"sum_kp_v_per_pa": -1e-5}, "sum_kp_v_per_pa = -1e-05 must be finite and >= 0"),
    ({"sum_setpoint_pa": 0.0}, "sum_setpoint_pa = 0.0 must be finite and > 0"),
    ({"sum_kp_v_per_pa": 0.0, "sum_ki_v_per_pa_s": 0.0}, "switches the pressure-sum loop off"),
    ({"pulley_radius_m": float("nan")}, "pulley_radius_m = nan must be finite"),
    ({"lam": -1.0}, "lam = -1.0 must be finite and > 0"),
    ({"kp_typo": 1.0}, "unknown gain.*kp_typo.*the drive's sum_setpoint_pa"),
])
def test_bad_gains_are_refused(overrides: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        controllers.make("pismc_joint", **overrides)


def test_bad_pid_gain_is_refused() -> None:
    with pytest.raises(ValueError, match="kd = -1.0 must be finite and >= 0"):
        controllers.make("pid_joint", kd=-1.0)


def test_the_rigs_spaces_and_bad_observations_are_refused() -> None:
    ctrl = controllers.make("pid_joint")
    with pytest.raises(RuntimeError, match="call reset"):
        ctrl.act(np.zeros(JOINT_OBS_SIZE, np.float32))
    rig_obs = gym.spaces.Box(-OBS_BOUNDS, OBS_BOUNDS, dtype=np.float32)
    with pytest.raises(ValueError, match="PAM-Joint-v0's action space, a Box of shape \\(2,\\)"):
        ctrl.reset(dt_s=1e-3, observation_space=rig_obs,
                   action_space=gym.spaces.Box(-1.0, 1.0, (1,), np.float32))
    env = gym.make("PAM-Joint-v0")
    with pytest.raises(ValueError, match="PAM-Joint-v0 observation, a Box of shape \\(11,\\)"):
        ctrl.reset(dt_s=1e-3, observation_space=rig_obs, action_space=env.action_space)
    ctrl.reset(dt_s=1e-3, observation_space=env.observation_space, action_space=env.action_space)
    with pytest.raises(ValueError, match="shape \\(11,\\) expected"):
        ctrl.act(np.zeros(9, np.float32))
    with pytest.raises(TypeError, match="float32"):
        ctrl.act(np.zeros(JOINT_OBS_SIZE, np.int64))
    with pytest.raises(ValueError, match="shape \\(1, 11\\)"):
        ctrl.act_batch(np.zeros((2, JOINT_OBS_SIZE), np.float32))


def test_a_non_finite_command_names_the_joint_and_carries_both_actions() -> None:
    env = gym.make("PAM-Joint-v0")
    ctrl = controllers.make("pid_joint")
    ctrl.reset_batch(2, dt_s=1e-3, observation_space=env.observation_space,
                     action_space=env.action_space)
    obs = np.zeros((2, JOINT_OBS_SIZE), np.float32)
    obs[1, JOINT_OBS_INDEX["theta_meas"]] = np.nan
    with pytest.raises(NonFiniteCommandError, match="joint 1; 1 of 2 failed") as info:
        ctrl.act_batch(obs)
    assert info.value.actions.shape == (2, 2)
    assert list(info.value.rigs) == [1] and np.isfinite(info.value.actions[0]).all()


def test_gains_lists_the_laws_the_drives_and_the_carrys() -> None:
    g = controllers.make("pismc_joint", kp=0.9, sum_setpoint_pa=250e3).gains
    assert g["kp"] == 0.9 and g["sum_setpoint_pa"] == 250e3
    assert g["pulley_radius_m"] == SCALE_PULLEY_M
    assert {f.name for f in dataclasses.fields(DriveGains)} <= set(g)


# --- the compute-time command ------------------------------------------------------------
def test_joint_speed_refuses_a_rig_controller_an_unknown_name_and_bad_counts(capsys) -> None:
    with pytest.raises(SystemExit) as err:
        joint_speed.main(["--controllers", "pismc", "--steps", "5", "--repeats", "1"])
    assert err.value.code == 2
    assert "controller 'pismc' on PAM-Joint-v0" in capsys.readouterr().err
    with pytest.raises(SystemExit) as err:
        joint_speed.main(["--controllers", "nope"])
    assert err.value.code == 2
    assert "unknown controller(s) nope; valid names:" in capsys.readouterr().err
    for flag in ("--repeats", "--steps"):
        with pytest.raises(SystemExit):
            joint_speed.main([flag, "0"])
        assert f"{flag} 0 must be >= 1" in capsys.readouterr().err
    with pytest.raises(ValueError, match="steps = 20001 must be in"):
        joint_speed.joint_observations("pid_joint", 20001)


def test_joint_speed_replays_what_each_controller_saw_and_prints_both_ratios(capsys) -> None:
    obs, (obs_space, act_space) = joint_speed.joint_observations("pid_joint", 50)
    assert obs.shape == (50, JOINT_OBS_SIZE) and obs.dtype == np.float32
    assert obs_space.shape == (JOINT_OBS_SIZE,) and act_space.shape == (2,)
    assert joint_speed.main(["--controllers", "pismc_joint", "smc_joint", "--steps", "20",
                             "--repeats", "1"]) == 0
    out = capsys.readouterr().out.splitlines()
    rows = {line[:18].strip(): [float(v) for v in line[18:].split()] for line in out[2:]}
    assert list(rows) == ["pismc (rig)", "smc (rig)", "pid (rig)", "pismc_joint", "smc_joint"]
    assert rows["smc (rig)"][1] == 1.0 and rows["smc_joint"][2] == 1.0
    for us, to_rig, to_joint in rows.values():
        assert us > 0 and to_rig == pytest.approx(us / rows["smc (rig)"][0], rel=0.02)
        assert to_joint == pytest.approx(us / rows["smc_joint"][0], rel=0.02)
