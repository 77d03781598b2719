"""The rig tier's fixed-step integrator (the kernel's ``_integrate_rig``: RK4, 10 x 0.1 ms
per 1 ms sample) against a tight ``scipy.integrate.solve_ivp`` (LSODA) solution of the same
equations (:func:`pam_gym.rig_dynamics.rig_rhs`).

What is compared exactly: the spool lag, the I/O latency, the line (its delay as the kernel
resolves it, to a stage step of 0.05 ms, its attenuation and dead volume), heat transfer
and every valve non-ideality (dead band, offset, flow exponent, vent gain, both leaks): the
reference integrates the same ODE, with the spool opening the flow sees written out in
closed form (the lag's exponential, delayed), split at every kink of that input. The
braid's Maxwell-slip elements and the guide friction are elastoplastic: clamped at their
bound, they make the ODE non-smooth, and the reference has no clamp, so they are compared
in their unclamped regime (slip lengths so long that no element reaches its bound; the test
checks that none did). Their clamped regime, at the defaults, is checked by convergence
instead: PISMC's max errors, step overshoot and step steady-state error with 20 and 40
sub-steps per sample are within 3 % of those with 10 (measured: 1.9 % at most, the
sine_1hz max error at 20). The poly7_rest steady-state error is left out: it moves by up
to 27 % (0.030 to 0.038 mm), as much as between seeds (0.030 +- 0.004 mm over seeds 0-2),
because PISMC's chattering closed loop amplifies any rounding difference.

Closed loop on ``sine_1hz`` for 1.5 s: every 1 ms the command comes from the TRUE state
by a simple stable law (as tests/test_integrator.py), the same commands drive the
reference, and both are compared at every sample: within 10 nm in position, 0.05 Pa in
pressure and 0.1 mK in gas temperature (measured: 1.8 nm, 0.016 Pa, 0.005 mK).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

import pam_gym.rig
from pam_gym import kernel
from pam_gym.dynamics import equilibrium_pressure
from pam_gym.env import PAMTrackEnv
from pam_gym.eval.runner import run_episode
from pam_gym.eval.suite import score
from pam_gym.params import preset
from pam_gym.rig import RigConfig
from pam_gym.rig_dynamics import hysteresis_bound, rig_rhs

P = preset()
PA = P.as_array()
PERIOD_S = 1e-3
WINDOW_S = 1.5
KP_V_PER_M = 1000.0
KQ_V_PER_PA = 3e-5

MAX_POSITION_ERROR_M = 10e-9
MAX_PRESSURE_ERROR_PA = 0.05
MAX_TEMPERATURE_ERROR_K = 1e-4
CONVERGED_RELATIVE = 0.03

EXACT = dict(position_noise_m=0.0, position_quantum_m=0.0, pressure_noise_pa=0.0,
             pressure_quantum_pa=0.0)
#: Every element on; the elastoplastic ones with slip lengths far beyond the stroke.
RIG = RigConfig(hysteresis_length_m=50.0, friction_presliding_m=0.5, valve_offset_v=0.01,
                valve_vent_gain=0.9, valve_flow_exponent=1.2, valve_leak_supply_m2=1e-8,
                valve_leak_exhaust_m2=1e-8, io_latency_samples=1, **EXACT)
STATE_SLOTS = [kernel.X, kernel.V, kernel.P, kernel.T_GAS, kernel.F_H1, kernel.F_H2,
               kernel.F_H3, kernel.F_H4, kernel.F_FRIC]


def _command(x_ref: float, x: float, pressure: float) -> float:
    u = KQ_V_PER_PA * (equilibrium_pressure(x_ref, PA) - pressure) + KP_V_PER_M * (x_ref - x)
    return min(max(u, -P.u_max), P.u_max)


def _fixed_step(rig: RigConfig):
    """The env at ``rig`` on sine_1hz: valve commands (n,) and states (n + 1, 9)."""
    env = PAMTrackEnv("sine_1hz", fidelity=rig)
    _, info = env.reset(seed=0)
    sim = env._sim
    n = round(WINDOW_S / PERIOD_S)
    valve = np.empty(n)
    states = np.empty((n + 1, 9))
    states[0] = sim[STATE_SLOTS]
    for k in range(n):
        u = _command(info["x_ref"], info["x"], info["pressure"])
        _, _, _, _, info = env.step(np.array([u / P.u_max]))
        valve[k] = sim[kernel.VALVE_CMD]  # after the I/O latency
        states[k + 1] = sim[STATE_SLOTS]
    stage_s = sim[kernel.H] / 2.0
    return valve, states, sim[kernel.LINE_STAGES] * stage_s, sim[kernel.RIG_Q:kernel.RIG_Q
                                                                  + kernel.N_Q].copy()


def _spool(valve: np.ndarray, tau_s: float):
    """The spool in closed form: s(t) = c_k + (s_k - c_k) exp(-(t - t_k) / tau) on sample k."""
    starts = np.zeros(len(valve) + 1)
    decay = math.exp(-PERIOD_S / tau_s)
    for k, c in enumerate(valve):
        starts[k + 1] = c + (starts[k] - c) * decay

    def at(t: float) -> float:
        if t <= 0.0:
            return 0.0
        k = min(int(t / PERIOD_S), len(valve) - 1)
        return valve[k] + (starts[k] - valve[k]) * math.exp(-(t - k * PERIOD_S) / tau_s)

    return at


def _reference(y0, valve, delay_s, q, phi):
    spool = _spool(valve, 1.0 / (2.0 * math.pi * RIG.valve_bandwidth_hz))
    states = np.empty((len(valve) + 1, 9))
    states[0] = y = y0.copy()
    kink = delay_s % PERIOD_S  # the delayed input bends at t_k + kink
    for k in range(len(valve)):
        t0 = k * PERIOD_S
        for a, b in ((t0, t0 + kink), (t0 + kink, t0 + PERIOD_S)):
            if b - a <= 0.0:
                continue
            sol = solve_ivp(lambda t, z: rig_rhs(z, phi * spool(t - delay_s), PA, q), (a, b), y,
                            method="LSODA", rtol=1e-10,
                            atol=[1e-13, 1e-11, 1e-6, 1e-9, 1e-10, 1e-10, 1e-10, 1e-10, 1e-10])
            assert sol.success, sol.message
            y = sol.y[:, -1]
        states[k + 1] = y
    return states


def test_rig_fixed_step_matches_lsoda_with_every_element_on_and_none_clamped():
    valve, fixed, delay_s, q = _fixed_step(RIG)
    assert delay_s == pytest.approx(1.5e-3)  # 0.5 m / 343 m/s = 1.458 ms, to a sub-step
    exact = _reference(fixed[0], valve, delay_s, q, RIG.line_attenuation)
    # no clamp was reached: the reference (which has none) integrates the same equations
    assert np.all((fixed[:, 2] > P.Patm) & (fixed[:, 2] < P.Ps))
    bounds = np.array([hysteresis_bound(pr, PA, q) for pr in fixed[:, 2]])
    assert np.all(np.abs(fixed[:, 4:8]) < 0.5 * bounds[:, None])
    assert np.all(np.abs(fixed[:, 8]) < 0.5 * RIG.friction_force_n)
    # every element does something here
    assert valve.min() < -0.5 and valve.max() > 0.5  # fills and vents through the dead band
    assert np.abs(fixed[:, 3] - P.T).max() > 1.0  # the gas heats and cools by > 1 K
    assert np.abs(fixed[:, 4]).max() > 0.01  # N
    err_x = np.abs(fixed[:, 0] - exact[:, 0]).max()
    err_p = np.abs(fixed[:, 2] - exact[:, 2]).max()
    err_t = np.abs(fixed[:, 3] - exact[:, 3]).max()
    assert err_x < MAX_POSITION_ERROR_M, err_x
    assert err_p < MAX_PRESSURE_ERROR_PA, err_p
    assert err_t < MAX_TEMPERATURE_ERROR_K, err_t


def _pismc_metrics(substeps: int, monkeypatch) -> dict[str, float]:
    monkeypatch.setattr(pam_gym.rig, "RIG_SUBSTEP_S", PERIOD_S / substeps)
    monkeypatch.setattr(pam_gym.rig, "RIG_MIN_SUBSTEP_S", min(5e-5, PERIOD_S / substeps))
    # 0.5145 m is 1.5 ms, a whole number of sub-steps at 10, 20 and 40: the same delay
    rig = RigConfig(line_length_m=0.5145)
    out = {}
    for exp in ("sine_1hz", "step"):
        metrics = score(run_episode("pismc", exp, 0, fidelity=rig), exp, P)
        for name in ("max_error_mm", "overshoot_mm", "ss_error_mm"):
            if math.isfinite(metrics[name]):
                out[f"{exp} {name}"] = metrics[name]
    return out


def test_rig_metrics_at_the_defaults_are_converged_at_10_substeps(monkeypatch):
    ten = _pismc_metrics(10, monkeypatch)
    assert set(ten) == {"sine_1hz max_error_mm", "step overshoot_mm", "step ss_error_mm"}
    for finer in (20, 40):
        other = _pismc_metrics(finer, monkeypatch)
        off = {k: (ten[k], other[k]) for k in ten
               if abs(other[k] - ten[k]) > CONVERGED_RELATIVE * ten[k]}
        assert not off, f"{finer} sub-steps moved (10, {finer}): {off}"
