"""The antagonistic joint (PAM-Joint-v0's plant) against the check figures of docs/joint.md.

Every figure is computed by the package (``pam_gym.joint``, ``pam_gym.joint_dynamics``,
``pam_gym.joint_checks``: ``python -m pam_gym.joint_checks`` prints them) and compared with
the page's number, rounded as the page rounds it, or with a closed form written out here.
"""

import math

import numpy as np
import pytest

from pam_gym import _joint_index as ji
from pam_gym.chamber import pressure_rate
from pam_gym.dynamics import MAX_SUBSTEPS
from pam_gym.joint import (
    GRAVITY_M_S2,
    JOINT_FIELDS,
    JointParams,
    holding_pressures,
    resolve_joint_params,
)
from pam_gym.joint_checks import (
    COCONTRACTION_SUMS_PA,
    HOLD_SUM_PA,
    hold_table,
    linearise,
    linearise_numerically,
    main,
)
from pam_gym.joint_dynamics import (
    N_STATE,
    advance_joint,
    contractions,
    in_range,
    joint_derivative,
    joint_fastest_rate,
    joint_mechanical_rate,
    joint_substeps,
    joint_torque,
    valve_rate_bound,
)
from pam_gym.joint_lab import (
    ANGLE_NOISE_RAD,
    ANGLE_QUANTUM_RAD,
    JointLabConfig,
    read_sensors,
    resolve_joint_fidelity,
)
from pam_gym.lab import LabConfig
from pam_gym.muscle import acceleration, tension
from pam_gym.params import preset
from pam_gym.valve import spool_decay

KPA = 1e3
JOINT = JointParams()
P = JOINT.muscle.as_array()
Q = JOINT.as_array()
PATM = JOINT.muscle.Patm


def _random_states(n: int, seed: int = 0) -> np.ndarray:
    """(n, 6) random (theta, omega, P1, P2, u1, u2) within the joint's range."""
    rng = np.random.default_rng(seed)
    return np.column_stack([
        rng.uniform(-JOINT.theta_max, JOINT.theta_max, n), rng.uniform(-3.0, 3.0, n),
        rng.uniform(JOINT.muscle.Patm, JOINT.muscle.Ps, n),
        rng.uniform(JOINT.muscle.Patm, JOINT.muscle.Ps, n),
        rng.uniform(-2.5, 2.5, n), rng.uniform(-2.5, 2.5, n)])


# --- one copy of the physics ------------------------------------------------------------
def test_the_linear_rigs_eq_4_is_the_muscle_tension_less_the_spring_over_m_bit_for_bit():
    rng = np.random.default_rng(1)
    p = preset("reconstructed").as_array()
    for x, v, pr in zip(rng.uniform(0, 0.04, 500), rng.uniform(-0.1, 0.1, 500),
                        rng.uniform(101.3e3, 441.3e3, 500), strict=True):
        assert acceleration(x, v, pr, p) == (tension(x, v, pr, p) - p[4] * x) / p[0]


def test_each_muscle_of_the_joint_is_the_existing_tension_and_chamber_called_on_its_own_state():
    r = JOINT.r
    for th, om, p1, p2, u1, u2 in _random_states(200):
        x1, x2 = JOINT.x0 + r * th, JOINT.x0 - r * th
        dth, dom, dp1, dp2 = joint_derivative(th, om, p1, p2, u1, u2, P, Q)
        assert dth == om
        assert dp1 == pressure_rate(x1, r * om, p1, u1, P)
        assert dp2 == pressure_rate(x2, -r * om, p2, u2, P)
        torque = r * (tension(x1, r * om, p1, P) - tension(x2, -r * om, p2, P))
        assert torque == joint_torque(th, om, p1, p2, P, Q)
        weight = JOINT.m * GRAVITY_M_S2 * JOINT.l * math.sin(th)
        assert dom == pytest.approx((torque - JOINT.b_j * om - weight) / JOINT.J, rel=1e-12)


def test_the_joint_is_mirror_symmetric_bit_for_bit_when_the_muscles_swap():
    for th, om, p1, p2, u1, u2 in _random_states(200, seed=2):
        dth, dom, dp1, dp2 = joint_derivative(th, om, p1, p2, u1, u2, P, Q)
        mth, mom, mp1, mp2 = joint_derivative(-th, -om, p2, p1, u2, u1, P, Q)
        assert (mth, mom, mp1, mp2) == (-dth, -dom, dp2, dp1)


def test_contractions_are_x0_plus_and_minus_r_theta():
    assert contractions(0.0, Q) == (JOINT.x0, JOINT.x0)
    x1, x2 = contractions(0.3, Q)
    assert x1 == pytest.approx(15.88e-3 + 6e-3, abs=1e-15)
    assert x2 == pytest.approx(15.88e-3 - 6e-3, abs=1e-15)


# --- parameters -------------------------------------------------------------------------
def test_the_default_joint_is_the_issues_plant():
    assert (JOINT.r, JOINT.m, JOINT.l, JOINT.b_j, JOINT.J_add, JOINT.x0) == (
        20e-3, 0.3, 0.15, 0.01, 1e-4, 15.88e-3)
    assert JOINT.muscle == preset("reconstructed")
    assert JOINT.J == pytest.approx(0.3 * 0.15**2 + 1e-4, rel=1e-15)  # 6.85e-3 kg m^2
    assert JOINT.theta_max == pytest.approx(0.635, rel=1e-12)  # 12.7 mm / 20 mm
    lo, hi = JOINT.contraction_range_m
    assert (lo, hi) == (pytest.approx(3.18e-3, rel=1e-9), pytest.approx(28.58e-3, rel=1e-9))
    assert JOINT.workspace_m == pytest.approx(37.8e-3, rel=2e-3)


def test_the_packed_joint_array_follows_the_index_module():
    expected = {ji.R_PULLEY: JOINT.r, ji.LINK_MASS: JOINT.m, ji.LINK_LENGTH: JOINT.l,
                ji.JOINT_DAMPING: JOINT.b_j, ji.INERTIA: JOINT.J, ji.X_OFFSET: JOINT.x0,
                ji.X_WORKSPACE: JOINT.workspace_m, ji.GRAVITY: GRAVITY_M_S2,
                ji.THETA_MAX: JOINT.theta_max}
    assert sorted(expected) == list(range(ji.N_JOINT)) and Q.shape == (ji.N_JOINT,)
    for i, value in expected.items():
        assert Q[i] == value
    assert not Q.flags.writeable


@pytest.mark.parametrize("name, value, words", [
    ("r", 0.0, "r = 0.0 must be finite and > 0"),
    ("l", -0.1, "l = -0.1 must be finite and > 0"),
    ("m", -1.0, "m = -1.0 must be finite and >= 0"),
    ("b_j", math.nan, "b_j = nan must be finite"),
    ("J_add", math.inf, "J_add = inf must be finite"),
    ("theta_max", 0.0, "theta_max = 0.0 must be finite and > 0"),
    ("r", True, "r = True must be a real number"),
    ("x0", "15 mm", "x0 = '15 mm' must be a real number"),
])
def test_a_bad_joint_value_is_refused_naming_it(name, value, words):
    with pytest.raises(ValueError, match=words.replace("(", r"\(").replace(")", r"\)")):
        JointParams(**{name: value})


def test_a_pulley_too_large_for_the_workspace_is_refused_naming_range_and_fix():
    with pytest.raises(ValueError) as err:
        JointParams(r=40e-3)  # x0 + r theta_max = 41.28 mm > 37.8 mm
    text = str(err.value)
    assert "[-9.52, 41.28] mm" in text and "workspace at supply" in text
    assert "lower r or theta_max: r theta_max = 25.4 mm must be at most half" in text


def test_an_offset_too_near_zero_is_refused_naming_where_it_may_lie():
    with pytest.raises(ValueError, match=r"x0 = 2 mm.*must lie within \[0, 37.8.*move x0 "
                                         r"into \[12.7, 25.13\] mm"):
        JointParams(x0=2e-3)


def test_a_link_too_heavy_to_hold_is_refused_naming_the_torques():
    with pytest.raises(ValueError, match=r"cannot hold the link at theta = .* exceeds the most"):
        JointParams(m=50.0, l=0.5)


def test_the_muscle_is_a_preset_name_or_params_and_an_impossible_preset_is_refused():
    assert JointParams(muscle="geometry_fixed").muscle == preset("geometry_fixed")
    with pytest.raises(ValueError, match="b > L0"):
        JointParams(muscle="paper_as_printed")
    with pytest.raises(ValueError, match="muscle = 5 must be a pam_gym.PAMParams"):
        JointParams(muscle=5)


def test_resolve_joint_params_takes_overrides_and_refuses_unknown_names():
    assert resolve_joint_params({"m": 0.5}).m == 0.5
    assert JOINT.replace(b_j=0.02).b_j == 0.02 and JOINT.b_j == 0.01
    with pytest.raises(ValueError, match="unknown joint parameter.*mass.*valid names: r, m"):
        resolve_joint_params({"mass": 0.5})
    with pytest.raises(ValueError, match="must be a pam_gym.joint.JointParams"):
        resolve_joint_params(3)
    assert JOINT_FIELDS[-1] == "muscle"


# --- statics: the check figures ---------------------------------------------------------
def test_holding_0_and_plus_minus_0_3_rad_at_a_200_kpa_gauge_sum():
    assert HOLD_SUM_PA == 200 * KPA
    table = {round(th, 2): (g1, g2) for th, g1, g2 in hold_table()}
    assert table[0.0] == (pytest.approx(100 * KPA, abs=1e-6), pytest.approx(100 * KPA, abs=1e-6))
    assert table[0.3][0] == pytest.approx(114.09 * KPA, abs=5.0)
    assert table[0.3][1] == pytest.approx(85.91 * KPA, abs=5.0)
    assert table[-0.3] == (pytest.approx(table[0.3][1]), pytest.approx(table[0.3][0]))


@pytest.mark.parametrize("theta", [-0.6, -0.3, 0.0, 0.3, 0.6])
def test_the_holding_pressures_are_an_equilibrium_of_the_rhs(theta):
    g1, g2 = holding_pressures(JOINT, theta, HOLD_SUM_PA)
    dth, dom, dp1, dp2 = joint_derivative(theta, 0.0, g1 + PATM, g2 + PATM, 0.0, 0.0, P, Q)
    assert (dth, dp1, dp2) == (0.0, 0.0, 0.0)
    # a rounding residue of the torque balance, against the weight's ~64 rad/s^2 at 1 rad
    assert abs(dom) < 1e-9


def test_holding_pressures_refuse_an_unreachable_sum_or_angle():
    with pytest.raises(ValueError, match=r"outside \[0, 340\] kPa gauge"):
        holding_pressures(JOINT, 0.3, 700 * KPA)
    with pytest.raises(ValueError, match=r"must lie within \+-theta_max"):
        holding_pressures(JOINT, 0.7, HOLD_SUM_PA)


# Page figures (python -m pam_gym.joint_checks): sum kPa -> K_P, K_air, K (N m/rad),
# B (N m s/rad), f_n (Hz), zeta.
STIFFNESS = {100: (1.954, 4.178, 6.131, 1.118, 4.762, 2.729),
             300: (4.979, 6.939, 11.92, 1.239, 6.638, 2.169)}


@pytest.mark.parametrize("sum_kpa", sorted(STIFFNESS))
def test_stiffness_and_natural_frequency_at_two_cocontraction_levels(sum_kpa):
    assert sum_kpa * KPA in COCONTRACTION_SUMS_PA
    a = linearise(JOINT, sum_kpa * KPA)
    figures = (a.stiffness_pressure, a.stiffness_air, a.stiffness, a.damping, a.natural_hz,
               a.damping_ratio)
    for value, page in zip(figures, STIFFNESS[sum_kpa], strict=True):
        assert value == pytest.approx(page, rel=6e-4)
    assert a.stiffness == pytest.approx(a.stiffness_pressure + a.stiffness_air, rel=1e-12)
    assert a.natural_hz == pytest.approx(math.sqrt(a.stiffness / JOINT.J) / (2 * math.pi))


@pytest.mark.parametrize("sum_kpa", sorted(STIFFNESS))
def test_the_analytic_linearisation_matches_a_finite_difference_of_the_rhs(sum_kpa):
    a = linearise(JOINT, sum_kpa * KPA)
    f = linearise_numerically(JOINT, sum_kpa * KPA)
    for name in ("stiffness_pressure", "stiffness_air", "stiffness", "damping", "natural_hz",
                 "damping_ratio"):
        assert getattr(f, name) == pytest.approx(getattr(a, name), rel=1e-5), name
    for ea, ef in zip(a.eigenvalues, f.eigenvalues, strict=True):
        assert ea.imag == 0.0 and ef.real == pytest.approx(ea.real, rel=1e-5)


# Page figures: the valves-closed eigenvalues, 1/s (real: the joint is overdamped).
EIGENVALUES = {100: (-5.68, -157.6), 300: (-10.19, -170.7)}


@pytest.mark.parametrize("sum_kpa", sorted(EIGENVALUES))
def test_the_joint_is_overdamped_with_real_eigenvalues(sum_kpa):
    a = linearise(JOINT, sum_kpa * KPA)
    assert a.damping_ratio > 1.0
    for e, page in zip(a.eigenvalues, EIGENVALUES[sum_kpa], strict=True):
        assert e.imag == 0.0 and e.real == pytest.approx(page, rel=1e-3)


def test_cocontraction_stiffens_the_joint():
    low, high = (linearise(JOINT, s) for s in COCONTRACTION_SUMS_PA)
    assert high.stiffness > 1.9 * low.stiffness_pressure and high.stiffness > low.stiffness
    assert high.natural_hz > low.natural_hz


# --- integration: sub-steps, in-range, advance ------------------------------------------
def test_the_default_joint_takes_two_half_millisecond_substeps_per_sample():
    assert joint_mechanical_rate(P, Q) == pytest.approx(241.7, rel=1e-3)
    assert valve_rate_bound(P) == pytest.approx(267.4, rel=1e-3)
    assert joint_fastest_rate(P, Q) == valve_rate_bound(P)  # the valves' mode is faster
    assert joint_substeps(1e-3, P, Q) == (2, 5e-4)


@pytest.mark.parametrize("joint", [JOINT, JointParams(m=0.0), JointParams(r=10e-3)])
def test_the_fastest_mode_bound_holds_at_supply_pressure_over_the_range(joint):
    q = joint.as_array()
    bound = joint_fastest_rate(P, q)
    largest = 0.0
    ps, patm = JOINT.muscle.Ps, JOINT.muscle.Patm
    for th in np.linspace(-joint.theta_max, joint.theta_max, 9):
        # the valves' flow adds a pressure mode, steepest filling near supply and venting
        # near atmosphere
        for u, pr in ((0.0, ps - 1.0), (2.5, ps - 1.0), (-2.5, patm + 1.0), (2.5, 2e5)):
            y = np.array([th, 0.0, pr, pr])
            jac = np.empty((4, 4))
            for j, step in enumerate((1e-6, 1e-5, 0.5, 0.5)):
                yp, ym = y.copy(), y.copy()
                yp[j] += step
                ym[j] -= step
                jac[:, j] = (np.array(joint_derivative(*yp, u, u, P, q))
                             - np.array(joint_derivative(*ym, u, u, P, q))) / (2 * step)
            largest = max(largest, np.abs(np.linalg.eigvals(jac)).max())
    assert largest <= bound <= 2.0 * largest  # a bound, and not a loose one


def test_a_lighter_joint_gets_more_substeps_and_an_impossible_one_is_refused():
    light = JointParams(m=0.0, J_add=1e-7).as_array()
    n, h = joint_substeps(1e-3, P, light)
    assert n > 2 and n * h == pytest.approx(1e-3)
    tiny = JointParams(m=0.0, J_add=1e-16).as_array()
    with pytest.raises(ValueError, match=f"more than the cap of {MAX_SUBSTEPS}.*added inertia"):
        joint_substeps(1e-3, P, tiny)


def test_an_episode_ends_when_either_contraction_leaves_zero_to_the_workspace():
    x0, r = JOINT.x0, JOINT.r
    assert in_range(0.0, Q) and in_range(JOINT.theta_max, Q) and in_range(-JOINT.theta_max, Q)
    # x0 = 15.88 mm is below half the workspace: a muscle reaches 0 first, at +-x0 / r
    assert in_range(x0 / r - 1e-9, Q) and not in_range(x0 / r + 1e-6, Q)  # x2 < 0
    assert in_range(-x0 / r + 1e-9, Q) and not in_range(-x0 / r - 1e-6, Q)  # x1 < 0
    high = JointParams(x0=25e-3)  # above half: a muscle reaches the workspace first
    q, ws = high.as_array(), high.workspace_m
    edge = (ws - 25e-3) / r
    assert in_range(edge - 1e-9, q) and not in_range(edge + 1e-6, q)  # x1 > workspace
    assert in_range(-edge + 1e-9, q) and not in_range(-edge - 1e-6, q)  # x2 > workspace


def test_a_held_joint_with_closed_valves_stays_at_rest_for_a_second():
    g1, g2 = holding_pressures(JOINT, 0.3, HOLD_SUM_PA)
    state = np.array([0.3, 0.0, g1 + PATM, g2 + PATM, 0.0, 0.0])
    start = state.copy()
    for _ in range(1000):
        assert advance_joint(state, 0.0, 0.0, 5e-4, 2, 0.0, P, Q)
    assert abs(state[0] - 0.3) < 1e-10 and np.abs(state[2:4] - start[2:4]).max() < 1e-6


def test_each_spool_follows_its_own_command_through_the_exact_lag():
    n, h = joint_substeps(1e-3, P, Q)
    half = spool_decay(0.5 * h, 109.0)
    g1, g2 = holding_pressures(JOINT, 0.0, HOLD_SUM_PA)
    state = np.array([0.0, 0.0, g1 + PATM, g2 + PATM, 0.0, 0.0])
    assert advance_joint(state, 1.0, -2.0, h, n, half, P, Q)
    decay = spool_decay(1e-3, 109.0)
    assert state[4] == pytest.approx(1.0 * (1 - decay), rel=1e-12)
    assert state[5] == pytest.approx(-2.0 * (1 - decay), rel=1e-12)
    assert state[2] > g1 + PATM and state[3] < g2 + PATM  # muscle 1 fills, muscle 2 vents


def test_advance_reports_a_non_finite_state():
    state = np.array([0.0, math.nan, 2e5, 2e5, 0.0, 0.0])
    assert state.shape == (N_STATE,)
    assert not advance_joint(state, 0.0, 0.0, 5e-4, 2, 0.0, P, Q)


# --- the lab around the joint -----------------------------------------------------------
def test_the_joint_lab_takes_the_linear_labs_valve_and_pressure_sensor():
    lab, rig = JointLabConfig.lab(), LabConfig.lab()
    assert lab.valve_bandwidth_hz == rig.valve_bandwidth_hz == 109.0
    assert (lab.pressure_noise_pa, lab.pressure_quantum_pa) == (rig.pressure_noise_pa,
                                                                rig.pressure_quantum_pa)
    assert lab.angle_quantum_rad == ANGLE_QUANTUM_RAD == 2 * math.pi / 65536  # 95.9 urad
    assert lab.angle_noise_rad == ANGLE_NOISE_RAD == 50e-6
    assert resolve_joint_fidelity("ideal") == JointLabConfig(math.inf, 0.0, 0.0, 0.0, 0.0)


def test_the_encoder_reads_whole_codes_and_the_ideal_lab_reads_exactly():
    rng = np.random.default_rng(3)
    lab = JointLabConfig.lab()
    for th in rng.uniform(-0.6, 0.6, 100):
        z = rng.standard_normal(3)
        angle, g1, g2 = read_sensors(th, 2e5, 3e5, PATM, lab, tuple(z))
        assert angle / ANGLE_QUANTUM_RAD == pytest.approx(round(angle / ANGLE_QUANTUM_RAD),
                                                          abs=1e-9)
        assert abs(angle - th) <= 0.5 * ANGLE_QUANTUM_RAD + ANGLE_NOISE_RAD * abs(z[0]) + 1e-15
    assert read_sensors(0.123, 2e5, 3e5, PATM, JointLabConfig.ideal(), (1.0, 1.0, 1.0)) == (
        0.123, 2e5 - PATM, 3e5 - PATM)


@pytest.mark.parametrize("change, words", [
    ({"angle_noise_rad": -1e-6}, "angle_noise_rad = -1e-06 must be a number >= 0"),
    ({"angle_quantum_rad": math.inf}, "must be finite"),
    ({"valve_bandwidth_hz": 0.0}, "would freeze the valves"),
    ({"pressure_noise_pa": "300"}, "must be a number >= 0"),
])
def test_a_bad_joint_lab_setting_is_refused(change, words):
    with pytest.raises(ValueError, match=words):
        JointLabConfig.lab().replace(**change)
    with pytest.raises(ValueError, match="unknown joint fidelity 'rig'"):
        resolve_joint_fidelity("rig")


# --- the command ------------------------------------------------------------------------
def test_the_check_command_prints_the_page_figures(capsys):
    assert main(["--skip-integrator"]) == 0
    out = capsys.readouterr().out
    assert "+0.30      114.09       85.91" in out
    assert "6.131 | 6.131" in out and "4.762 | 4.762" in out
    assert "2 RK4 sub-steps of 0.5 ms" in out


def test_the_check_command_refuses_an_unknown_option(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--bogus"])
    assert exit_.value.code == 2
