"""The plant against the check figures of the docs' model page (docs/model.md).

Every figure is computed by the package's compiled physics and compared with the page's
number (relative tolerances of 0.1-0.5 % where the page rounds) or with a closed form
written out here.
"""

import math

import numpy as np
import pytest

from pam_gym.dynamics import (
    MAX_SUBSTEP_S,
    advance,
    derivative,
    equilibrium_pressure,
    fastest_rate,
    substeps_for,
)
from pam_gym.muscle import acceleration, force, force_area, volume
from pam_gym.params import _workspace_max, preset, resolve_params
from pam_gym.references import PAPER_HIGH_M, PAPER_LOW_M, PAPER_OFFSET_M
from pam_gym.valve import R_LINEAR, mass_flow, psi, spool_decay

MM = 1e-3
KPA = 1e3
PERIOD_S = 1e-3  # the paper's 1 kHz loop

P = preset("reconstructed")
PA = P.as_array()
X_MAX = _workspace_max(P)
N_SUB, H_SUB = substeps_for(PERIOD_S)


def _jacobian(x: float, v: float, pressure: float, u: float) -> np.ndarray:
    """Central-difference Jacobian of eq 16 (``derivative``) in (x, v, P)."""
    y = np.array([x, v, pressure])
    steps = np.array([1e-7, 1e-6, 1.0])  # m, m/s, Pa
    jac = np.empty((3, 3))
    for j in range(3):
        yp, ym = y.copy(), y.copy()
        yp[j] += steps[j]
        ym[j] -= steps[j]
        jac[:, j] = (np.array(derivative(*yp, u, PA)) - np.array(derivative(*ym, u, PA))) / (
            2.0 * steps[j]
        )
    return jac


def _eigs_at_rest(x: float) -> np.ndarray:
    """Eigenvalues (1/s) of the valve-closed linearisation at static equilibrium, sorted."""
    return np.sort(np.linalg.eigvals(_jacobian(x, 0.0, equilibrium_pressure(x, PA), 0.0)).real)


def _rk4_amplification(z: float) -> float:
    """Classical RK4 on y' = lambda y: y_{k+1} = R(z) y_k with z = lambda h."""
    return 1.0 + z + z**2 / 2.0 + z**3 / 6.0 + z**4 / 24.0


def _rk4_real_axis_bound() -> float:
    """|z| where R(z) = 1 on the negative real axis: the real stability limit of RK4.

    R(z) - 1 = z (z^3/24 + z^2/6 + z/2 + 1); the cubic has one real root.
    """
    roots = np.roots([1.0 / 24.0, 1.0 / 6.0, 0.5, 1.0])
    real = roots[np.abs(roots.imag) < 1e-12].real
    assert real.size == 1
    return float(-real[0])


def _simulate(state: np.ndarray, u: float, duration_s: float) -> np.ndarray:
    """Positions at every 1 ms sample, starting with the initial one."""
    xs = [state[0]]
    for _ in range(round(duration_s / PERIOD_S)):
        assert advance(state, u, H_SUB, N_SUB, 0.0, PA)
        xs.append(state[0])
    return np.array(xs)


def _crossing_time(xs: np.ndarray, level: float, rising: bool) -> float:
    """First time (s) the 1 kHz sequence crosses ``level``, interpolated linearly."""
    past = xs >= level if rising else xs <= level
    i = int(np.argmax(past))
    assert past[i] and i > 0
    return (i - 1 + (level - xs[i - 1]) / (xs[i] - xs[i - 1])) * PERIOD_S


# --- muscle geometry and force (eqs 1-4) -------------------------------------------------
def test_volume_at_rest_length_is_63_8_cm3() -> None:
    assert volume(0.0, PA) * 1e6 == pytest.approx(63.8, rel=2e-3)


def test_force_area_at_rest_length_is_2465_mm2() -> None:
    # docs/model.md rounds to 2465 mm^2; eq 3 with b = 225 mm, n = 1.538 gives 2464.1 mm^2.
    assert force_area(0.0, PA) * 1e6 == pytest.approx(2465.0, rel=1e-3)


def test_volume_shrinks_as_force_area_says() -> None:
    # eq 14: dV/dt = A v, i.e. dV/dx = A(x) (the muscle swells while it shortens).
    for x in np.linspace(0.0, X_MAX, 5):
        dx = 1e-7
        dvdx = (volume(x + dx, PA) - volume(x - dx, PA)) / (2 * dx)
        assert dvdx == pytest.approx(force_area(x, PA), rel=1e-7)


def test_force_at_rest_length_and_340_kpa_gauge_is_838_n() -> None:
    assert force(0.0, P.Patm + 340 * KPA, PA) == pytest.approx(838.0, rel=2e-3)


def _assert_holding_needs(x_m: float, gauge_kpa: float) -> None:
    held = equilibrium_pressure(x_m, PA)
    assert (held - P.Patm) / KPA == pytest.approx(gauge_kpa, rel=5e-3)
    # ... and that pressure really cancels the spring (eq 4 at rest).
    assert force(x_m, held, PA) == pytest.approx(P.k * x_m, rel=1e-12)


def test_holding_3_18_mm_needs_12_9_kpa() -> None:
    _assert_holding_needs(PAPER_LOW_M, 12.9)


def test_holding_15_88_mm_needs_82_0_kpa() -> None:
    _assert_holding_needs(PAPER_OFFSET_M, 82.0)


def test_holding_28_58_mm_needs_197_5_kpa() -> None:
    _assert_holding_needs(PAPER_HIGH_M, 197.5)


def test_workspace_at_supply_pressure_is_0_to_37_8_mm() -> None:
    assert equilibrium_pressure(0.0, PA) == P.Patm  # x = 0 needs no pressure
    assert X_MAX / MM == pytest.approx(37.8, rel=2e-3)
    assert equilibrium_pressure(X_MAX, PA) == pytest.approx(P.Ps, rel=1e-9)


def test_static_equilibrium_is_a_fixed_point() -> None:
    for x in np.linspace(0.0, X_MAX, 7):
        pressure = equilibrium_pressure(x, PA)
        dx, dv, dp = derivative(x, 0.0, pressure, 0.0, PA)
        assert dx == 0.0 and dp == 0.0
        assert abs(dv) <= 1e-12 * max(P.k * x / P.M, 1.0)
        state = np.array([x, 0.0, pressure, 0.0])
        _simulate(state, 0.0, 0.2)
        assert state[0] == pytest.approx(x, abs=1e-12)
        assert abs(state[1]) < 1e-10
        assert state[2] == pytest.approx(pressure, rel=1e-12)


def test_friction_term_uses_gauge_pressure() -> None:
    # eq 4: at P = Patm only c damps; mu v Pg vanishes.
    x, v = 10 * MM, 0.05
    assert acceleration(x, v, P.Patm, PA) == pytest.approx((-P.c * v - P.k * x) / P.M, rel=1e-12)
    pg = 200 * KPA
    expected = (pg * force_area(x, PA) - P.c * v - P.mu * v * pg - P.k * x) / P.M
    assert acceleration(x, v, P.Patm + pg, PA) == pytest.approx(expected, rel=1e-12)


# --- valve flow (eqs 7-13) -----------------------------------------------------------------
def _psi_eq9(pu: float) -> float:
    g = P.gamma
    c1 = math.sqrt(g / P.R * (2.0 / (g + 1.0)) ** ((g + 1.0) / (g - 1.0)))
    return c1 * P.Cf * pu / math.sqrt(P.T)


def _psi_eq10(pu: float, r: float) -> float:
    g = P.gamma
    c2 = math.sqrt(2.0 * g / (P.R * (g - 1.0)))
    return c2 * P.Cf * pu / math.sqrt(P.T) * r ** (1.0 / g) * math.sqrt(1.0 - r ** ((g - 1.0) / g))


def test_psi_is_continuous_at_critical_ratio() -> None:
    pu = P.Ps
    choked = psi(pu, P.Cr * pu, PA)
    unchoked = psi(pu, P.Cr * pu * (1.0 + 1e-12), PA)
    assert choked > 0.0
    assert unchoked / choked == pytest.approx(1.0, abs=1e-9)


def test_psi_follows_eq_9_when_choked_and_eq_10_when_not() -> None:
    pu = P.Ps
    for r in (0.0, 0.3, 0.5):
        assert psi(pu, r * pu, PA) == pytest.approx(_psi_eq9(pu), rel=1e-12)
    for r in (0.6, 0.8, 0.95, 0.99):
        assert psi(pu, r * pu, PA) == pytest.approx(_psi_eq10(pu, r), rel=1e-12)


def test_psi_is_continuous_at_r_0_995_and_linear_to_zero() -> None:
    pu = P.Ps
    at = psi(pu, R_LINEAR * pu, PA)
    assert at == pytest.approx(_psi_eq10(pu, R_LINEAR), rel=1e-12)
    just_above = psi(pu, R_LINEAR * pu * (1.0 + 1e-12), PA)
    assert just_above / at == pytest.approx(1.0, abs=1e-9)
    half_way = 0.5 * (1.0 + R_LINEAR)
    assert psi(pu, half_way * pu, PA) == pytest.approx(0.5 * at, rel=1e-9)


def test_psi_is_zero_at_r_1_and_for_reverse_pressure() -> None:
    assert psi(P.Ps, P.Ps, PA) == 0.0
    assert psi(P.Patm, P.Ps, PA) == 0.0
    assert psi(P.Patm, P.Patm * 1.5, PA) == 0.0


def test_fill_flow_is_positive_and_vent_flow_is_negative() -> None:
    pressure = 200 * KPA
    fill = mass_flow(2.5, pressure, PA)
    vent = mass_flow(-2.5, pressure, PA)
    assert fill == pytest.approx(P.Kav * 2.5 * psi(P.Ps, pressure, PA), rel=1e-12) and fill > 0
    assert vent == pytest.approx(-P.Kav * 2.5 * psi(pressure, P.Patm, PA), rel=1e-12)
    assert vent < 0.0
    assert mass_flow(0.0, pressure, PA) == 0.0
    assert mass_flow(-1.0, P.Patm, PA) == 0.0  # nothing left to vent
    assert mass_flow(1.0, P.Ps, PA) == 0.0  # already at supply


# --- linearisation and RK4 step stability --------------------------------------------------
def test_linearisation_at_15_88_mm_has_eigenvalues_minus_3173_minus_13_3_and_0() -> None:
    fast, slow, zero = _eigs_at_rest(PAPER_OFFSET_M)
    assert fast == pytest.approx(-3173.0, rel=2e-3)
    assert slow == pytest.approx(-13.3, rel=5e-3)
    assert abs(zero) < 1e-6  # valve closed: the air mass is conserved


def test_rk4_real_axis_stability_bound_is_2_785() -> None:
    bound = _rk4_real_axis_bound()
    assert bound == pytest.approx(2.785, rel=1e-3)
    assert abs(_rk4_amplification(-bound)) == pytest.approx(1.0, rel=1e-9)


def test_largest_stable_rk4_step_over_workspace_is_0_69_ms_set_at_supply_pressure() -> None:
    xs = np.linspace(0.0, X_MAX, 41)
    fastest = np.array([_eigs_at_rest(x)[0] for x in xs])
    assert int(np.argmin(fastest)) == len(xs) - 1  # stiffest at supply pressure
    h_max = _rk4_real_axis_bound() / -fastest.min()
    assert h_max / MM == pytest.approx(0.69, rel=3e-3)
    assert MAX_SUBSTEP_S < h_max


@pytest.mark.parametrize(("factor", "grows"), [(1.02, True), (0.98, False)])
def test_rk4_step_just_beyond_the_limit_grows_and_just_within_decays(
    factor: float, grows: bool
) -> None:
    """Valve closed at the supply-pressure equilibrium, kicked along the fast eigenvector:
    each RK4 step multiplies the kick by R(lambda h), beyond 1 past h_max."""
    jac = _jacobian(X_MAX, 0.0, P.Ps, 0.0)
    eigvals, eigvecs = np.linalg.eig(jac)
    i = int(np.argmin(eigvals.real))
    fast, kick = eigvals[i].real, eigvecs[:, i].real
    kick *= -1e-5 / abs(kick[1]) * np.sign(kick[2])  # 10 um/s, pressure pushed below Ps
    h = factor * _rk4_real_axis_bound() / -fast
    state = np.array([X_MAX + kick[0], kick[1], P.Ps + kick[2], 0.0])
    vs = []
    for _ in range(60):
        assert advance(state, 0.0, h, 1, 0.0, PA)
        vs.append(state[1])
    ratios = np.array(vs[1:]) / np.array(vs[:-1])
    assert ratios == pytest.approx(_rk4_amplification(fast * h), rel=1e-4)
    assert bool(abs(vs[-1]) > 10 * abs(kick[1])) == grows
    assert bool(abs(vs[-1]) < 0.1 * abs(kick[1])) != grows


@pytest.mark.parametrize("x_m", [PAPER_OFFSET_M, 37.8 * MM])
def test_rk4_with_one_1_ms_step_diverges_and_two_substeps_are_stable(x_m: float) -> None:
    x = min(x_m, X_MAX)
    kick = 1e-4  # m/s

    def kicked() -> np.ndarray:
        return np.array([x, kick, equilibrium_pressure(x, PA), 0.0])

    one = kicked()
    finite = True
    peak = 0.0
    for _ in range(50):
        finite = advance(one, 0.0, 1e-3, 1, 0.0, PA) and finite
        peak = max(peak, abs(one[1])) if finite else math.inf
    assert peak > 1e3 * kick  # blows up (or is only stopped by the pressure clamp)

    two = kicked()
    assert (N_SUB, H_SUB) == (2, 0.5e-3)
    for _ in range(50):
        assert advance(two, 0.0, H_SUB, N_SUB, 0.0, PA)
    assert abs(two[1]) < kick
    assert two[0] == pytest.approx(x, abs=1e-6)


# --- open-loop responses -------------------------------------------------------------------
def test_full_valve_fill_from_rest_at_zero_rises_10_90_in_0_247_s() -> None:
    state = np.array([0.0, 0.0, P.Patm, 0.0])
    xs = _simulate(state, P.u_max, 3.0)
    assert state[0] == pytest.approx(X_MAX, abs=1e-9)  # settles at the workspace end
    assert state[2] == pytest.approx(P.Ps, rel=1e-9)
    rise = _crossing_time(xs, 0.9 * X_MAX, True) - _crossing_time(xs, 0.1 * X_MAX, True)
    assert rise == pytest.approx(0.247, rel=3e-3)


def test_full_vent_from_supply_equilibrium_falls_90_10_in_0_439_s() -> None:
    state = np.array([X_MAX, 0.0, P.Ps, 0.0])
    xs = _simulate(state, -P.u_max, 3.0)
    assert state[0] == pytest.approx(0.0, abs=1e-8)
    assert state[2] == pytest.approx(P.Patm, rel=1e-6)
    fall = _crossing_time(xs, 0.1 * X_MAX, False) - _crossing_time(xs, 0.9 * X_MAX, False)
    assert fall == pytest.approx(0.439, rel=3e-3)


def test_nominal_input_gain_at_mid_stroke_is_4314() -> None:
    x = PAPER_OFFSET_M  # the experiments' offset
    pressure = equilibrium_pressure(x, PA)
    g0 = force_area(x, PA) * P.R * P.T * psi(P.Ps, pressure, PA) * P.Kav / (P.M * volume(x, PA))
    assert g0 == pytest.approx(4314.0, rel=2e-3)
    # The same gain seen through eq 16: d(jerk)/du at rest = A/M * d(dP/dt)/du.
    du = 1e-3
    dp_rate = derivative(x, 0.0, pressure, du, PA)[2] / du
    assert force_area(x, PA) / P.M * dp_rate == pytest.approx(g0, rel=1e-9)


# --- integrator safeguards -------------------------------------------------------------------
def test_pressure_clamp_keeps_pressure_within_atmosphere_and_supply() -> None:
    # Extending at supply pressure compresses the air above Ps; the valve cannot add the
    # opposite: the clamp holds P at Ps.
    up = np.array([X_MAX, -0.05, P.Ps, 0.0])
    assert derivative(*up[:3], P.u_max, PA)[2] > 0.0
    assert advance(up, P.u_max, H_SUB, N_SUB, 0.0, PA)
    assert up[2] == P.Ps
    # Contracting at atmosphere while venting would pull below Patm: held at Patm.
    down = np.array([0.0, 0.05, P.Patm, 0.0])
    assert derivative(*down[:3], -P.u_max, PA)[2] < 0.0
    assert advance(down, -P.u_max, H_SUB, N_SUB, 0.0, PA)
    assert down[2] == P.Patm
    # And from random states and commands, never outside.
    rng = np.random.default_rng(0)
    for _ in range(200):
        state = np.array(
            [rng.uniform(0.0, X_MAX), rng.uniform(-0.2, 0.2), rng.uniform(P.Patm, P.Ps), 0.0]
        )
        assert advance(state, rng.uniform(-P.u_max, P.u_max), H_SUB, N_SUB, 0.0, PA)
        assert P.Patm <= state[2] <= P.Ps


def test_substeps_for_1_ms_are_two_of_0_5_ms() -> None:
    assert substeps_for(1e-3) == (2, 0.5e-3)
    n, h = substeps_for(2.2e-3)
    assert n == 5 and n * h == pytest.approx(2.2e-3) and h <= MAX_SUBSTEP_S


@pytest.mark.parametrize(("u0", "u_cmd"), [(0.0, 1.0), (2.0, -1.5)])
def test_spool_lag_follows_analytic_first_order_response(u0: float, u_cmd: float) -> None:
    bandwidth_hz = 109.0
    tau = 1.0 / (2.0 * math.pi * bandwidth_hz)
    spool_half = spool_decay(H_SUB / 2.0, bandwidth_hz)
    assert spool_half == pytest.approx(math.exp(-H_SUB / (2.0 * tau)), rel=1e-12)
    x = PAPER_OFFSET_M
    state = np.array([x, 0.0, equilibrium_pressure(x, PA), u0])
    for k in range(1, 21):
        assert advance(state, u_cmd, H_SUB, N_SUB, spool_half, PA)
        expected = u_cmd + (u0 - u_cmd) * math.exp(-k * PERIOD_S / tau)
        assert state[3] == pytest.approx(expected, abs=1e-12)


def test_no_spool_lag_applies_the_command_at_once() -> None:
    assert spool_decay(1e-3, math.inf) == 0.0
    x = PAPER_OFFSET_M
    state = np.array([x, 0.0, equilibrium_pressure(x, PA), -2.0])
    assert advance(state, 1.0, H_SUB, N_SUB, 0.0, PA)
    assert state[3] == 1.0


def test_friction_heavy_plant_gets_substeps_within_rk4_stability() -> None:
    # geometry_fixed (mu = 15.1 mm s): (c + mu Pg_supply) / M = 14.3e3 1/s needs h < 0.195 ms.
    p = preset("geometry_fixed").as_array()
    n, h = substeps_for(1e-3, p)
    rate = (1.31e3 + 15.1e-3 * 340e3) / 0.45
    assert h * rate <= 0.75 * 2.7853 + 1e-12 and n == 7
    assert substeps_for(1e-3, preset().as_array()) == (2, 0.5e-3)
    assert substeps_for(1e-3, resolve_params({"k": 1e7}).as_array())[0] == 4  # a stiff spring
    # the bound on the fastest mode, against the Jacobian's 4038 1/s at supply pressure
    assert fastest_rate(preset().as_array()) == pytest.approx(4088.0, rel=1e-3)
    # and the plant driven with full fill, then full vent, stays finite and in range
    state = np.array([0.0, 0.0, preset("geometry_fixed").Patm, 0.0])
    for k in range(3000):
        assert advance(state, 2.5 if k < 1500 else -2.5, h, n, 0.0, p)
        assert -1e-3 < state[0] < 0.04
