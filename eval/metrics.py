"""Scoring metrics: pure functions on recorded arrays.

The windows and figures are those of the docs' model page, "The five experiments and
their scoring".

Inputs are SI (s, m, V, Pa absolute); each function's name carries the unit of its
result (mm, s, V, 1/s, g). The tracking error is ``e = x - x_D``: the TRUE contraction
(``info["x"]``) minus the reference, never the sensor reading.

Windows select samples by their time stamps. A window ``[start, end)`` is half-open and
is tested with a tolerance of :data:`TIME_TOL_S` (1 ns), so that time stamps computed as
``k * dt`` (or accumulated) do not move a sample across an edge by rounding. A metric
over an empty selection is NaN.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from pam_gym.params import PAMParams
from pam_gym.valve import mass_flow

__all__ = [
    "REVERSAL_DEADBAND_V",
    "SETTLING_BAND_M",
    "TIME_TOL_S",
    "air_used_g",
    "max_error_mm",
    "mean_abs_voltage_v",
    "overshoot_mm",
    "rmse_mm",
    "settling_time_s",
    "ss_error_mm",
    "tracking_error_m",
    "valve_reversals_per_s",
    "window_mask",
]

TIME_TOL_S = 1e-9
"""Tolerance on window edges, s."""
SETTLING_BAND_M = 0.1e-3
"""Settling band of the step response, m: |e| < 0.1 mm (the paper's "sub 100 um")."""
REVERSAL_DEADBAND_V = 0.05
"""Commands with |u| below this (V) count as "closed" and neither start nor end a reversal."""

_MM = 1e3  # m -> mm
_G = 1e3  # kg -> g


def _arr(a: ArrayLike) -> NDArray[np.float64]:
    return np.asarray(a, dtype=np.float64).ravel()


def tracking_error_m(x_m: ArrayLike, x_ref_m: ArrayLike) -> NDArray[np.float64]:
    """Tracking error e = x - x_D, m (positive: contracted beyond the reference).

    :param x_m: true contraction, m
    :param x_ref_m: reference x_D, m
    """
    return _arr(x_m) - _arr(x_ref_m)


def window_mask(t_s: ArrayLike, start_s: float = 0.0, end_s: float = math.inf) -> NDArray:
    """Boolean mask of the samples with start_s <= t < end_s (1 ns tolerance).

    :param t_s: sample times, s
    :param start_s: window start, s (inclusive)
    :param end_s: window end, s (exclusive); inf for "to the end of the run"
    """
    t = _arr(t_s)
    return (t >= start_s - TIME_TOL_S) & (t < end_s - TIME_TOL_S)


def _max_abs_mm(error_m: NDArray[np.float64], mask: NDArray) -> float:
    if not mask.any():
        return math.nan
    return float(np.max(np.abs(error_m[mask]))) * _MM


def max_error_mm(t_s: ArrayLike, error_m: ArrayLike, start_s: float | None) -> float:
    """Maximum absolute tracking error over t >= start_s, mm (Table 4, "Max. Error").

    :param t_s: sample times, s
    :param error_m: tracking error x - x_D, m
    :param start_s: start of the max-error window, s; None (no such window) gives NaN
    """
    if start_s is None:
        return math.nan
    return _max_abs_mm(_arr(error_m), window_mask(t_s, start_s))


def ss_error_mm(
    t_s: ArrayLike, error_m: ArrayLike, windows_s: Sequence[tuple[float, float]]
) -> float:
    """Steady-state error: max |x - x_D| over the union of the windows, mm (Table 4, "S.S.").

    :param t_s: sample times, s
    :param error_m: tracking error, m
    :param windows_s: half-open windows ``[(start, end), ...]``, s; none gives NaN
    """
    t = _arr(t_s)
    mask = np.zeros(t.shape, dtype=bool)
    for start, end in windows_s:
        mask |= window_mask(t, start, end)
    return _max_abs_mm(_arr(error_m), mask)


def rmse_mm(t_s: ArrayLike, error_m: ArrayLike, start_s: float = 0.0) -> float:
    """Root-mean-square tracking error over t >= start_s, mm.

    The harness passes the max-error window's start, or 0 (the whole run) for an
    experiment without one (the step, where the RMSE then includes the step itself).

    :param t_s: sample times, s
    :param error_m: tracking error, m
    :param start_s: window start, s
    """
    e = _arr(error_m)[window_mask(t_s, start_s)]
    if e.size == 0:
        return math.nan
    return float(np.sqrt(np.mean(e * e))) * _MM


def overshoot_mm(
    t_s: ArrayLike, x_m: ArrayLike, step_time_s: float, from_m: float, target_m: float
) -> float:
    """Overshoot of a step response, mm: how far x goes beyond the target, 0 if never.

    Measured from ``step_time_s`` on, in the step's direction (sign of target - from):
    max over those samples of ``(x - target) * direction``, floored at 0.

    :param t_s: sample times, s
    :param x_m: true contraction, m
    :param step_time_s: time of the step, s
    :param from_m: level before the step, m
    :param target_m: level after the step, m
    """
    mask = window_mask(t_s, step_time_s)
    if not mask.any():
        return math.nan
    direction = 1.0 if target_m >= from_m else -1.0
    beyond = (_arr(x_m)[mask] - target_m) * direction
    return max(0.0, float(beyond.max())) * _MM


def settling_time_s(
    t_s: ArrayLike, error_m: ArrayLike, step_time_s: float, band_m: float = SETTLING_BAND_M
) -> float:
    """Time after the step until |x - x_D| stays below band_m for the rest of the run, s.

    It is the time of the first sample after the last one at or outside the band, minus
    ``step_time_s``; 0 if no sample from the step on is outside the band. NaN when the
    error is outside the band at the last sample (it never settles within the run): NaN
    rather than inf so that means over seeds and CSV readers treat it as missing.

    :param t_s: sample times, s
    :param error_m: tracking error, m
    :param step_time_s: time of the step, s
    :param band_m: settling band, m (default 0.1 mm)
    """
    t = _arr(t_s)
    mask = window_mask(t, step_time_s)
    t_after = t[mask]
    if t_after.size == 0:
        return math.nan
    outside = np.flatnonzero(np.abs(_arr(error_m)[mask]) >= band_m)
    if outside.size == 0:
        return 0.0
    last = outside[-1]
    if last == t_after.size - 1:
        return math.nan
    return float(t_after[last + 1] - step_time_s)


def mean_abs_voltage_v(voltage_v: ArrayLike) -> float:
    """Mean |u| of the valve commands, V (control effort).

    :param voltage_v: the command applied at each control step, V
    """
    u = _arr(voltage_v)
    return float(np.mean(np.abs(u))) if u.size else math.nan


def valve_reversals_per_s(
    voltage_v: ArrayLike, duration_s: float, deadband_v: float = REVERSAL_DEADBAND_V
) -> float:
    """Valve reversals per second: sign changes of the command, 1/s (chatter).

    Commands with |u| < deadband_v are dropped first; a reversal is a change of sign
    between consecutive remaining commands (fill -> vent or vent -> fill), so hovering
    around 0 V inside the deadband counts nothing and 0.1 V -> 0 V -> -0.1 V counts one.

    :param voltage_v: the command applied at each control step, V
    :param duration_s: length of the run, s (> 0)
    :param deadband_v: dead band, V (default 0.05 V)
    """
    if not duration_s > 0.0:
        raise ValueError(f"duration_s = {duration_s} must be > 0 (the run's length in s)")
    u = _arr(voltage_v)
    signs = np.sign(u[np.abs(u) >= deadband_v])
    return float(np.count_nonzero(signs[1:] != signs[:-1])) / duration_s


@njit(cache=True)
def _fill_mass_kg(spool_v, pressure_pa, dt_s, p):
    total = 0.0
    prev_s = 0.0
    prev_f = 0.0
    for i in range(spool_v.shape[0]):
        s = spool_v[i]
        f = mass_flow(s, pressure_pa[i], p) if s > 0.0 else 0.0
        if i > 0:
            if prev_s >= 0.0 and s >= 0.0:
                total += 0.5 * (prev_f + f)  # open (or closed) all period: trapezoid
            elif prev_s > 0.0:
                total += 0.5 * prev_f * prev_s / (prev_s - s)  # closes at the zero crossing
            elif s > 0.0:
                total += 0.5 * f * s / (s - prev_s)  # opens at the zero crossing
        prev_s = s
        prev_f = f
    return total * dt_s


def air_used_g(
    spool_voltage_v: ArrayLike, pressure_pa: ArrayLike, dt_s: float, params: PAMParams
) -> float:
    """Air drawn from the supply, g: the filling mass flow through the valve's actual
    spool opening, integrated over the run.

    The spool opening ``s_k`` and the chamber pressure ``P_k`` are sampled at t_k = k dt
    (a :class:`~pam_gym.eval.runner.Trace`'s ``spool_voltage`` and ``pressure``); the
    flow is :func:`pam_gym.valve.mass_flow` (eqs 7-13, fill branch: Pu = Ps, Pd = P_k),
    counted where the spool opens to the supply (s > 0; venting, s <= 0, draws nothing
    from it). Between two samples the spool is taken as the straight line from
    ``s_{k-1}`` to ``s_k``: a period with both ends open is the trapezoid
    ``dt (mdot_{k-1} + mdot_k) / 2``; a period in which the line crosses zero counts
    only its open part, ``dt mdot_open s_open / (2 (|s_{k-1}| + |s_k|))`` with the
    open end's flow ``mdot_open`` and opening ``s_open``, times 10^3 (kg -> g).

    The spool, not the command: the lab valve's spool follows the command with a
    first-order lag (109 Hz, time constant 1.46 ms), so a command that reverses every
    period or two opens the valve only part of the way, and integrating the command
    counted air the valve never passed (PISMC, ``sine_0.5hz``, seed 0: 3.32 g from the
    command, 1.878 g here; the exact exponential spool within each period gives 1.879
    g: ``tests/test_metrics.py``). For a valve without lag the recorded spool is the
    command held over the period ending at each sample, and the rule spreads each
    command over the two periods beside its sample.

    :param spool_voltage_v: spool opening at t_0 .. t_n, as the command that holds it, V
    :param pressure_pa: absolute chamber pressure at t_0 .. t_n, Pa
    :param dt_s: control period (sample spacing), s
    :param params: the plant's parameters (valve gain, supply pressure, gas constants)
    """
    u = np.ascontiguousarray(_arr(spool_voltage_v))
    pr = np.ascontiguousarray(_arr(pressure_pa))
    if u.shape != pr.shape:
        raise ValueError(
            f"spool_voltage_v and pressure_pa must have one length (one sample each at "
            f"t_0 .. t_n), got {u.size} and {pr.size}"
        )
    if not dt_s > 0.0:
        raise ValueError(f"dt_s = {dt_s} must be > 0 (the sample spacing in s)")
    return _fill_mass_kg(u, pr, float(dt_s), params.as_array()) * _G
