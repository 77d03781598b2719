"""The fixed-step integrator (``advance``: RK4, 2 x 0.5 ms per 1 ms sample, zero-order hold)
against a tight ``scipy.integrate.solve_ivp`` (LSODA) solution of the same equations.

Closed loop, each paper reference: every 1 ms the command is computed from the TRUE state
of the fixed-step solution by a simple stable law (see ``_command``); the
same command sequence then drives the reference solver, which integrates each 1 ms
zero-order-hold interval separately from its own previous state. Both solutions are
compared at every sample: within 20 nm in position and 0.1 Pa in pressure (the largest
errors, on the step, are about 10 nm and 0.04 Pa).
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from pam_gym.dynamics import advance, equilibrium_pressure, rhs, substeps_for
from pam_gym.params import preset
from pam_gym.references import PAPER_REFERENCE_IDS, make_reference
from pam_gym.valve import spool_decay

P = preset("reconstructed")
PA = P.as_array()
PERIOD_S = 1e-3
N_SUB, H_SUB = substeps_for(PERIOD_S)

KP_V_PER_M = 1000.0  # position feedback: 1 V per mm of error
KQ_V_PER_PA = 3e-5  # pressure feedback to the static holding pressure: 1 V per 33 kPa
SPOOL_BANDWIDTH_HZ = 109.0  # LS-V05s (the lab default)

# Simulated windows, s: long enough for the step at 0.5 s, for the first poly7 transition
# (0.5-3.0 s) and the turn-around after it, and for poly7_rest's whole 10 s rest and the
# start of its return transition at 13 s.
WINDOW_S = {"sine_0.5hz": 2.0, "sine_1hz": 2.0, "poly7": 3.5, "poly7_rest": 14.0, "step": 2.0}

MAX_POSITION_ERROR_M = 20e-9
MAX_PRESSURE_ERROR_PA = 0.1

RTOL = 1e-10
ATOL = np.array([1e-13, 1e-11, 1e-6, 1e-12])  # m, m/s, Pa, V


def _command(x_ref: float, x: float, pressure: float) -> float:
    """u = clip(KQ (P_hold(x_ref) - P) + KP (x_ref - x), -u_max, u_max), V.

    The pressure term steers the chamber to the static pressure that holds the reference
    position (eq 4 at rest), the position term corrects what that misses. Stable on all
    five references (it tracks to a few mm; accuracy is not the point here).
    """
    u = KQ_V_PER_PA * (equilibrium_pressure(x_ref, PA) - pressure) + KP_V_PER_M * (x_ref - x)
    return min(max(u, -P.u_max), P.u_max)


def _closed_loop_fixed_step(ref_id: str, spool_half: float) -> tuple[np.ndarray, np.ndarray]:
    """Run ``advance`` at 1 kHz; return the commands (n,) and states (n + 1, 4)."""
    ref = make_reference(ref_id)
    n = round(WINDOW_S[ref_id] / PERIOD_S)
    x0 = ref(0.0)[0]
    state = np.array([x0, 0.0, equilibrium_pressure(x0, PA), 0.0])
    commands = np.empty(n)
    states = np.empty((n + 1, 4))
    states[0] = state
    for k in range(n):
        commands[k] = _command(ref(k * PERIOD_S)[0], state[0], state[2])
        assert advance(state, commands[k], H_SUB, N_SUB, spool_half, PA)
        states[k + 1] = state
    return commands, states


def _reference_solution(y0: np.ndarray, commands: np.ndarray, spool_tau_s: float) -> np.ndarray:
    """solve_ivp (LSODA), one call per zero-order-hold interval; states (n + 1, 4)."""
    states = np.empty((len(commands) + 1, 4))
    states[0] = y = y0.copy()
    for k, u in enumerate(commands):
        sol = solve_ivp(
            lambda _t, y, u=u: rhs(y, u, PA, spool_tau_s),
            (0.0, PERIOD_S),
            y,
            method="LSODA",
            rtol=RTOL,
            atol=ATOL,
        )
        assert sol.success, sol.message
        y = sol.y[:, -1]
        states[k + 1] = y
    return states


def _assert_match(fixed: np.ndarray, exact: np.ndarray, commands: np.ndarray) -> None:
    # The reference solver has no pressure clamp: it is a fair reference only if neither
    # solution ever reaches [Patm, Ps]'s bounds.
    for states in (fixed, exact):
        assert np.all(states[:, 2] > P.Patm) and np.all(states[:, 2] < P.Ps)
    # Both valve branches (fill and vent) are exercised.
    assert commands.min() < 0.0 < commands.max()
    position_error = np.abs(fixed[:, 0] - exact[:, 0]).max()
    pressure_error = np.abs(fixed[:, 2] - exact[:, 2]).max()
    assert position_error < MAX_POSITION_ERROR_M
    assert pressure_error < MAX_PRESSURE_ERROR_PA


@pytest.mark.parametrize("ref_id", PAPER_REFERENCE_IDS)
def test_fixed_step_matches_lsoda_within_20_nm_and_0_1_pa_on_paper_reference(ref_id: str) -> None:
    commands, fixed = _closed_loop_fixed_step(ref_id, spool_half=0.0)
    exact = _reference_solution(fixed[0], commands, spool_tau_s=0.0)
    _assert_match(fixed, exact, commands)


def test_fixed_step_with_spool_lag_matches_lsoda_within_20_nm_and_0_1_pa() -> None:
    spool_tau_s = 1.0 / (2.0 * math.pi * SPOOL_BANDWIDTH_HZ)
    spool_half = spool_decay(H_SUB / 2.0, SPOOL_BANDWIDTH_HZ)  # exp(-h / (2 tau))
    commands, fixed = _closed_loop_fixed_step("sine_1hz", spool_half)
    exact = _reference_solution(fixed[0], commands, spool_tau_s)
    _assert_match(fixed, exact, commands)
    # The spool is integrated exactly by advance; LSODA agrees to its tolerance.
    assert np.abs(fixed[:, 3] - exact[:, 3]).max() < 1e-8
    # ... and the lag is really on: the spool trails the command.
    assert np.abs(fixed[1:, 3] - commands).max() > 0.05
