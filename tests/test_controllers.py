"""Controllers: the registry, the filters, PISMC's eqs 18/24/25 by hand, the SMC's model
against eq 16, gain validation, the action contract and closed-loop tracking."""

from __future__ import annotations

import importlib.metadata
import math
import sys

import gymnasium as gym
import numpy as np
import pytest

from pam_gym import controllers
from pam_gym.controllers import registry
from pam_gym.controllers.filters import BackwardDifference, Integrator, LowPass
from pam_gym.controllers.pismc import PISMC, sat
from pam_gym.controllers.smc import ModelObserver, third_order_model
from pam_gym.dynamics import advance, derivative, equilibrium_pressure, substeps_for
from pam_gym.muscle import acceleration
from pam_gym.observation import OBS_BOUNDS, OBS_SIZE, decode, fill_observation
from pam_gym.params import preset
from pam_gym.references import PAPER_OFFSET_M, step

DT = 1e-3
OBS_SPACE = gym.spaces.Box(-OBS_BOUNDS, OBS_BOUNDS, dtype=np.float32)
ACT_SPACE = gym.spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
BUILT_IN = ["pid", "pismc", "pismc_unsquared", "smc"]
TRACKERS = ["pid", "pismc", "smc"]
P_ATM = 101.3e3


def _obs(x, pg, x_ref, v_ref=0.0, a_ref=0.0, j_ref=0.0, v_meas=0.0, u_prev=0.0):
    out = np.zeros(OBS_SIZE, dtype=np.float32)
    fill_observation(out, x, pg, x_ref, v_ref, a_ref, j_ref, v_meas, u_prev)
    return out


def _reset(ctrl, dt_s=DT):
    ctrl.reset(dt_s=dt_s, observation_space=OBS_SPACE, action_space=ACT_SPACE)
    return ctrl


def _sequence(n=40, seed=0):
    """A plausible observation sequence near mid-stroke (slowly moving, noisy)."""
    rng = np.random.default_rng(seed)
    p = preset().as_array()
    seq = []
    for k in range(n):
        t = k * DT
        x_ref = 0.015 + 0.002 * math.sin(2 * math.pi * t)
        x = x_ref + 1e-4 * rng.standard_normal()
        pg = equilibrium_pressure(x, p) - P_ATM + 300.0 * rng.standard_normal()
        w = 2 * math.pi
        seq.append(_obs(x, pg, x_ref, 0.002 * w * math.cos(w * t),
                        -0.002 * w * w * math.sin(w * t), -0.002 * w**3 * math.cos(w * t)))
    return seq


# --- registry ------------------------------------------------------------------------
def test_available_lists_the_built_in_controllers_sorted() -> None:
    names = controllers.available()
    assert names == sorted(names)
    assert set(BUILT_IN) <= set(names)


@pytest.mark.parametrize("name", BUILT_IN)
def test_make_builds_a_controller_following_the_protocol(name: str) -> None:
    ctrl = controllers.make(name)
    assert isinstance(ctrl, controllers.Controller)
    assert ctrl.name == name


def test_unknown_name_lists_the_valid_ones() -> None:
    with pytest.raises(ValueError, match="unknown controller 'nope'.*pismc.*smc"):
        controllers.make("nope")


def test_bad_override_lists_the_valid_gains() -> None:
    with pytest.raises(ValueError, match="unknown gain.*kp_typo.*valid gains.*lpf_cutoff_hz"):
        controllers.make("pismc", kp_typo=1.0)


def test_overrides_reach_the_gains() -> None:
    assert controllers.make("pismc", kp=2.0).gains.kp == 2.0
    assert controllers.make("pismc_unsquared").gains.square_lambda is False
    smc = controllers.make("smc", nominal_params={"M": 0.9})
    assert smc.nominal_params.M == 0.9


class _Constant:
    name = "constant"

    def __init__(self, volts: float = 0.0) -> None:
        self.volts = volts

    def reset(self, *, dt_s, observation_space, action_space, u_max_v=2.5) -> None:
        self.u_max_v = u_max_v

    def act(self, obs):
        return np.array([self.volts / self.u_max_v], dtype=np.float32)


def test_third_party_registration_by_decorator() -> None:
    controllers.register("test_constant")(_Constant)
    try:
        assert "test_constant" in controllers.available()
        ctrl = _reset(controllers.make("test_constant", volts=1.25))
        assert ctrl.act(np.zeros(OBS_SIZE))[0] == pytest.approx(0.5)
        with pytest.raises(ValueError, match="already registered"):
            controllers.register("test_constant")(PISMC)
        with pytest.raises(ValueError, match="bad override.*valid gains: volts"):
            controllers.make("test_constant", amps=1.0)
    finally:
        controllers.unregister("test_constant")


def test_lazy_registration_imports_only_on_make(tmp_path, monkeypatch) -> None:
    (tmp_path / "lazy_ctrl_mod.py").write_text(
        "from pam_gym.controllers.pid import PID\n\ndef make_it(**kw):\n    return PID(**kw)\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    controllers.register_lazy("test_lazy", "lazy_ctrl_mod:make_it")
    try:
        assert "test_lazy" in controllers.available()
        assert "lazy_ctrl_mod" not in sys.modules
        ctrl = controllers.make("test_lazy", kp=10.0)
        assert "lazy_ctrl_mod" in sys.modules
        assert ctrl.gains.kp == 10.0
    finally:
        controllers.unregister("test_lazy")
        sys.modules.pop("lazy_ctrl_mod", None)
    with pytest.raises(ValueError, match="module:attr"):
        controllers.register_lazy("test_bad", "no_colon_here")
    controllers.register_lazy("test_missing", "no_such_module_xyz:f")
    try:
        with pytest.raises(ImportError, match="no_such_module_xyz"):
            controllers.make("test_missing")
    finally:
        controllers.unregister("test_missing")


def test_entry_points_are_discovered_lazily(monkeypatch) -> None:
    ep = importlib.metadata.EntryPoint(
        name="test_ep_pid", value="pam_gym.controllers.pid:PID", group=registry.ENTRY_POINT_GROUP
    )
    calls = []

    def fake_entry_points(*, group):
        calls.append(group)
        return [ep] if group == registry.ENTRY_POINT_GROUP else []

    monkeypatch.setattr(registry.importlib.metadata, "entry_points", fake_entry_points)
    monkeypatch.setattr(registry, "_entry_points_loaded", False)
    try:
        assert "test_ep_pid" in controllers.available()
        assert calls == [registry.ENTRY_POINT_GROUP]
        assert controllers.make("test_ep_pid").name == "pid"
    finally:
        controllers.unregister("test_ep_pid")


# --- filters -------------------------------------------------------------------------
def test_lowpass_step_response_matches_closed_form() -> None:
    lpf = LowPass(100.0, DT)
    lpf.reset(0.0)
    omega = math.tan(math.pi * 100.0 * DT)
    c0, c1 = omega / (1 + omega), (1 - omega) / (1 + omega)
    got = [lpf(np.ones(1))[0] for _ in range(30)]
    expected = [1.0 - (1.0 - c0) * c1**k for k in range(30)]
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-14)


def test_lowpass_gain_is_minus_3_db_at_the_cutoff_and_1_at_dc() -> None:
    lpf = LowPass(100.0, DT)
    z = np.exp(1j * 2 * math.pi * 100.0 * DT)
    h = lpf.c0 * (1 + 1 / z) / (1 - lpf.c1 / z)
    assert abs(h) == pytest.approx(1 / math.sqrt(2), rel=1e-12)
    assert 2 * lpf.c0 / (1 - lpf.c1) == pytest.approx(1.0)


def test_lowpass_starts_at_rest_on_its_first_input_and_refuses_cutoff_above_nyquist() -> None:
    lpf = LowPass(100.0, DT)
    assert lpf(np.array([0.015]))[0] == 0.015
    assert lpf(np.array([0.015]))[0] == pytest.approx(0.015)
    with pytest.raises(ValueError, match="Nyquist"):
        LowPass(600.0, DT)


def test_backward_difference_of_a_ramp_is_its_slope() -> None:
    diff = BackwardDifference(DT)
    got = [diff(np.array([0.3 * k * DT]))[0] for k in range(5)]
    assert got[0] == 0.0
    np.testing.assert_allclose(got[1:], 0.3, rtol=1e-9)


def test_integrator_integrates_clamps_and_holds() -> None:
    integ = Integrator(DT, lo=-1.0, hi=0.005)
    got = [integ.step(np.array([2.0]))[0] for _ in range(5)]
    np.testing.assert_allclose(got, [0.002, 0.004, 0.005, 0.005, 0.005])
    assert integ.step(np.array([-1.0]), hold=True)[0] == 0.005
    assert integ.peek(np.array([-1.0]))[0] == pytest.approx(0.004)
    assert integ.step(np.array([0.0]), hold=True)[0] == 0.005  # peek took no step


def test_each_signal_of_an_array_filter_is_the_filter_run_alone() -> None:
    rng = np.random.default_rng(0)
    u = rng.standard_normal((50, 4))
    hold = rng.random((50, 4)) < 0.3
    batch = (LowPass(100.0, DT, n=4), BackwardDifference(DT, n=4), Integrator(DT, n=4))
    batch[0].reset(np.array([0.0, 1.0, -1.0, 0.5]))
    got = np.array([[batch[0](r), batch[1](r), batch[2].step(r, hold=h)]
                    for r, h in zip(u, hold, strict=True)])
    for i, initial in enumerate([0.0, 1.0, -1.0, 0.5]):
        alone = (LowPass(100.0, DT), BackwardDifference(DT), Integrator(DT))
        alone[0].reset(initial)
        want = np.array([[alone[0](r[i:i + 1])[0], alone[1](r[i:i + 1])[0],
                          alone[2].step(r[i:i + 1], hold=h[i:i + 1])[0]]
                         for r, h in zip(u, hold, strict=True)])
        np.testing.assert_array_equal(got[:, :, i], want)


def test_array_filters_refuse_inputs_of_the_wrong_shape_or_type() -> None:
    lpf = LowPass(100.0, DT, n=3)
    with pytest.raises(ValueError, match=r"n = 3 signals.*shape \(3,\).*got shape \(2,\)"):
        lpf(np.zeros(2))
    with pytest.raises(ValueError, match=r"got shape \(\)"):
        LowPass(100.0, DT)(0.5)
    with pytest.raises(TypeError, match="real numbers"):
        lpf(np.array(["a", "b", "c"]))
    with pytest.raises(TypeError, match="hold must be True/False"):
        Integrator(DT, n=3).step(np.zeros(3), hold=np.zeros(3))
    with pytest.raises(ValueError, match=">= 1"):
        BackwardDifference(DT, n=0)
    with pytest.raises(TypeError, match="integer"):
        Integrator(DT, n=2.0)


# --- PISMC by hand -------------------------------------------------------------------
def _pismc_by_hand(seq, l2, phi=0.025, eta=0.05, kp=1.3, ki=0.125, g=1e-3, u_max=2.5):
    """Eqs 18, 24, 25 written out for a short sequence (no filter objects)."""
    omega = math.tan(math.pi * 100.0 * DT)
    c0, c1 = omega / (1 + omega), (1 - omega) / (1 + omega)
    out = []
    xf_prev = vf_prev = x_prev = None
    ie = integral = 0.0
    for obs in seq:
        m = decode(obs)
        xf = m.x_meas if xf_prev is None else c1 * xf_prev + c0 * (m.x_meas + x_prev)
        vf = 0.0 if xf_prev is None else (xf - xf_prev) / DT
        af = 0.0 if vf_prev is None else (vf - vf_prev) / DT
        e, de, dde = xf - m.x_ref, vf - m.v_ref, af - m.a_ref
        ie += e * DT
        s = dde + 3 * l2 * de + 3 * l2**2 * e + l2**3 * ie  # eq 18
        u_smc = m.j_ref - 3 * l2 * dde - 3 * l2**2 * de - l2**3 * e - eta * abs(s) * sat(s / phi)
        trial = g * (kp * u_smc + ki * (integral + u_smc * DT))
        if not (abs(trial) > u_max and trial * u_smc > 0):
            integral += u_smc * DT
        u = min(max(g * (kp * u_smc + ki * integral), -u_max), u_max)  # eq 25
        out.append((s, u_smc, u))
        xf_prev, vf_prev, x_prev = xf, vf, m.x_meas
    return out


SEQ3 = [
    _obs(15.000e-3, 82e3, 15.0005e-3, 1e-3, 0.1, 2.0),
    _obs(15.001e-3, 82e3, 15.0015e-3, 1e-3, 0.1, 2.0),
    _obs(15.003e-3, 82e3, 15.0025e-3, 1e-3, 0.1, 2.0),
]


@pytest.mark.parametrize(("name", "l2"), [("pismc", 100.0), ("pismc_unsquared", 10.0)])
def test_pismc_surface_and_law_match_a_hand_computation(name: str, l2: float) -> None:
    ctrl = _reset(controllers.make(name))
    expected = _pismc_by_hand(SEQ3, l2)
    for obs, (s, u_smc, u) in zip(SEQ3, expected, strict=True):
        a = ctrl.act(obs)
        assert ctrl.last["s"][0] == pytest.approx(s, rel=1e-9)
        assert ctrl.last["u_smc"][0] == pytest.approx(u_smc, rel=1e-9)
        assert ctrl.last["u"][0] == pytest.approx(u, rel=1e-9)
        assert a[0] == pytest.approx(np.float32(u / 2.5))
    assert abs(expected[-1][2]) < 2.5  # the hand case is unsaturated


def test_pismc_anti_windup_holds_the_pi_integral_while_saturated() -> None:
    ctrl = _reset(controllers.make("pismc"))
    for _ in range(50):  # 10 mm below the reference: u_smc ~ +1e4 m/s^3, u clips at 2.5 V
        a = ctrl.act(_obs(10e-3, 50e3, 20e-3))
        assert a[0] == 1.0
        assert ctrl.last["integral"][0] == 0.0  # the PI integral never moved


def test_unsquared_ablation_differs_from_pismc() -> None:
    seq = _sequence()
    sq, unsq = _reset(controllers.make("pismc")), _reset(controllers.make("pismc_unsquared"))
    a = np.array([sq.act(o)[0] for o in seq])
    b = np.array([unsq.act(o)[0] for o in seq])
    assert np.abs(a - b).max() > 1e-3


# --- SMC's model against eq 16 -------------------------------------------------------
def _jerk_along_flow(x, v, pressure, u, p, h=1e-7):
    """x''' = d/dt of eq 4's acceleration along the flow of eq 16 (central difference)."""
    dx, dv, dp = derivative(x, v, pressure, u, p)
    up = acceleration(x + h * dx, v + h * dv, pressure + h * dp, p)
    down = acceleration(x - h * dx, v - h * dv, pressure - h * dp, p)
    return (up - down) / (2 * h), dv


@pytest.mark.parametrize(("x", "v", "pg"), [(PAPER_OFFSET_M, 0.03, 90e3), (5e-3, -0.05, 30e3)])
def test_smc_f_and_g_match_the_derivative_of_eq_16(x: float, v: float, pg: float) -> None:
    p = preset().as_array()
    pressure = P_ATM + pg
    j0, a = _jerk_along_flow(x, v, pressure, 0.0, p)
    f, g_fill, g_vent = third_order_model(x, v, a, pressure, p)
    assert f == pytest.approx(j0, rel=1e-6)
    for du, g in ((0.5, g_fill), (-0.5, g_vent)):  # g = d x''' / d u on each valve branch
        j1, _ = _jerk_along_flow(x, v, pressure, du, p)
        assert (j1 - j0) / du == pytest.approx(g, rel=1e-6)
    assert g_fill > 0 and g_vent > 0


def test_smc_input_gain_at_mid_stroke_is_the_nominal_g0() -> None:
    p = preset().as_array()
    x = PAPER_OFFSET_M
    _, g_fill, _ = third_order_model(x, 0.0, 0.0, equilibrium_pressure(x, p), p)
    assert g_fill == pytest.approx(4314.0, rel=2e-3)  # docs/model.md, check figures


def test_smc_observer_starts_at_rest_on_its_first_reading() -> None:
    p = preset().as_array()
    obs = ModelObserver(p, DT, 1e-4, 5.0, 0.05, 4.5e-6, 300.0, 109.0)
    x = PAPER_OFFSET_M
    pressure = equilibrium_pressure(x, p)
    xe, ve, ae, d = obs.correct(np.array([x]), np.array([pressure]))
    assert (xe[0], ve[0]) == (x, 0.0) and ae[0] == pytest.approx(0.0, abs=1e-9)
    assert d[0] == pytest.approx(0.0, abs=1e-9)
    assert obs.gain.shape == (4, 2) and np.all(np.isfinite(obs.gain))


def _observer_transition(p: np.ndarray) -> np.ndarray:
    """The observer's one-period map of [x, v, P, d] at mid-stroke rest, valve closed,
    linearised by central differences of the plant integrator itself (advance), not of
    the observer's own code; 4 x 4."""
    n_sub, h = substeps_for(DT, p)
    mass = preset().M

    def one_period(z: np.ndarray) -> np.ndarray:
        s = np.array([z[0], z[1], z[2], 0.0])
        assert advance(s, 0.0, h, n_sub, 0.0, p, z[3] / mass)
        return np.array([s[0], s[1], s[2], z[3]])

    x0 = PAPER_OFFSET_M
    z0 = np.array([x0, 0.0, equilibrium_pressure(x0, p), 0.0])
    jac = np.zeros((4, 4))
    for i, eps in enumerate((3e-7, 3e-6, 3.0, 3e-3)):  # m, m/s, Pa, N
        up, down = z0.copy(), z0.copy()
        up[i] += eps
        down[i] -= eps
        jac[:, i] = (one_period(up) - one_period(down)) / (2.0 * eps)
    return jac


def test_smc_observer_error_dynamics_have_eigenvalues_inside_the_unit_circle() -> None:
    # Predict-correct: the a-priori error obeys e[k+1] = A (I - L H) e[k]. Open loop, A
    # has two eigenvalues on the unit circle (x under a closed valve, the constant d):
    # the observer is what makes the error decay. Moduli 0.073, 0.939 (twice), 0.984.
    p = preset().as_array()
    obs = ModelObserver(p, DT, 1e-4, 5.0, 0.05, 4.5e-6, 300.0, 109.0)
    a = _observer_transition(p)
    h = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    assert np.abs(np.linalg.eigvals(a)).max() == pytest.approx(1.0, abs=1e-6)
    moduli = np.sort(np.abs(np.linalg.eigvals(a @ (np.eye(4) - obs.gain @ h))))
    assert moduli.max() < 1.0
    assert moduli == pytest.approx([0.073, 0.939, 0.939, 0.984], abs=2e-3)


def test_smc_observer_error_decays_at_the_rate_its_eigenvalues_give() -> None:
    # The nonlinear observer, 0.1 mm and 1 mm/s off on a rig at rest: once the fast
    # modes are gone its force-bias error shrinks by rho^200 over 200 samples, rho the
    # spectral radius of A (I - L H) (within 5 %).
    p = preset().as_array()
    obs = ModelObserver(p, DT, 1e-4, 5.0, 0.05, 4.5e-6, 300.0, 109.0)
    h = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
    rho = np.abs(np.linalg.eigvals(_observer_transition(p) @ (np.eye(4) - obs.gain @ h))).max()
    x0 = np.array([PAPER_OFFSET_M])
    p0 = np.array([equilibrium_pressure(PAPER_OFFSET_M, p)])
    obs.correct(x0, p0)
    obs.predict(np.zeros(1))
    obs.z[0, 0] += 1e-4
    obs.z[0, 1] += 1e-3
    bias = {}
    for k in range(1, 401):
        d = obs.correct(x0, p0)[3]
        obs.predict(np.zeros(1))
        bias[k] = d[0]
    assert abs(bias[400]) < 1e-2 * abs(bias[10])
    assert bias[400] / bias[200] == pytest.approx(rho**200, rel=0.05)


def test_smc_nominal_model_is_its_own() -> None:
    light, heavy = controllers.make("smc"), controllers.make("smc", nominal_params={"M": 0.9})
    assert light.nominal_params.M == 0.45 and heavy.nominal_params.M == 0.9
    seq = _sequence()
    _reset(light), _reset(heavy)
    a = np.array([light.act(o)[0] for o in seq])
    b = np.array([heavy.act(o)[0] for o in seq])
    assert not np.array_equal(a, b)


# --- gains and the action contract ---------------------------------------------------
@pytest.mark.parametrize(
    ("name", "gain", "value"),
    [
        ("pismc", "phi", -1.0),
        ("pismc", "eta", math.nan),
        ("pismc", "kp", math.inf),
        ("pismc", "lpf_cutoff_hz", 0.0),
        ("pismc", "gain_v_per_m_s3", 0.0),
        ("pismc", "square_lambda", "yes"),
        ("smc", "lam", 0.0),
        ("smc", "k_switch", -1.0),
        ("smc", "valve_bandwidth_hz", 0.0),
        ("pid", "kp", -1.0),
        ("pid", "derivative_cutoff_hz", math.nan),
        ("pid", "kv", "fast"),
    ],
)
def test_bad_gains_are_refused_naming_the_gain(name: str, gain: str, value) -> None:
    with pytest.raises(ValueError, match=gain):
        controllers.make(name, **{gain: value})


def test_pismc_refuses_kp_and_ki_both_zero() -> None:
    with pytest.raises(ValueError, match="kp = ki = 0"):
        PISMC(kp=0.0, ki=0.0)


def test_reset_refuses_bad_sample_time_and_spaces() -> None:
    ctrl = controllers.make("pid")
    with pytest.raises(ValueError, match="dt_s"):
        ctrl.reset(dt_s=0.0, observation_space=OBS_SPACE, action_space=ACT_SPACE)
    with pytest.raises(ValueError, match="shape"):
        ctrl.reset(dt_s=DT, observation_space=OBS_SPACE,
                   action_space=gym.spaces.Box(-1, 1, (2,)))
    with pytest.raises(RuntimeError, match="reset"):
        controllers.make("pid").act(np.zeros(OBS_SIZE))
    with pytest.raises(ValueError, match="one observation"):
        _reset(controllers.make("pid")).act(np.zeros((2, OBS_SIZE)))


@pytest.mark.parametrize("name", BUILT_IN)
def test_action_is_finite_float32_shape_1_in_bounds(name: str) -> None:
    ctrl = _reset(controllers.make(name))
    extreme = [_obs(0.0, 0.0, 34e-3, 0.08), _obs(37e-3, 340e3, 2e-3, -0.08)] * 5
    for obs in _sequence() + extreme:
        a = ctrl.act(obs)
        assert a.dtype == np.float32 and a.shape == (1,)
        assert np.all(np.isfinite(a)) and -1.0 <= a[0] <= 1.0


@pytest.mark.parametrize("name", BUILT_IN)
def test_reset_clears_state(name: str) -> None:
    ctrl = _reset(controllers.make(name))
    seq = _sequence()
    first = np.array([ctrl.act(o)[0] for o in seq])
    _reset(ctrl)
    again = np.array([ctrl.act(o)[0] for o in seq])
    np.testing.assert_array_equal(first, again)


# --- closed loop on the ideal plant ----------------------------------------------------
@pytest.fixture(scope="module")
def ideal_step_env():
    from pam_gym.registration import register_envs

    register_envs()
    env = gym.make("PAM-Track-v0", reference=step(10e-3, 20e-3, 0.2, 2.5), fidelity="ideal",
                   disable_env_checker=True)
    yield env
    env.close()


@pytest.mark.parametrize("name", TRACKERS)
def test_controller_tracks_a_step_to_20_mm_on_the_ideal_plant(name: str, ideal_step_env) -> None:
    env = ideal_step_env
    ctrl = controllers.make(name)
    obs, info = env.reset(seed=0)
    ctrl.reset(dt_s=DT, observation_space=env.observation_space, action_space=env.action_space)
    late = []
    while True:
        obs, _, terminated, truncated, info = env.step(ctrl.act(obs))
        if info["t"] >= 2.0:
            late.append(abs(info["x"] - info["x_ref"]))
        if terminated or truncated:
            break
    assert not terminated
    assert max(late) < 0.5e-3


# --- batches: n rigs at once ----------------------------------------------------------
def _closed_loop_alone(name: str, seeds, steps: int = 400):
    """Each seed's rig alone through reset/act in closed loop on the lab rig (step and
    1 Hz sine references alternate): (observations (steps, K, 9), actions (steps, K, 1))."""
    from pam_gym.registration import register_envs

    register_envs()
    obs_all, act_all = [], []
    for j, seed in enumerate(seeds):
        env = gym.make("PAM-Track-v0", reference="step" if j % 2 else "sine_1hz",
                       disable_env_checker=True)
        ctrl = _reset(controllers.make(name))
        obs, _ = env.reset(seed=seed)
        rows, acts = [], []
        for _ in range(steps):
            a = ctrl.act(obs)
            rows.append(obs)
            acts.append(a)
            obs, *_ = env.step(a)
        env.close()
        obs_all.append(rows)
        act_all.append(acts)
    return np.array(obs_all).transpose(1, 0, 2), np.array(act_all).transpose(1, 0, 2)


def _reset_batch(ctrl, n, dt_s=DT):
    ctrl.reset_batch(n, dt_s=dt_s, observation_space=OBS_SPACE, action_space=ACT_SPACE)
    return ctrl


@pytest.mark.parametrize("name", BUILT_IN)
def test_a_batch_gives_each_rig_bit_for_bit_the_actions_it_gets_alone(name: str) -> None:
    obs, alone = _closed_loop_alone(name, seeds=[0, 1, 2, 3, 4])
    ctrl = _reset_batch(controllers.make(name), obs.shape[1])
    batch = np.array([ctrl.act_batch(o) for o in obs])
    assert batch.dtype == np.float32 and batch.shape == alone.shape
    np.testing.assert_array_equal(batch, alone)
    # the same batch in float64 (the float32 values, exactly) acts the same
    ctrl = _reset_batch(controllers.make(name), obs.shape[1])
    np.testing.assert_array_equal(np.array([ctrl.act_batch(o.astype(np.float64))
                                            for o in obs]), alone)


@pytest.mark.parametrize("name", BUILT_IN)
def test_act_is_act_batch_on_one_row(name: str) -> None:
    one, rows = _reset(controllers.make(name)), _reset_batch(controllers.make(name), 1)
    for o in _sequence():
        np.testing.assert_array_equal(one.act(o), rows.act_batch(o[None])[0])
    assert one.act(o).shape == (1,) and one.last.keys() == rows.last.keys()
    assert all(v.shape == (1,) for v in one.last.values())


@pytest.mark.parametrize("name", BUILT_IN)
def test_built_in_controllers_follow_both_protocols(name: str) -> None:
    from pam_gym.controllers.base import BatchController, is_batched

    ctrl = controllers.make(name)
    assert isinstance(ctrl, controllers.Controller) and isinstance(ctrl, BatchController)
    assert is_batched(ctrl)


def test_a_scalar_only_third_party_controller_is_a_controller_but_not_batched() -> None:
    from pam_gym.controllers.base import BatchController, is_batched

    ctrl = _Constant(1.0)
    assert isinstance(ctrl, controllers.Controller)
    assert not isinstance(ctrl, BatchController) and not is_batched(ctrl)
    assert _reset(ctrl).act(np.zeros(OBS_SIZE, np.float32))[0] == pytest.approx(0.4)


def test_a_python_base_controller_subclass_acts_on_one_rig_and_is_not_batched() -> None:
    from dataclasses import dataclass

    from pam_gym.controllers.base import BaseController, NonFiniteCommandError, is_batched

    @dataclass(frozen=True)
    class ProportionalGains:
        kp: float = controllers.base.gain(1000.0, "V/m")

    class Proportional(BaseController):
        name = "proportional"
        Gains = ProportionalGains

        def _reset_state(self) -> None:
            self.calls = 0

        def _control(self, m) -> float:
            self.calls += 1
            return self.gains.kp * (m.x_ref - m.x_meas)

    ctrl = _reset(Proportional(kp=500.0))
    assert isinstance(ctrl, controllers.Controller) and not is_batched(ctrl)
    a = ctrl.act(_obs(10e-3, 0.0, 11e-3))
    assert a.dtype == np.float32 and a[0] == pytest.approx(500.0 * 1e-3 / 2.5, rel=1e-6)
    assert ctrl.act(_obs(0.0, 0.0, 30e-3))[0] == 1.0 and ctrl.calls == 2
    with pytest.raises(NonFiniteCommandError, match="non-finite command"):
        ctrl.act(_obs(np.nan, 0.0, 30e-3))
    with pytest.raises(ValueError, match="kp"):
        Proportional(kp=-1.0)


def test_act_batch_refuses_a_batch_of_another_size_shape_or_dtype() -> None:
    ctrl = _reset_batch(controllers.make("pismc"), 3)
    with pytest.raises(ValueError, match=r"4 rows but reset_batch was given n = 3"):
        ctrl.act_batch(np.zeros((4, OBS_SIZE), np.float32))
    with pytest.raises(ValueError, match=r"shape \(n, 9\).*got shape \(3, 8\)"):
        ctrl.act_batch(np.zeros((3, 8), np.float32))
    with pytest.raises(ValueError, match=r"shape \(n, 9\).*got shape \(9,\)"):
        ctrl.act_batch(np.zeros(OBS_SIZE, np.float32))
    with pytest.raises(TypeError, match="float32.*got dtype int64"):
        ctrl.act_batch(np.zeros((3, OBS_SIZE), np.int64))
    with pytest.raises(RuntimeError, match="n = 3 rigs: use act_batch"):
        ctrl.act(np.zeros(OBS_SIZE, np.float32))
    with pytest.raises(TypeError, match="float32.*got dtype bool"):
        _reset(controllers.make("pid")).act(np.zeros(OBS_SIZE, bool))
    with pytest.raises(RuntimeError, match="reset_batch"):
        controllers.make("smc").act_batch(np.zeros((1, OBS_SIZE), np.float32))


@pytest.mark.parametrize("n", [0, -2, 2.0, True, "4"])
def test_reset_batch_refuses_a_count_that_is_not_a_positive_integer(n) -> None:
    error = ValueError if isinstance(n, int) and not isinstance(n, bool) else TypeError
    with pytest.raises(error, match=f"n = {n!r}" if error is TypeError else "must be >= 1"):
        _reset_batch(controllers.make("pid"), n)


def test_reset_batch_refuses_a_vector_env_batched_space() -> None:
    batched = gym.spaces.Box(-1.0, 1.0, (4, 1), np.float32)
    with pytest.raises(ValueError, match="single_action_space"):
        controllers.make("pid").reset_batch(4, dt_s=DT, observation_space=OBS_SPACE,
                                            action_space=batched)


@pytest.mark.parametrize("name", BUILT_IN)
def test_a_non_finite_rig_fails_alone_and_the_others_keep_their_actions(name: str) -> None:
    from pam_gym.controllers.base import NonFiniteCommandError

    seq = _sequence()
    clean = _reset_batch(controllers.make(name), 3)
    broken = _reset_batch(controllers.make(name), 3)
    for k, o in enumerate(seq):
        rows = np.stack([o, o, o])
        want = clean.act_batch(rows)
        if k < 5:
            np.testing.assert_array_equal(broken.act_batch(rows), want)
            continue
        rows[1, 0] = np.nan  # rig 1's position reading is lost from sample 5 on
        with pytest.raises(NonFiniteCommandError, match=r"rig 1; 1 of 3 rigs") as err:
            broken.act_batch(rows)
        assert isinstance(err.value, FloatingPointError)
        np.testing.assert_array_equal(err.value.rigs, [1])
        assert np.isnan(err.value.actions[1, 0])
        np.testing.assert_array_equal(err.value.actions[[0, 2]], want[[0, 2]])


def test_import_controllers_does_not_import_torch() -> None:
    import subprocess

    code = ("import sys; from pam_gym import controllers; controllers.available(); "
            "print('torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"
    assert {"ppo", "sac", "td3"} <= set(controllers.available())


def _smc_on_the_lab_1_hz_sine(**gains: float) -> tuple[float, float]:
    """(max |x - x_D| after 1 s, m; mean |u_k - u_{k-1}|, V) of the SMC on a 3 s, 1 Hz
    paper sine at lab fidelity, seed 0."""
    from pam_gym.references import PAPER_AMPLITUDE_M, sine

    env = gym.make("PAM-Track-v0", reference=sine(PAPER_OFFSET_M, PAPER_AMPLITUDE_M, 1.0, 3.0),
                   disable_env_checker=True)
    ctrl = controllers.make("smc", **gains)
    ctrl.reset(dt_s=DT, observation_space=env.observation_space, action_space=env.action_space)
    obs, info = env.reset(seed=0)
    errors, volts = [], []
    while True:
        obs, _, terminated, truncated, info = env.step(ctrl.act(obs))
        volts.append(info["voltage"])
        if info["t"] >= 1.0:
            errors.append(abs(info["x"] - info["x_ref"]))
        if terminated or truncated:
            break
    return max(errors), float(np.abs(np.diff(volts)).mean())


def test_smc_tracks_as_closely_without_its_valve_lag_inversion_which_adds_chatter() -> None:
    """What the SMC module docstring says of the valve-lag inversion, on the lab rig."""
    err_with, du_with = _smc_on_the_lab_1_hz_sine()
    err_without, du_without = _smc_on_the_lab_1_hz_sine(valve_bandwidth_hz=math.inf)
    assert err_with == pytest.approx(0.55e-3, rel=0.02)
    assert err_without == pytest.approx(0.55e-3, rel=0.02)
    assert du_with == pytest.approx(0.033, rel=0.05)
    assert du_without == pytest.approx(0.019, rel=0.05)
