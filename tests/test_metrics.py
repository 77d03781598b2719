"""The scoring metrics (eval.metrics) on synthetic signals with answers known by hand."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from numba import njit

from pam_gym.eval import metrics as m
from pam_gym.eval.experiments import EXPERIMENT_IDS, EXPERIMENTS
from pam_gym.eval.paper import LITERATURE, TABLE4
from pam_gym.params import preset
from pam_gym.references import make_reference
from pam_gym.valve import mass_flow

DT = 1e-3
T = np.arange(0, 6001) * DT  # 0 .. 6 s at 1 kHz, as the env's t_k = k / 1000


def test_tracking_error_is_true_minus_reference() -> None:
    assert np.array_equal(m.tracking_error_m([2.0, 3.0], [1.0, 5.0]), [1.0, -2.0])


def test_max_error_mm_is_max_abs_error_in_window_in_mm() -> None:
    e = np.zeros_like(T)
    e[T < 2.0] = 5e-3  # a big start-up transient outside the window
    e[3000] = -0.7e-3  # t = 3.0 s
    e[4000] = 0.4e-3
    assert m.max_error_mm(T, e, 2.0) == pytest.approx(0.7)
    assert m.max_error_mm(T, e, 0.0) == pytest.approx(5.0)
    assert math.isnan(m.max_error_mm(T, e, None))
    assert math.isnan(m.max_error_mm(T, e, 7.0))  # empty window


def test_window_edges_are_half_open_and_tolerant_to_rounding() -> None:
    t = np.array([0.999999999999, 1.0, 1.5, 2.0 - 1e-13, 2.0])
    assert m.window_mask(t, 1.0, 2.0).tolist() == [True, True, True, False, False]


def test_ss_error_is_max_over_the_union_of_windows() -> None:
    e = np.full_like(T, 1e-3)  # 1 mm everywhere outside the windows
    e[(T >= 1.0) & (T < 2.0)] = 0.02e-3
    e[(T >= 4.0) & (T < 5.0)] = -0.03e-3
    e[1500] = 0.05e-3
    assert m.ss_error_mm(T, e, [(1.0, 2.0), (4.0, 5.0)]) == pytest.approx(0.05)
    assert m.ss_error_mm(T, e, [(4.0, 5.0)]) == pytest.approx(0.03)
    assert math.isnan(m.ss_error_mm(T, e, []))


def test_ss_window_excludes_its_end_sample() -> None:
    e = np.zeros_like(T)
    e[5500] = 1e-3  # t = 5.5 s exactly: outside [5.0, 5.5)
    assert m.ss_error_mm(T, e, [(5.0, 5.5)]) == 0.0


def test_rmse_of_a_sine_is_amplitude_over_root_two() -> None:
    e = 1e-3 * np.sin(2 * np.pi * 1.0 * T)  # whole periods from t = 1 s
    e[:500] = 1.0  # garbage before the window
    assert m.rmse_mm(T, e[: T.size], 1.0) == pytest.approx(1 / math.sqrt(2), rel=1e-3)
    assert m.rmse_mm(T, np.full_like(T, 2e-3)) == pytest.approx(2.0)


def test_overshoot_beyond_target_in_the_step_direction() -> None:
    x = np.full_like(T, 15e-3)
    x[T >= 0.5] = 28e-3
    assert m.overshoot_mm(T, x, 0.5, 15e-3, 28e-3) == 0.0
    x[800] = 28.9e-3  # 0.9 mm beyond the target
    assert m.overshoot_mm(T, x, 0.5, 15e-3, 28e-3) == pytest.approx(0.9)
    # a downward step: going below the target is overshoot, above is not
    y = np.full_like(T, 10e-3)
    y[T < 0.5] = 20e-3
    y[900] = 10.3e-3
    assert m.overshoot_mm(T, y, 0.5, 20e-3, 10e-3) == 0.0
    y[950] = 9.6e-3
    assert m.overshoot_mm(T, y, 0.5, 20e-3, 10e-3) == pytest.approx(0.4)


def test_settling_time_is_when_error_stays_inside_band() -> None:
    e = np.zeros_like(T)
    e[(T >= 0.5) & (T < 0.8)] = 5e-3  # outside the 0.1 mm band up to 0.799 s
    e[1100] = 0.1e-3  # t = 1.1 s: AT the band counts as outside
    assert m.settling_time_s(T, e, 0.5) == pytest.approx(1.101 - 0.5)
    e[1100] = 0.0999e-3
    assert m.settling_time_s(T, e, 0.5) == pytest.approx(0.8 - 0.5)
    assert m.settling_time_s(T, np.zeros_like(T), 0.5) == 0.0


def test_settling_time_is_nan_if_never_settled() -> None:
    e = np.zeros_like(T)
    e[-1] = 1e-3
    assert math.isnan(m.settling_time_s(T, e, 0.5))


def test_mean_abs_voltage() -> None:
    assert m.mean_abs_voltage_v([1.0, -2.0, 0.0, 1.0]) == pytest.approx(1.0)


def test_valve_reversals_count_sign_changes_outside_deadband() -> None:
    u = [0.1, 0.2, -0.1, -0.2, 0.3]  # + + - - + : two reversals
    assert m.valve_reversals_per_s(u, 2.0) == pytest.approx(1.0)
    # through zero (inside the dead band) still one reversal; jitter inside it none
    assert m.valve_reversals_per_s([0.1, 0.0, 0.01, -0.01, -0.1], 1.0) == 1.0
    assert m.valve_reversals_per_s([0.04, -0.04, 0.04, -0.04], 1.0) == 0.0
    assert m.valve_reversals_per_s([0.04, -0.04], 1.0, deadband_v=0.0) == 1.0
    with pytest.raises(ValueError, match="duration_s"):
        m.valve_reversals_per_s(u, 0.0)


def test_air_used_integrates_the_fill_flow_through_the_spool_only() -> None:
    p = preset("reconstructed")
    pa = p.as_array()
    n = 1000  # 1 s (n + 1 samples) fully open against atmospheric chamber pressure: choked
    s = np.full(n + 1, 2.5)
    pr = np.full(n + 1, p.Patm)
    expected_g = mass_flow(2.5, p.Patm, pa) * n * DT * 1e3
    assert m.air_used_g(s, pr, DT, p) == pytest.approx(expected_g, rel=1e-12)
    # by hand: Kav u C1 Cf Ps / sqrt(T), kg/s
    choked = p.Kav * 2.5 * p.C1 * p.Cf * p.Ps / math.sqrt(p.T)
    assert m.air_used_g(s, pr, DT, p) == pytest.approx(choked * 1e3, rel=1e-9)
    # venting (s < 0) draws no supply air
    assert m.air_used_g(-s, pr, DT, p) == 0.0
    with pytest.raises(ValueError, match="one length"):
        m.air_used_g(s, pr[:-1], DT, p)
    with pytest.raises(ValueError, match="dt_s = 0.0 must be > 0"):
        m.air_used_g(s, pr, 0.0, p)


def test_air_used_is_second_order_on_a_lagged_spool() -> None:
    # the spool opening from rest after a step command: s(t) = u (1 - exp(-t / tau)),
    # at a constant choked pressure the flow is Kav s(t) Psi and its integral is exact
    p = preset("reconstructed")
    u, tau, t_end = 2.0, 1.0 / (2.0 * math.pi * 109.0), 0.02
    psi_choked = mass_flow(1.0, p.Patm, p.as_array())  # kg/s per volt of opening
    exact_g = psi_choked * u * (t_end - tau * (1.0 - math.exp(-t_end / tau))) * 1e3
    errors = []
    for dt in (1e-3, 5e-4):
        t = np.arange(round(t_end / dt) + 1) * dt
        spool = u * (1.0 - np.exp(-t / tau))
        errors.append(abs(m.air_used_g(spool, np.full(t.size, p.Patm), dt, p) - exact_g))
    assert errors[0] < 0.01 * exact_g  # 1 kHz sampling: within 1 %
    assert errors[1] == pytest.approx(errors[0] / 4, rel=0.1)  # trapezoid: O(dt^2)


def test_air_used_counts_only_the_open_part_of_a_period_that_crosses_zero() -> None:
    p = preset("reconstructed")
    f = mass_flow(1.0, p.Patm, p.as_array())  # kg/s at 1 V open
    pr = np.full(3, p.Patm)
    # 1 V -> -1 V -> 1 V: the straight line is open for half of each period, and its
    # mean opening there is 0.5 V: a quarter of the 1 V flow over the two periods
    assert m.air_used_g([1.0, -1.0, 1.0], pr, DT, p) == pytest.approx(
        2 * DT * f / 4 * 1e3, rel=1e-12)
    assert m.air_used_g([1.0, -3.0, 0.0], pr, DT, p) == pytest.approx(
        DT * f / 8 * 1e3, rel=1e-12)  # open for a quarter of the first period only


@njit(cache=True)
def _exact_spool_air_kg(u, s, pressure, dt, decay_per_s, p, m):
    """The fill flow integrated over the exact exponential spool of every period
    (u_k held, s from s_{k-1} towards u_k), pressure linear in between, m-point midpoint."""
    total = 0.0
    for k in range(1, u.shape[0]):
        for j in range(m):
            frac = (j + 0.5) / m
            sj = u[k] + (s[k - 1] - u[k]) * math.exp(-frac * dt * decay_per_s)
            if sj > 0.0:
                total += mass_flow(sj, pressure[k - 1] + (pressure[k] - pressure[k - 1]) * frac,
                                   p)
    return total * dt / m


def test_air_used_of_a_chattering_controller_is_the_air_its_lagged_spool_passes() -> None:
    from pam_gym.eval.runner import run_episode

    p = preset("reconstructed")
    tr = run_episode("pismc", "sine_0.5hz", 0)  # reverses the valve ~200 times a second
    lab_decay = 2.0 * math.pi * 109.0  # 1 / tau of the lab valve, 1/s
    exact_g = _exact_spool_air_kg(tr.voltage, tr.spool_voltage, tr.pressure, tr.dt_s,
                                  lab_decay, p.as_array(), 200) * 1e3
    got = m.air_used_g(tr.spool_voltage, tr.pressure, tr.dt_s, p)
    assert got == pytest.approx(exact_g, rel=2e-3)
    assert round(got, 3) == 1.878 and round(exact_g, 3) == 1.879  # the docstring's figures
    # the command itself (the air the metric used to count) is 1.8x too much
    u = tr.voltage[1:]
    command_g = sum(mass_flow(v, pr, p.as_array()) for v, pr in zip(u, tr.pressure[:-1],
                                                                    strict=True)
                    if v > 0.0) * tr.dt_s * 1e3
    assert round(command_g, 2) == 3.32 and command_g > 1.7 * exact_g


def test_experiments_match_the_documented_windows() -> None:
    assert EXPERIMENT_IDS == ("sine_0.5hz", "sine_1hz", "poly7", "poly7_rest", "step")
    starts = {e: EXPERIMENTS[e].max_error_from_s for e in EXPERIMENT_IDS}
    assert starts == {"sine_0.5hz": 2.0, "sine_1hz": 1.0, "poly7": 0.5,
                      "poly7_rest": 0.5, "step": None}
    assert EXPERIMENTS["poly7_rest"].ss_windows_s == ((12.0, 13.0), (24.5, 25.5))
    step = EXPERIMENTS["step"]
    assert step.is_step and step.ss_windows_s == ((5.0, 5.5),)
    for e in EXPERIMENTS.values():
        ref = make_reference(e.reference_id)
        assert ref.duration_s == pytest.approx(e.duration_s)
    ref = make_reference("step")
    assert ref(0.499)[0] == pytest.approx(step.step_from_m)
    assert ref(0.5)[0] == pytest.approx(step.step_target_m)
    # the rests of poly7_rest really are rests in the steady-state windows
    rest = make_reference("poly7_rest").evaluate(np.arange(12.0, 13.0, 0.01))
    assert np.all(rest[:, 1] == 0.0)


def test_paper_figures_are_table_4_and_the_literature() -> None:
    assert {k: (v.max_error_mm, v.ss_error_mm) for k, v in TABLE4.items()} == {
        "sine_0.5hz": (0.71, None), "sine_1hz": (1.9, None), "poly7": (0.37, None),
        "poly7_rest": (0.38, 0.05), "step": (None, 0.05)}
    assert sorted(f.value_mm for f in LITERATURE) == [0.03, 0.75, 1.5]


@given(st.lists(st.floats(-0.05, 0.05), min_size=2, max_size=200), st.integers(0, 199))
def test_rmse_never_exceeds_max_error_and_ss_over_everything_is_max(errs, start) -> None:
    e = np.array(errs)
    t = np.arange(e.size) * DT
    start_s = min(start, e.size - 1) * DT
    mx = m.max_error_mm(t, e, start_s)
    assert m.rmse_mm(t, e, start_s) <= mx * (1 + 1e-12) + 1e-12
    assert m.ss_error_mm(t, e, [(start_s, math.inf)]) == mx
