"""The traditional SMC on PAM-Joint-v0 (controllers/joint_smc.py): its third-order model,
its branch solve through the differential drive, its observer, tracking, seeds, bad input."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import pam_gym  # noqa: F401  (registers the envs)
from pam_gym import controllers
from pam_gym.controllers.joint_smc import (
    G_FLOOR,
    JointObserver,
    JointSMC,
    joint_third_order_model,
    solve_differential,
)
from pam_gym.eval.experiments import EXPERIMENTS
from pam_gym.eval.metrics import ss_error_mm
from pam_gym.joint import CO_CONTRACTION_PA, JointParams, holding_pressures
from pam_gym.joint_dynamics import joint_derivative
from pam_gym.joint_lab import JointLabConfig
from pam_gym.joint_observation import JOINT_OBS_SIZE, SCALE_PULLEY_M
from pam_gym.references import hold

JOINT = JointParams()
P, Q = JOINT.muscle.as_array(), JOINT.as_array()
PATM = JOINT.muscle.Patm
#: lab fidelity with every reading exact (the spool lag kept: the observer models it)
NOISELESS = JointLabConfig.lab().replace(angle_noise_rad=0.0, angle_quantum_rad=0.0,
                                         pressure_noise_pa=0.0, pressure_quantum_pa=0.0)


def _alpha(th: float, om: float, p1: float, p2: float) -> float:
    return joint_derivative(th, om, p1, p2, 0.0, 0.0, P, Q)[1]


def _jerk_along_flow(th, om, p1, p2, u1, u2, h=1e-7):
    """theta''' = d/dt of the plant's own theta'' along its own flow (central difference
    of :func:`joint_derivative`), and theta''."""
    d = joint_derivative(th, om, p1, p2, u1, u2, P, Q)
    up = _alpha(th + h * d[0], om + h * d[1], p1 + h * d[2], p2 + h * d[3])
    down = _alpha(th - h * d[0], om - h * d[1], p1 - h * d[2], p2 - h * d[3])
    return (up - down) / (2 * h), d[1]


# --- the third-order model ---------------------------------------------------------------
@pytest.mark.parametrize(("th", "om", "pg1", "pg2"), [
    (0.3, 1.5, 150e3, 60e3), (-0.4, -2.0, 40e3, 170e3), (0.6, -0.5, 250e3, 20e3)])
def test_f_and_g_match_the_derivative_of_the_joints_own_right_hand_side(
        th: float, om: float, pg1: float, pg2: float) -> None:
    p1, p2 = pg1 + PATM, pg2 + PATM
    j0, alpha = _jerk_along_flow(th, om, p1, p2, 0.0, 0.0)
    f, g1f, g1v, g2f, g2v = joint_third_order_model(th, om, alpha, p1, p2, P, Q)
    assert f == pytest.approx(j0, rel=1e-6)
    for du, g1, g2 in ((0.5, g1f, g2f), (-0.5, g1v, g2v)):  # each valve on each branch
        j1, _ = _jerk_along_flow(th, om, p1, p2, du, 0.0)
        assert (j1 - j0) / du == pytest.approx(g1, rel=1e-6)  # + g1 u1
        j2, _ = _jerk_along_flow(th, om, p1, p2, 0.0, du)
        assert -(j2 - j0) / du == pytest.approx(g2, rel=1e-6)  # - g2 u2
    assert min(g1f, g1v, g2f, g2v) > 0.0


def test_input_gain_at_rest_at_theta_zero_is_the_hand_computed_figure() -> None:
    """At theta = 0 at rest, 100 kPa gauge in each muscle (the env's start at 200 kPa):
    g_fill = r A R T Kav Psi(Ps, P) / (J V) = 0.02 m x 1.8382e-3 m^2 x 0.168327 (R T Kav)
    x 614.32 (Psi) / (6.85e-3 kg m^2 x 9.7905e-5 m^3) = 5669 rad/s^3 per V (113 m/s^3 per
    V of cable at the pulley, against the rig's 4314); the vent branch's Psi(P, Patm) =
    280.23 gives 2586. Both muscles alike, and f = 0 at rest."""
    pg1, pg2 = holding_pressures(JOINT, 0.0, CO_CONTRACTION_PA)
    assert pg1 == pytest.approx(100e3) and pg2 == pytest.approx(100e3)
    f, g1f, g1v, g2f, g2v = joint_third_order_model(0.0, 0.0, 0.0, pg1 + PATM, pg2 + PATM,
                                                    P, Q)
    hand_fill = 0.02 * 1.8382258e-3 * 287.1 * 293.15 * 2e-6 * 614.3239 / (6.85e-3 * 9.790546e-5)
    hand_vent = hand_fill * 280.22526 / 614.3239
    assert hand_fill == pytest.approx(5668.7, rel=1e-4)
    assert g1f == pytest.approx(hand_fill, rel=1e-6) and g2f == g1f
    assert g1v == pytest.approx(hand_vent, rel=1e-6) and g2v == g1v
    assert f == 0.0


def _drive_response(u: float, u_c: float, g: tuple[float, float, float, float]) -> float:
    """theta''' of the openings u_c +- u: g1(o1) o1 - g2(o2) o2 (eq 13's branch of each)."""
    o1, o2 = u_c + u, u_c - u
    g1 = g[0] if o1 >= 0.0 else g[1]
    g2 = g[2] if o2 >= 0.0 else g[3]
    return g1 * o1 - g2 * o2


@pytest.mark.parametrize("u_c", [0.0, 0.4, -0.7])
@pytest.mark.parametrize("demand", [-9000.0, -800.0, -1.0, 0.0, 150.0, 2500.0, 12000.0])
def test_the_differential_solve_takes_the_branch_of_u_c_plus_minus_u(demand: float,
                                                                      u_c: float) -> None:
    g = (5668.7, 2585.8, 4361.2, 2646.6)  # fill / vent of muscle 1, of muscle 2
    u, g_sum = solve_differential(demand, u_c, *g)
    # the solution reproduces the demand with the branches its own openings take
    assert _drive_response(u, u_c, g) == pytest.approx(demand, abs=1e-9 * max(1.0, abs(demand)))
    o1, o2 = u_c + u, u_c - u
    assert g_sum == (g[0] if o1 >= 0 else g[1]) + (g[2] if o2 >= 0 else g[3]) or (
        min(abs(o1), abs(o2)) < 1e-12)
    # and G is increasing: a larger demand gives a larger u
    u_more, _ = solve_differential(demand + 100.0, u_c, *g)
    assert u_more > u


def test_the_differential_solve_floors_the_input_gains() -> None:
    u, g_sum = solve_differential(100.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert g_sum == 2 * G_FLOOR and u == pytest.approx(100.0 / (2 * G_FLOOR))


# --- the observer --------------------------------------------------------------------------
def _observer() -> JointObserver:
    return JointObserver(JOINT, 1e-3, 5e-3, 5.0, 1e-3, 5.7e-5, 300.0, 109.0, CO_CONTRACTION_PA)


def test_observer_starts_at_rest_on_its_first_reading_and_its_error_map_is_stable() -> None:
    obs = _observer()
    pg1, pg2 = holding_pressures(JOINT, 0.3, CO_CONTRACTION_PA)
    th, om, al, d = obs.correct([0.3], [pg1 + PATM], [pg2 + PATM])
    assert (th[0], om[0]) == (0.3, 0.0)
    assert al[0] == pytest.approx(0.0, abs=1e-9) and d[0] == pytest.approx(0.0, abs=1e-9)
    assert obs.gain.shape == (5, 3) and np.all(np.isfinite(obs.gain))
    # open loop the predictor has eigenvalues on the unit circle (each chamber's air
    # under a closed valve, the constant d); the correction pulls all inside
    a, h = obs.transition, obs.measurement
    assert np.abs(np.linalg.eigvals(a)).max() == pytest.approx(1.0, abs=1e-6)
    assert np.abs(np.linalg.eigvals(a @ (np.eye(5) - obs.gain @ h))).max() < 0.999


def _closed_loop(ctrl, steps: int, reference="sine_0.5hz", seed: int = 0, kick=None,
                 **env_kw):
    env = gym.make("PAM-Joint-v0", reference=reference, **env_kw)
    obs, info = env.reset(seed=seed)
    ctrl.reset(dt_s=env.unwrapped.dt, observation_space=env.observation_space,
               action_space=env.action_space)
    rows = []
    for k in range(steps):
        action = ctrl.act(obs)
        if kick is not None and k == 10:
            kick(ctrl.observer.z)
        obs, _, terminated, _, info = env.step(action)
        assert not terminated
        z = ctrl.observer.z[0]
        # the estimate after the correction of step k + 1 is judged against info at k + 1;
        # here: the prediction for the new sample against the true new state
        rows.append((info["t"], info["theta"], info["theta_dot"], info["theta_ref"],
                     z[0], z[1], z[4], action[0], action[1]))
    env.close()
    return np.array(rows)


def test_observer_converges_on_a_noiseless_run() -> None:
    """Noiseless readings (spool lag kept), sine_0.5hz under smc_joint. Unkicked, the
    observer's prediction of the true angle stays within 1e-7 rad and d (the torque the
    nominal model misses: none here) within 1e-5 N m. Knocked off by 2 mrad and 0.1 rad/s
    at step 10, it is back within 1e-6 rad and 1e-4 rad/s after 0.3 s (measured 1.2e-7
    rad, 3.5e-5 rad/s), and the torque error the kick caused (0.079 N m at most) has
    shrunk a hundredfold by 0.6 s."""
    r = _closed_loop(controllers.make("smc_joint"), 600, fidelity=NOISELESS)
    assert np.abs(r[:, 4] - r[:, 1]).max() < 1e-7 and np.abs(r[:, 6]).max() < 1e-5

    def kick(z):
        z[0, 0] += 2e-3
        z[0, 1] += 0.1

    r = _closed_loop(controllers.make("smc_joint"), 600, kick=kick, fidelity=NOISELESS)
    t, th, om, th_est, om_est, d = r[:, 0], r[:, 1], r[:, 2], r[:, 4], r[:, 5], r[:, 6]
    assert np.abs(th_est - th)[10] > 1e-3  # the kick is seen
    late = t > 0.3
    assert np.abs(th_est - th)[late].max() < 1e-6
    assert np.abs(om_est - om)[late].max() < 1e-4
    assert np.abs(d[-1]) < 1e-2 * np.abs(d).max()


def test_the_torque_bias_absorbs_the_nominal_models_weight_error() -> None:
    """The plant's link is 0.4 kg, the nominal joint's 0.3 kg; held at 0.3 rad (noiseless),
    d settles on the missing weight, -(0.1 kg) g l sin(0.3) = -0.04347 N m, within 0.1 %
    (measured 6e-6 relative), and the angle is held within 1e-6 rad (measured 2.7e-8)."""
    r = _closed_loop(controllers.make("smc_joint"), 2000, reference=hold(0.3, 3.0),
                     fidelity=NOISELESS, params={"m": 0.4})
    missing = -0.1 * 9.80665 * 0.15 * math.sin(0.3)
    assert r[-1, 6] == pytest.approx(missing, rel=1e-3)
    assert np.abs(r[1000:, 1] - 0.3).max() < 1e-6


# --- tracking -----------------------------------------------------------------------------
def test_smc_joint_holds_the_mapped_step() -> None:
    """The mapped step experiment (6 s, lab fidelity, seed 0): the steady-state error of
    the true angle over Table 4's window (5.0 .. 5.5 s), measured 0.00091 mm of cable;
    the bound is 0.003 mm (about one encoder code, 1.92 um; pid_joint's is 0.0010 mm)."""
    r = _closed_loop(controllers.make("smc_joint"), 6000, reference="step")
    exp = EXPERIMENTS["step"]
    ss = ss_error_mm(r[:, 0], (r[:, 1] - r[:, 3]) * SCALE_PULLEY_M, exp.ss_windows_s)
    assert ss < 0.003


def test_smc_joint_tracks_the_mapped_half_hertz_sine_without_termination() -> None:
    """3 s of sine_0.5hz (lab, seed 0): max |theta - theta_D| over 1..3 s, measured
    0.0012 mm of cable; bound 0.005 mm (pid_joint's 0.0297 mm, pismc_joint's 0.269 mm)."""
    r = _closed_loop(controllers.make("smc_joint"), 3000)
    err_mm = np.abs(r[r[:, 0] >= 1.0 - 1e-9, 1] - r[r[:, 0] >= 1.0 - 1e-9, 3]).max() * 20.0
    assert err_mm < 0.005


def test_same_seed_same_numbers() -> None:
    a = _closed_loop(controllers.make("smc_joint"), 500, reference="sine_1hz", seed=7)
    b = _closed_loop(controllers.make("smc_joint"), 500, reference="sine_1hz", seed=7)
    np.testing.assert_array_equal(a, b)
    c = _closed_loop(controllers.make("smc_joint"), 500, reference="sine_1hz", seed=8)
    assert not np.array_equal(a[:, 7:], c[:, 7:])


def test_nominal_model_is_its_own() -> None:
    light = controllers.make("smc_joint")
    heavy = controllers.make("smc_joint", nominal_params={"m": 0.5})
    assert light.nominal_params.m == 0.3 and heavy.nominal_params.m == 0.5
    a = _closed_loop(light, 300)
    b = _closed_loop(heavy, 300)
    assert not np.array_equal(a[:, 7:], b[:, 7:])


# --- the controller's contract ------------------------------------------------------------
def test_smc_joint_is_registered_and_reports_its_gains_and_internals() -> None:
    assert "smc_joint" in controllers.available()
    ctrl = controllers.make("smc_joint", lam=60.0, sum_setpoint_pa=250e3)
    assert isinstance(ctrl, JointSMC)
    assert ctrl.gains["lam"] == 60.0 and ctrl.gains["sum_setpoint_pa"] == 250e3
    env = gym.make("PAM-Joint-v0")
    assert ctrl.last == {}
    ctrl.reset(dt_s=1e-3, observation_space=env.observation_space,
               action_space=env.action_space)
    obs, _ = env.reset(seed=0)
    a = ctrl.act(obs)
    assert a.shape == (2,) and a.dtype == np.float32
    last = ctrl.last
    assert {"e", "s", "f", "g", "u", "u_c", "u1", "u2", "p_sum"} <= set(last)
    assert last["u1"][0] - last["u2"][0] == pytest.approx(2 * last["u"][0], abs=1e-12)


@pytest.mark.parametrize(("overrides", "match"), [
    ({"lam": -1.0}, "lam = -1.0 must be finite and > 0"),
    ({"k_switch": -5.0}, "k_switch = -5.0 must be finite and >= 0"),
    ({"phi": 0.0}, "phi = 0.0 must be finite and > 0"),
    ({"valve_bandwidth_hz": 0.0}, "valve_bandwidth_hz = 0.0 must be > 0"),
    ({"observer_pressure_std_pa": math.nan}, "observer_pressure_std_pa = nan"),
    ({"sum_kp_v_per_pa": -1e-5}, "sum_kp_v_per_pa = -1e-05 must be finite and >= 0"),
    ({"lamda": 80.0}, "unknown gain.*lamda.*the drive's sum_setpoint_pa"),
    ({"nominal_params": {"r": -0.02}}, "joint parameter r = -0.02 must be finite and > 0"),
    ({"nominal_params": {"radius": 0.02}}, "unknown joint parameter.*radius"),
])
def test_bad_arguments_are_refused_naming_the_value(overrides: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        controllers.make("smc_joint", **overrides)


def test_bad_resets_and_observations_are_refused() -> None:
    ctrl = controllers.make("smc_joint")
    env = gym.make("PAM-Joint-v0")
    spaces = {"observation_space": env.observation_space, "action_space": env.action_space}
    with pytest.raises(RuntimeError, match="call reset"):
        ctrl.act(np.zeros(JOINT_OBS_SIZE, np.float32))
    with pytest.raises(ValueError, match="u_max_v = 0.0 must be finite and > 0"):
        ctrl.reset(dt_s=1e-3, u_max_v=0.0, **spaces)
    with pytest.raises(ValueError, match="dt_s = -1.0 must be finite and > 0"):
        ctrl.reset(dt_s=-1.0, **spaces)
    rig = gym.make("PAM-Track-v0")
    with pytest.raises(ValueError, match="PAM-Joint-v0's action space, a Box of shape"):
        ctrl.reset(dt_s=1e-3, observation_space=rig.observation_space,
                   action_space=rig.action_space)
    ctrl.reset(dt_s=1e-3, **spaces)
    with pytest.raises(ValueError, match="shape \\(11,\\) expected, got \\(9,\\)"):
        ctrl.act(np.zeros(9, np.float32))
    with pytest.raises(TypeError, match="float32"):
        ctrl.act(np.zeros(JOINT_OBS_SIZE, np.int64))
    with pytest.raises(ValueError, match="shape \\(1, 11\\)"):
        ctrl.act_batch(np.zeros((2, JOINT_OBS_SIZE), np.float32))
