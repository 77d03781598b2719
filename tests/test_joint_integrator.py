"""The joint's fixed-step integrator (``advance_joint``: RK4, 2 x 0.5 ms per 1 ms sample,
zero-order hold) against a tight ``scipy.integrate.solve_ivp`` (LSODA) solution.

``pam_gym.joint_checks.integrator_agreement`` runs 3 s of closed-loop valve voltages (a
1 Hz sine of 0.4 rad, then a step to -0.3 rad at 2 s; each voltage computed from the
fixed-step TRUE state) and replays them through LSODA, one call per 1 ms interval. The
tolerances are the docs' (docs/joint.md, "Integrator agreement"): 1e-6 rad (20 nm of
cable) and 0.1 Pa at every sample; across a lagged valve's full reversal within a
sub-step (the step) 5e-5 rad and 10 Pa, where eq 13's switch from venting to filling puts
a kink in the flow and RK4 converges at second order.
"""

import math

import numpy as np
import pytest

from pam_gym.joint import JointParams
from pam_gym.joint_checks import (
    ANGLE_TOLERANCE_RAD,
    ANGLE_TOLERANCE_REVERSAL_RAD,
    PRESSURE_TOLERANCE_PA,
    PRESSURE_TOLERANCE_REVERSAL_PA,
    integrator_agreement,
    substep_convergence,
)
from pam_gym.joint_lab import JointLabConfig

JOINT = JointParams()


@pytest.fixture(scope="module")
def no_lag():
    return integrator_agreement(JOINT, math.inf)


@pytest.fixture(scope="module")
def lag():
    return integrator_agreement(JOINT, JointLabConfig.lab().valve_bandwidth_hz)


def _fair(agreement, fixed, exact) -> None:
    # LSODA has no pressure clamp: a fair reference only if neither solution reaches
    # [Patm, Ps]'s bounds; both valves go through fill and vent at full scale.
    for states in (fixed, exact):
        assert np.all(states[:, 2:4] > JOINT.muscle.Patm)
        assert np.all(states[:, 2:4] < JOINT.muscle.Ps)
    assert agreement.u_min == -JOINT.muscle.u_max and agreement.u_max == JOINT.muscle.u_max
    assert agreement.samples == 3000


def test_fixed_step_matches_lsoda_within_1_urad_and_0_1_pa_without_spool_lag(no_lag):
    agreement, fixed, exact = no_lag
    _fair(agreement, fixed, exact)
    assert agreement.angle_error_rad < ANGLE_TOLERANCE_RAD
    assert agreement.pressure_error_pa < PRESSURE_TOLERANCE_PA


def test_fixed_step_with_spool_lag_matches_lsoda_within_1_urad_and_0_1_pa_on_the_sine(lag):
    agreement, fixed, exact = lag
    _fair(agreement, fixed, exact)
    assert agreement.angle_error_sine_rad < ANGLE_TOLERANCE_RAD
    assert agreement.pressure_error_sine_pa < PRESSURE_TOLERANCE_PA
    # the spools are integrated exactly by advance_joint; LSODA agrees to its tolerance
    assert np.abs(fixed[:, 4:6] - exact[:, 4:6]).max() < 1e-8


def test_fixed_step_with_spool_lag_matches_lsoda_within_50_urad_and_10_pa_across_the_reversal(
        lag):
    agreement, _, _ = lag
    assert agreement.angle_error_rad < ANGLE_TOLERANCE_REVERSAL_RAD
    assert agreement.pressure_error_pa < PRESSURE_TOLERANCE_REVERSAL_PA
    # the reversal is what costs the accuracy: the error grows past the tight tolerance
    assert agreement.pressure_error_pa > PRESSURE_TOLERANCE_PA


def test_the_spool_lag_is_really_on_in_the_lagged_run(lag, no_lag):
    _, fixed, _ = lag
    _, plain, _ = no_lag
    assert np.abs(fixed[1:, 4] - plain[1:, 4]).max() > 0.05


def test_finer_substeps_shrink_the_reversal_error_at_second_order(lag):
    # RK4 across eq 13's kink: halving the sub-step divides the pressure error by about 4
    # (not 16), and 16 sub-steps per sample bring it within the tight tolerance
    _, fixed, exact = lag
    rows = substep_convergence(JOINT, fixed, exact, JointLabConfig.lab().valve_bandwidth_hz)
    assert [n for n, _, _ in rows] == [2, 4, 8, 16]
    pressure = [pr for _, _, pr in rows]
    assert pressure[0] == pytest.approx(_agreement_pressure(lag), rel=1e-12)  # the run itself
    for coarse, fine in zip(pressure, pressure[1:], strict=False):
        assert 2.5 < coarse / fine < 8.0
    assert pressure[-1] < PRESSURE_TOLERANCE_PA and rows[-1][1] < ANGLE_TOLERANCE_RAD


def _agreement_pressure(run) -> float:
    return run[0].pressure_error_pa
