"""Reference trajectories x_D(t) with analytic velocity, acceleration and jerk.

Every reference, from the paper's five experiments (docs/model.md, "The five
experiments and their scoring") to the randomised
training family, is ONE representation that plain Python and numba-compiled batched code
evaluate with the same kernel, :func:`evaluate_reference`:

.. math::

    x_D(t) = \\sum_{i=0}^{7} c_{k,i} (t - b_k)^i
             + \\sum_{s} A_s \\sin(\\omega_s t + \\varphi_s),
    \\qquad b_k \\le t < b_{k+1}

- ``breaks`` (K+1,): strictly increasing segment boundaries, s; ``breaks[0] = 0`` and
  ``breaks[-1]`` is the duration. Segments are right-continuous; t beyond either end
  uses the first or last segment's polynomial.
- ``coefs`` (K, 8): polynomial coefficients of each segment in LOCAL time
  ``tau = t - breaks[k]``, in m / s^i.
- ``sines`` (S, 3): rows ``(amplitude m, angular frequency rad/s, phase rad)`` in GLOBAL
  time t; S may be 0.

All units are SI (m, s).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "DEFAULT_MAX_REST_S",
    "MIN_REST_S",
    "MAX_REF_ACCEL_M_S2",
    "MAX_REF_SPEED_M_S",
    "MAX_STEP_M",
    "PAPER_AMPLITUDE_M",
    "PAPER_HIGH_M",
    "PAPER_LOW_M",
    "PAPER_OFFSET_M",
    "PAPER_REFERENCE_IDS",
    "PAPER_STEP_TIME_S",
    "REFERENCE_IDS",
    "WORKSPACE_MAX_M",
    "WORKSPACE_MIN_M",
    "Reference",
    "evaluate_reference",
    "evaluate_reference_many",
    "evaluate_segment",
    "find_segment",
    "next_segment",
    "hold",
    "make_reference",
    "poly7_moves",
    "poly7_transition_coefs",
    "random_reference",
    "sine",
    "smooth_spline",
    "step",
]

WORKSPACE_MIN_M = 2e-3
"""Lowest position a random reference visits, m (the muscle reaches 0 at supply pressure)."""
WORKSPACE_MAX_M = 34e-3
"""Highest position a random reference visits, m (the muscle reaches 37.8 mm)."""
MAX_REF_SPEED_M_S = 0.085
"""Speed limit of the smooth random references, m/s (1 Hz, 12.7 mm sine: 0.080 m/s)."""
MAX_REF_ACCEL_M_S2 = 0.6
"""Acceleration limit of the smooth random references, m/s^2 (1 Hz sine: 0.50 m/s^2)."""
MAX_STEP_M = 20e-3
"""Largest jump of a random step reference, m."""

PAPER_REFERENCE_IDS: tuple[str, ...] = ("sine_0.5hz", "sine_1hz", "poly7", "poly7_rest", "step")
REFERENCE_IDS: tuple[str, ...] = PAPER_REFERENCE_IDS + ("random",)

# The paper's levels (inches on its rig: 5/8, 1/2, 1/8 and 9/8 in), m, and its step time.
PAPER_OFFSET_M = 15.88e-3
"""Offset of the paper's sines and level before its step, m."""
PAPER_AMPLITUDE_M = 12.7e-3
"""Amplitude of the paper's sines, m."""
PAPER_LOW_M = 3.18e-3
"""Low setpoint of the paper's 7th-order moves (offset - amplitude), m."""
PAPER_HIGH_M = 28.58e-3
"""High setpoint of the 7th-order moves (offset + amplitude) and the step's target, m."""
PAPER_STEP_TIME_S = 0.5
"""Time of the paper's step from PAPER_OFFSET_M to PAPER_HIGH_M, s."""

_N_COEFS = 8
# Peaks of the 7th-order transition s(u): max s' = 35/16 (u = 1/2), max |s''| = 84 sqrt5/25.
_S7_PEAK_SPEED = 35.0 / 16.0
_S7_PEAK_ACCEL = 84.0 * math.sqrt(5.0) / 25.0
_LIMIT_MARGIN = 0.95  # random references aim at 95 % of the speed and acceleration limits


# --- the kernel -----------------------------------------------------------------------
@njit(cache=True, inline="always")
def find_segment(breaks: NDArray[np.float64], t: float) -> int:
    """Index k of the segment that holds time t: the last k with ``breaks[k] <= t``.

    Clipped to [0, K - 1] (K = ``breaks.size - 1`` segments), so t before the start
    uses the first segment and t at or after the end the last one.

    :param breaks: segment boundaries (K+1,), s. :param t: time, s.
    """
    k = np.searchsorted(breaks, t, side="right") - 1
    return min(max(k, 0), breaks.shape[0] - 2)


@njit(cache=True, inline="always")
def next_segment(breaks: NDArray[np.float64], k: int, t: float) -> int:
    """:func:`find_segment` of t, searched forward from segment k, which starts at or
    before t (``breaks[k] <= t``, or k = 0).

    A run whose time only grows (an episode) keeps its current segment and moves it on
    with this scan, one comparison per step in the common case, instead of searching
    every step; it returns exactly what :func:`find_segment` returns.

    :param breaks: segment boundaries (K+1,), s. :param k: a segment starting at or
        before t. :param t: time, s.
    """
    last = breaks.shape[0] - 2
    while k < last and breaks[k + 1] <= t:
        k += 1
    return k


@njit(cache=True, inline="always")
def evaluate_segment(
    breaks: NDArray[np.float64],
    coefs: NDArray[np.float64],
    sines: NDArray[np.float64],
    k: int,
    t: float,
) -> tuple[float, float, float, float]:
    """x_D and its first three derivatives at time t, with the polynomial of segment k.

    :param breaks: segment boundaries (K+1,), s
    :param coefs: local-time polynomial coefficients (K, 8), m / s^i
    :param sines: sine terms (S, 3): amplitude m, angular frequency rad/s, phase rad
    :param k: segment index (:func:`find_segment` of t)
    :param t: time, s
    :return: (x m, v m/s, a m/s^2, j m/s^3)
    """
    tau = t - breaks[k]
    c = coefs[k]
    x = 0.0
    v = 0.0
    a = 0.0
    j = 0.0
    for i in range(_N_COEFS - 1, -1, -1):  # Horner for p and its derivatives
        x = x * tau + c[i]
        if i >= 1:
            v = v * tau + i * c[i]
        if i >= 2:
            a = a * tau + i * (i - 1) * c[i]
        if i >= 3:
            j = j * tau + i * (i - 1) * (i - 2) * c[i]
    for s in range(sines.shape[0]):
        amp = sines[s, 0]
        w = sines[s, 1]
        arg = w * t + sines[s, 2]
        sn = math.sin(arg)
        cs = math.cos(arg)
        x += amp * sn
        v += amp * w * cs
        a -= amp * w * w * sn
        j -= amp * w * w * w * cs
    return x, v, a, j


@njit(cache=True, inline="always")
def evaluate_reference(
    breaks: NDArray[np.float64], coefs: NDArray[np.float64], sines: NDArray[np.float64], t: float
) -> tuple[float, float, float, float]:
    """Evaluate x_D and its first three derivatives at time t.

    :func:`evaluate_segment` on :func:`find_segment`'s segment.

    :param breaks: segment boundaries (K+1,), s
    :param coefs: local-time polynomial coefficients (K, 8), m / s^i
    :param sines: sine terms (S, 3): amplitude m, angular frequency rad/s, phase rad
    :param t: time, s
    :return: (x m, v m/s, a m/s^2, j m/s^3)
    """
    return evaluate_segment(breaks, coefs, sines, find_segment(breaks, t), t)


@njit(cache=True)
def evaluate_reference_many(
    breaks: NDArray[np.float64],
    coefs: NDArray[np.float64],
    sines: NDArray[np.float64],
    t_array: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Evaluate :func:`evaluate_reference` at every time of ``t_array`` (n,), s.

    :return: array (n, 4) of columns x m, v m/s, a m/s^2, j m/s^3
    """
    out = np.empty((t_array.shape[0], 4))
    for i in range(t_array.shape[0]):
        x, v, a, j = evaluate_reference(breaks, coefs, sines, t_array[i])
        out[i, 0] = x
        out[i, 1] = v
        out[i, 2] = a
        out[i, 3] = j
    return out


# --- the container --------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Reference:
    """An immutable reference trajectory: piecewise polynomial plus sine terms.

    The arrays are copied to contiguous float64 and made read-only at construction, and
    validated once (shapes, finiteness, breaks strictly increasing from 0). Equality is
    identity (arrays have no single truth value). Outside [0, duration_s] the first or
    last segment's polynomial is extrapolated; callers should stay inside.

    :param name: label used in logs and tables
    :param breaks: segment boundaries (K+1,), s; ``breaks[0] = 0``, ``breaks[-1]`` = duration
    :param coefs: coefficients (K, 8) of each segment in local time ``t - breaks[k]``, m/s^i
    :param sines: sine terms (S, 3): amplitude m, angular frequency rad/s, phase rad
    """

    name: str
    breaks: NDArray[np.float64]
    coefs: NDArray[np.float64]
    sines: NDArray[np.float64]

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"Reference name must be a non-empty str, got {self.name!r}")
        arrays = {}
        for field_name in ("breaks", "coefs", "sines"):
            arr = np.array(getattr(self, field_name), dtype=np.float64)  # a private copy
            if field_name == "sines" and arr.size == 0:
                arr = np.zeros((0, 3))
            if not np.all(np.isfinite(arr)):
                raise ValueError(
                    f"Reference {self.name!r}: {field_name} contains NaN or inf; "
                    "every entry must be a finite number"
                )
            arrays[field_name] = np.ascontiguousarray(arr)
        breaks, coefs, sines = arrays["breaks"], arrays["coefs"], arrays["sines"]
        if breaks.ndim != 1 or breaks.size < 2:
            raise ValueError(
                f"Reference {self.name!r}: breaks must be a 1-D array of at least 2 times, "
                f"got shape {breaks.shape}"
            )
        if breaks[0] != 0.0:
            raise ValueError(
                f"Reference {self.name!r}: breaks must start at 0.0 s, got {breaks[0]}; "
                "shift the time axis so the reference starts at t = 0"
            )
        if np.any(np.diff(breaks) <= 0.0):
            raise ValueError(
                f"Reference {self.name!r}: breaks must be strictly increasing, got {breaks}; "
                "drop zero-length segments"
            )
        if coefs.shape != (breaks.size - 1, _N_COEFS):
            raise ValueError(
                f"Reference {self.name!r}: coefs must have shape (K, 8) = "
                f"({breaks.size - 1}, 8) for {breaks.size} breaks, got {coefs.shape}; "
                "pad lower-degree polynomials with zeros"
            )
        if sines.ndim != 2 or sines.shape[1] != 3:
            raise ValueError(
                f"Reference {self.name!r}: sines must have shape (S, 3) "
                f"(amplitude m, omega rad/s, phase rad), got {sines.shape}"
            )
        for field_name, arr in arrays.items():
            arr.setflags(write=False)
            object.__setattr__(self, field_name, arr)

    @property
    def duration_s(self) -> float:
        """Length of the reference, s (``breaks[-1]``)."""
        return float(self.breaks[-1])

    def __call__(self, t: float) -> tuple[float, float, float, float]:
        """Return (x m, v m/s, a m/s^2, j m/s^3) at time t (s)."""
        return evaluate_reference(self.breaks, self.coefs, self.sines, float(t))

    def evaluate(self, t: ArrayLike) -> NDArray[np.float64]:
        """Evaluate at the times ``t`` (s, any shape, flattened): array (n, 4) of x, v, a, j."""
        t_arr = np.ascontiguousarray(np.asarray(t, dtype=np.float64).ravel())
        return evaluate_reference_many(self.breaks, self.coefs, self.sines, t_arr)

    def table(self, dt_s: float) -> NDArray[np.float64]:
        """Samples at ``k * dt_s`` for k = 0..round(duration_s / dt_s): array (n, 4) of x, v, a, j.

        :param dt_s: sample period, s
        """
        dt_s = _positive("dt_s", dt_s, "the sample period in seconds, e.g. 1e-3")
        n = round(self.duration_s / dt_s)
        return self.evaluate(np.arange(n + 1) * dt_s)

    def __repr__(self) -> str:
        return (
            f"Reference(name={self.name!r}, duration_s={self.duration_s:g}, "
            f"segments={self.coefs.shape[0]}, sines={self.sines.shape[0]})"
        )


# --- validation helpers ---------------------------------------------------------------
def _finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} = {value} must be a finite number")
    return value


def _positive(name: str, value: float, hint: str) -> float:
    value = _finite(name, value)
    if value <= 0.0:
        raise ValueError(f"{name} = {value} must be > 0; pass {hint}")
    return value


def _nonnegative(name: str, value: float, hint: str) -> float:
    value = _finite(name, value)
    if value < 0.0:
        raise ValueError(f"{name} = {value} must be >= 0; pass {hint}")
    return value


def _constant_row(x_m: float) -> NDArray[np.float64]:
    row = np.zeros(_N_COEFS)
    row[0] = x_m
    return row


# --- constructors ---------------------------------------------------------------------
def sine(
    offset_m: float,
    amplitude_m: float,
    freq_hz: float,
    duration_s: float,
    phase_rad: float = 0.0,
    name: str = "sine",
) -> Reference:
    """x_D(t) = offset_m + amplitude_m sin(2 pi freq_hz t + phase_rad), for duration_s (s).

    :param offset_m: mean position, m
    :param amplitude_m: amplitude, m (>= 0; use phase_rad = pi to invert)
    :param freq_hz: frequency, Hz (> 0)
    :param duration_s: length, s (> 0)
    :param phase_rad: phase at t = 0, rad
    """
    offset_m = _finite("offset_m", offset_m)
    amplitude_m = _nonnegative("amplitude_m", amplitude_m, "phase_rad = pi to invert the sine")
    freq_hz = _positive("freq_hz", freq_hz, "the frequency in Hz, e.g. 0.5")
    duration_s = _positive("duration_s", duration_s, "the reference length in seconds")
    phase_rad = _finite("phase_rad", phase_rad)
    return Reference(
        name,
        np.array([0.0, duration_s]),
        _constant_row(offset_m)[None, :],
        np.array([[amplitude_m, 2.0 * math.pi * freq_hz, phase_rad]]),
    )


def poly7_transition_coefs(x_from: float, x_to: float, T: float) -> NDArray[np.float64]:
    """Local-time coefficients (8,) of the paper's 7th-order transition.

    .. math:: x(\\tau) = x_{from} + (x_{to} - x_{from}) (35u^4 - 84u^5 + 70u^6 - 20u^7),
              \\quad u = \\tau / T

    Velocity, acceleration and jerk are zero at both ends.

    :param x_from: start position, m
    :param x_to: end position, m
    :param T: transition time, s (> 0)
    """
    x_from = _finite("x_from", x_from)
    d = _finite("x_to", x_to) - x_from
    T = _positive("T", T, "the transition time in seconds, e.g. 2.5")
    c = np.zeros(_N_COEFS)
    c[0] = x_from
    c[4:] = d * np.array([35.0, -84.0, 70.0, -20.0]) / T ** np.arange(4, 8)
    return c


def _moves(
    setpoints: Sequence[float],
    transitions: Sequence[float],
    rests: Sequence[float],
    hold_start_s: float,
    name: str,
) -> Reference:
    """Hold, then transition i from setpoints[i] to setpoints[i+1] and rest rests[i]."""
    durations = [hold_start_s] if hold_start_s > 0.0 else []
    rows = [_constant_row(setpoints[0])] if hold_start_s > 0.0 else []
    for i, (t_move, t_rest) in enumerate(zip(transitions, rests, strict=True)):
        durations.append(t_move)
        rows.append(poly7_transition_coefs(setpoints[i], setpoints[i + 1], t_move))
        if t_rest > 0.0:
            durations.append(t_rest)
            rows.append(_constant_row(setpoints[i + 1]))
    breaks = np.concatenate([[0.0], np.cumsum(durations)])
    return Reference(name, breaks, np.array(rows), np.zeros((0, 3)))


def poly7_moves(
    setpoints_m: Sequence[float],
    transition_s: float,
    rest_s: float = 0.0,
    hold_start_s: float = 0.0,
    name: str = "poly7_moves",
) -> Reference:
    """Point-to-point moves with 7th-order transitions (:func:`poly7_transition_coefs`).

    Hold ``setpoints_m[0]`` for ``hold_start_s``, then for each next setpoint: transition
    over ``transition_s``, rest ``rest_s``. Zero-length segments are omitted; the reference
    ends at the end of the last rest (or of the last transition if ``rest_s == 0``).

    :param setpoints_m: positions visited in order, m (at least 2)
    :param transition_s: time of each transition, s (> 0)
    :param rest_s: rest after each transition, s (>= 0)
    :param hold_start_s: initial hold at ``setpoints_m[0]``, s (>= 0)
    """
    setpoints = [_finite(f"setpoints_m[{i}]", x) for i, x in enumerate(setpoints_m)]
    if len(setpoints) < 2:
        raise ValueError(
            f"setpoints_m has {len(setpoints)} entries, needs at least 2 (start and target); "
            "use hold() for a constant reference"
        )
    transition_s = _positive("transition_s", transition_s, "the transition time in seconds")
    rest_s = _nonnegative("rest_s", rest_s, "0.0 for no rest")
    hold_start_s = _nonnegative("hold_start_s", hold_start_s, "0.0 for no initial hold")
    n = len(setpoints) - 1
    return _moves(setpoints, [transition_s] * n, [rest_s] * n, hold_start_s, name)


def _piecewise_constant(
    times_s: Sequence[float], levels_m: Sequence[float], duration_s: float, name: str
) -> Reference:
    """levels_m[0] until times_s[0], levels_m[i+1] from times_s[i] on, up to duration_s."""
    breaks = np.concatenate([[0.0], times_s, [duration_s]])
    return Reference(name, breaks, np.array([_constant_row(x) for x in levels_m]), np.zeros((0, 3)))


def step(
    x0_m: float, x1_m: float, t_step_s: float, duration_s: float, name: str = "step"
) -> Reference:
    """x0_m before t_step_s, x1_m from t_step_s on (right-continuous); derivatives zero.

    :param x0_m: initial level, m
    :param x1_m: level after the step, m
    :param t_step_s: step time, s (0 < t_step_s < duration_s)
    :param duration_s: length, s
    """
    x0_m, x1_m = _finite("x0_m", x0_m), _finite("x1_m", x1_m)
    duration_s = _positive("duration_s", duration_s, "the reference length in seconds")
    t_step_s = _finite("t_step_s", t_step_s)
    if not 0.0 < t_step_s < duration_s:
        raise ValueError(
            f"t_step_s = {t_step_s} must lie in (0, duration_s = {duration_s}); "
            "use hold() for a reference without a step"
        )
    return _piecewise_constant([t_step_s], [x0_m, x1_m], duration_s, name)


def hold(x_m: float, duration_s: float, name: str = "hold") -> Reference:
    """Constant position x_m (m) for duration_s (s)."""
    x_m = _finite("x_m", x_m)
    duration_s = _positive("duration_s", duration_s, "the reference length in seconds")
    return _piecewise_constant([], [x_m], duration_s, name)


def smooth_spline(
    knots_t: Sequence[float],
    knots_x: Sequence[float],
    knots_v: Sequence[float] | None = None,
    name: str = "spline",
) -> Reference:
    """A C^3 curve through knots: septic Hermite segments with zero acc/jerk at the knots.

    Segment k is the degree-7 polynomial with position and velocity ``knots_x``,
    ``knots_v`` at both of its knots and zero acceleration and jerk there, so x, v, a and j
    are continuous everywhere. With ``knots_v = None`` the velocities are zero and each
    segment is the 7th-order transition of :func:`poly7_transition_coefs`. In u = tau/h,

    .. math:: x = x_0 + v_0 h u + R (35u^4 - 84u^5 + 70u^6 - 20u^7)
                  + S (-15u^4 + 39u^5 - 34u^6 + 10u^7)

    with R = x_1 - x_0 - v_0 h and S = (v_1 - v_0) h.

    :param knots_t: knot times, s, strictly increasing from 0 (the last is the duration)
    :param knots_x: positions at the knots, m
    :param knots_v: velocities at the knots, m/s (default: zeros)
    """
    t = np.asarray(knots_t, dtype=np.float64)
    x = np.asarray(knots_x, dtype=np.float64)
    v = np.zeros_like(x) if knots_v is None else np.asarray(knots_v, dtype=np.float64)
    if t.ndim != 1 or t.size < 2 or x.shape != t.shape or v.shape != t.shape:
        raise ValueError(
            f"knots_t, knots_x, knots_v must be 1-D of one length >= 2, got shapes "
            f"{t.shape}, {x.shape}, {v.shape}"
        )
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x)) and np.all(np.isfinite(v))):
        raise ValueError("knots_t, knots_x and knots_v must be finite (found NaN or inf)")
    if t[0] != 0.0 or np.any(np.diff(t) <= 0.0):
        raise ValueError(
            f"knots_t must start at 0.0 s and be strictly increasing, got {t}; "
            "shift the times to start at 0 and drop repeated knots"
        )
    h = np.diff(t)
    r = x[1:] - x[:-1] - v[:-1] * h
    s = (v[1:] - v[:-1]) * h
    d = np.outer(r, [35.0, -84.0, 70.0, -20.0]) + np.outer(s, [-15.0, 39.0, -34.0, 10.0])
    coefs = np.zeros((h.size, _N_COEFS))
    coefs[:, 0] = x[:-1]
    coefs[:, 1] = v[:-1]
    coefs[:, 4:] = d / h[:, None] ** np.arange(4, 8)
    return Reference(name, t, coefs, np.zeros((0, 3)))


# --- the five paper experiments (Table 4) -------------------------------------------
_PAPER_BUILDERS: dict[str, Callable[[], Reference]] = {
    "sine_0.5hz": lambda: sine(PAPER_OFFSET_M, PAPER_AMPLITUDE_M, 0.5, 10.0, name="sine_0.5hz"),
    "sine_1hz": lambda: sine(PAPER_OFFSET_M, PAPER_AMPLITUDE_M, 1.0, 6.0, name="sine_1hz"),
    "poly7": lambda: poly7_moves(
        [PAPER_LOW_M, PAPER_HIGH_M, PAPER_LOW_M, PAPER_HIGH_M, PAPER_LOW_M], 2.5, 0.0, 0.5,
        name="poly7",
    ),
    "poly7_rest": lambda: poly7_moves(
        [PAPER_LOW_M, PAPER_HIGH_M, PAPER_LOW_M], 2.5, 10.0, 0.5, "poly7_rest"
    ),
    "step": lambda: step(PAPER_OFFSET_M, PAPER_HIGH_M, PAPER_STEP_TIME_S, 6.0, name="step"),
}


# --- the randomised training family ---------------------------------------------------
def _transition_time_min(distance_m: float) -> float:
    """Shortest 7th-order transition over distance_m within the random-reference limits, s."""
    v_lim = _LIMIT_MARGIN * MAX_REF_SPEED_M_S
    a_lim = _LIMIT_MARGIN * MAX_REF_ACCEL_M_S2
    return max(_S7_PEAK_SPEED * distance_m / v_lim, math.sqrt(_S7_PEAK_ACCEL * distance_m / a_lim))


def _truncated(ref: Reference, duration_s: float) -> Reference:
    """The reference cut at duration_s (<= ref.duration_s); local-time polynomials keep."""
    k = int(np.searchsorted(ref.breaks, duration_s, side="left"))  # segments 0..k-1 survive
    k = min(k, ref.coefs.shape[0])  # duration_s may exceed the last break by rounding
    breaks = np.append(ref.breaks[:k], duration_s)
    return Reference(ref.name, breaks, ref.coefs[:k], ref.sines)


def _random_sine(rng: np.random.Generator, duration_s: float) -> Reference:
    freq = rng.uniform(0.1, 1.2)
    w = 2.0 * math.pi * freq
    a_max = min(
        0.5 * (WORKSPACE_MAX_M - WORKSPACE_MIN_M),
        _LIMIT_MARGIN * MAX_REF_SPEED_M_S / w,
        _LIMIT_MARGIN * MAX_REF_ACCEL_M_S2 / w**2,
    )
    amp = rng.uniform(1e-3, a_max)
    offset = rng.uniform(WORKSPACE_MIN_M + amp, WORKSPACE_MAX_M - amp)
    phase = rng.uniform(0.0, 2.0 * math.pi)
    return sine(offset, amp, freq, duration_s, phase, name="random_sine")


#: Longest rest of the ``moves`` kind by default, s (the training family's U(0.2, 3) s).
DEFAULT_MAX_REST_S = 3.0
#: Shortest rest of the ``moves`` kind, s: the lower end of its rest draw.
MIN_REST_S = 0.2


def _random_moves(rng: np.random.Generator, duration_s: float,
                  max_rest_s: float = DEFAULT_MAX_REST_S) -> Reference:
    hold_start = rng.uniform(0.0, 1.0)
    setpoints = [rng.uniform(WORKSPACE_MIN_M, WORKSPACE_MAX_M)]
    transitions: list[float] = []
    rests: list[float] = []
    t = hold_start
    while t < duration_s:
        setpoints.append(rng.uniform(WORKSPACE_MIN_M, WORKSPACE_MAX_M))
        distance = abs(setpoints[-1] - setpoints[-2])
        transitions.append(max(rng.uniform(0.5, 3.0), _transition_time_min(distance)))
        rests.append(rng.uniform(MIN_REST_S, max_rest_s) if rng.uniform() < 0.5 else 0.0)
        t += transitions[-1] + rests[-1]
    ref = _moves(setpoints, transitions, rests, hold_start, "random_moves")
    return _truncated(ref, duration_s)


def _random_steps(rng: np.random.Generator, duration_s: float) -> Reference:
    n_steps = int(rng.integers(1, 5))
    gaps = rng.uniform(0.5, 1.5, n_steps + 1)
    times = duration_s * np.cumsum(gaps)[:-1] / gaps.sum()
    levels = [rng.uniform(WORKSPACE_MIN_M, WORKSPACE_MAX_M)]
    for _ in range(n_steps):
        lo = max(WORKSPACE_MIN_M, levels[-1] - MAX_STEP_M)
        hi = min(WORKSPACE_MAX_M, levels[-1] + MAX_STEP_M)
        levels.append(rng.uniform(lo, hi))
    return _piecewise_constant(times, levels, duration_s, "random_steps")


def _random_spline(rng: np.random.Generator, duration_s: float) -> Reference:
    n_seg = max(1, math.ceil(duration_s / rng.uniform(1.0, 3.0)))
    gaps = rng.uniform(0.6, 1.4, n_seg)
    knots_t = np.concatenate([[0.0], duration_s * np.cumsum(gaps) / gaps.sum()])
    knots_t[-1] = duration_s
    knots_x = rng.uniform(WORKSPACE_MIN_M + 2e-3, WORKSPACE_MAX_M - 2e-3, n_seg + 1)
    knots_v = np.zeros(n_seg + 1)
    chord = (knots_x[2:] - knots_x[:-2]) / (knots_t[2:] - knots_t[:-2])
    knots_v[1:-1] = rng.uniform(0.0, 1.0, n_seg - 1) * chord
    ref = smooth_spline(knots_t, knots_x, knots_v, name="random_spline")
    # Shrink about the workspace centre if a dense check finds a limit exceeded.
    centre = 0.5 * (WORKSPACE_MIN_M + WORKSPACE_MAX_M)
    half = 0.5 * (WORKSPACE_MAX_M - WORKSPACE_MIN_M)
    samples = ref.evaluate(np.linspace(0.0, duration_s, int(duration_s / 1e-3) + 2))
    peaks = np.abs(samples).max(axis=0)
    scale = min(
        1.0,
        0.98 * half / np.abs(samples[:, 0] - centre).max(),
        _LIMIT_MARGIN * MAX_REF_SPEED_M_S / max(peaks[1], 1e-12),
        _LIMIT_MARGIN * MAX_REF_ACCEL_M_S2 / max(peaks[2], 1e-12),
    )
    if scale == 1.0:
        return ref
    coefs = scale * ref.coefs
    coefs[:, 0] += (1.0 - scale) * centre
    return Reference(ref.name, ref.breaks, coefs, ref.sines)


_RANDOM_KINDS = (_random_sine, _random_moves, _random_steps, _random_spline)


def random_reference(rng: np.random.Generator, duration_s: float = 10.0,
                     max_rest_s: float = DEFAULT_MAX_REST_S) -> Reference:
    """Draw a training reference from the randomised family, using only ``rng``.

    The same generator state gives identical arrays bit for bit. One of four kinds is
    drawn with equal probability (U = uniform; positions in mm, workspace
    [WORKSPACE_MIN_M, WORKSPACE_MAX_M] = [2, 34] mm):

    ============  ===========================================================================
    kind          distribution
    ============  ===========================================================================
    ``sine``      f ~ U(0.1, 1.2) Hz; amplitude ~ U(1, A_max(f)) with A_max the largest
                  within the workspace and 95 % of the speed/acceleration limits;
                  offset ~ U(2 + A, 34 - A); phase ~ U(0, 2 pi)
    ``moves``     hold ~ U(0, 1) s at a setpoint ~ U(2, 34), then 7th-order transitions to
                  new setpoints ~ U(2, 34) of time ~ U(0.5, 3) s (lengthened to meet 95 %
                  of the limits), each followed with probability 1/2 by a rest
                  ~ U(0.2, max_rest_s) s (default 3 s; the paper's poly7_rest rests 10 s,
                  ``max_rest_s=10`` trains for such rests)
    ``steps``     1-4 steps at times splitting the duration by weights ~ U(0.5, 1.5);
                  start level ~ U(2, 34), each next level ~ U within 20 mm and the workspace
    ``spline``    :func:`smooth_spline` through knots spaced ~ duration / ceil(duration /
                  U(1, 3)) s (weights ~ U(0.6, 1.4)), positions ~ U(4, 32), interior knot
                  velocities = U(0, 1) x the chord slope, zero at both ends; shrunk towards
                  18 mm if a 1 ms check finds 98 % of the workspace or 95 % of a limit
                  exceeded
    ============  ===========================================================================

    Smooth kinds keep |v| <= MAX_REF_SPEED_M_S (0.085 m/s) and |a| <= MAX_REF_ACCEL_M_S2
    (0.6 m/s^2); steps jump by at most MAX_STEP_M (20 mm) with zero derivatives. The draws
    are continuous, so a random reference is none of the five evaluation experiments.

    :param rng: the only source of randomness
    :param duration_s: length, s (> 0)
    :param max_rest_s: longest rest of the ``moves`` kind, s (>= MIN_REST_S = 0.2). The
        default draws exactly the references it always drew, bit for bit. A rest is cut at
        ``duration_s`` like the rest of the reference: a long rest needs a long episode.
    :return: a Reference named ``random_<kind>``
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError(
            f"rng must be a numpy.random.Generator, got {type(rng).__name__}; "
            "pass e.g. np.random.default_rng(seed)"
        )
    duration_s = _positive("duration_s", duration_s, "the reference length in seconds")
    max_rest_s = _finite("max_rest_s", max_rest_s)
    if max_rest_s < MIN_REST_S:
        raise ValueError(f"max_rest_s = {max_rest_s:g} s must be >= {MIN_REST_S:g} s, the "
                         "shortest rest; pass e.g. 10.0 for rests as long as the paper's")
    kind = _RANDOM_KINDS[int(rng.integers(len(_RANDOM_KINDS)))]
    if kind is _random_moves:
        return _random_moves(rng, duration_s, max_rest_s)
    return kind(rng, duration_s)


def make_reference(ref: str | Reference, rng: np.random.Generator | None = None) -> Reference:
    """Resolve a reference id from REFERENCE_IDS, or pass a Reference through.

    :param ref: ``"sine_0.5hz"``, ``"sine_1hz"``, ``"poly7"``, ``"poly7_rest"``, ``"step"``
        (the paper's experiments), ``"random"`` (:func:`random_reference`), or a Reference
    :param rng: generator for ``"random"`` (required there, ignored otherwise)
    """
    if isinstance(ref, Reference):
        return ref
    if not isinstance(ref, str):
        raise TypeError(
            f"reference must be an id (str) or a pam_gym.references.Reference, got "
            f"{type(ref).__name__}; build one with sine(), poly7_moves(), step(), hold(), "
            "smooth_spline() or Reference(name, breaks, coefs, sines)"
        )
    if ref in _PAPER_BUILDERS:
        return _PAPER_BUILDERS[ref]()
    if ref == "random":
        if rng is None:
            raise ValueError(
                "reference 'random' needs rng: pass a numpy.random.Generator, e.g. "
                "make_reference('random', np.random.default_rng(0))"
            )
        return random_reference(rng)
    raise ValueError(
        f"unknown reference {ref!r}; valid ids: {', '.join(REFERENCE_IDS)} "
        "(or pass a pam_gym.references.Reference, built with sine(), poly7_moves(), step(), "
        "hold(), smooth_spline() or Reference(name, breaks, coefs, sines))"
    )
