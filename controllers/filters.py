"""Discrete filters shared by the controllers: low-pass, backward difference, integrator.

Each filter runs ``n`` independent signals at once (one per rig of a batch), sampled
every ``dt_s`` seconds; ``reset`` clears it. Values are float64 in whatever SI unit the
signal has.

==========================  ==================================================================
filter                      discrete form (sample k, period dt)
==========================  ==================================================================
:class:`LowPass`            first-order ``wc / (s + wc)``, bilinear (Tustin) with the cut-off
                            pre-warped, so the -3 dB point is exactly ``cutoff_hz``
:class:`BackwardDifference` ``d_k = (u_k - u_{k-1}) / dt``; 0 on the first sample
:class:`Integrator`         backward rectangle ``y_k = clip(y_{k-1} + u_k dt, lo, hi)``
                            (clamping anti-windup), with optional freezing of a sample
==========================  ==================================================================

Two layers, one arithmetic. The per-sample kernels (:func:`lowpass_step`,
:func:`difference_step`, :func:`integrator_peek`, :func:`clip`) are numba functions on
one row of a float64 state array; the controllers' compiled laws call them inline, rig
by rig, on the columns of their own state array. The classes are the same kernels
looped over ``n`` signals, for use outside a controller. Because every rig runs the same
kernel on its own row, a signal's output never depends on how many others share the
array.
"""

from __future__ import annotations

import math
import operator

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "LowPass",
    "BackwardDifference",
    "Integrator",
    "check_sample_time",
    "check_batch_size",
    "lowpass_coefficients",
    "clip",
    "lowpass_step",
    "difference_step",
    "integrator_peek",
    "LOWPASS_COLUMNS",
    "DIFFERENCE_COLUMNS",
]

#: State columns of one low-pass signal: output y, previous input u, primed (0 or 1).
LOWPASS_COLUMNS = 3
#: State columns of one backward difference: previous input, primed (0 or 1), first output.
DIFFERENCE_COLUMNS = 3


def check_sample_time(dt_s: float) -> float:
    """Validate a sample time, s: finite and > 0.

    :raises ValueError: otherwise, saying what to pass.
    """
    try:
        dt = float(dt_s)
    except (TypeError, ValueError):
        raise ValueError(f"dt_s = {dt_s!r} must be a number of seconds, e.g. 1e-3") from None
    if not math.isfinite(dt) or dt <= 0.0:
        raise ValueError(f"dt_s = {dt_s!r} must be finite and > 0 (seconds), e.g. 1e-3")
    return dt


def check_batch_size(n: int) -> int:
    """Validate a number of rigs (signals): an integer >= 1.

    :raises TypeError: not an integer (a bool or a float such as 4.0 included).
    :raises ValueError: below 1.
    """
    if isinstance(n, (bool, np.bool_)):
        raise TypeError(f"n = {n!r} must be an integer number of rigs >= 1, not a bool")
    try:
        count = operator.index(n)
    except TypeError:
        raise TypeError(f"n = {n!r} must be an integer number of rigs >= 1, e.g. 1 or "
                        "1024") from None
    if count < 1:
        raise ValueError(f"n = {count} must be >= 1 (the number of rigs, one per row of "
                         "the observation batch)")
    return count


def lowpass_coefficients(cutoff_hz: float, dt_s: float) -> tuple[float, float]:
    """(c0, c1) of :class:`LowPass` for a cut-off (Hz) and sample time (s).

    :raises ValueError: a cut-off outside (0, Nyquist), naming both.
    """
    dt = check_sample_time(dt_s)
    fc = float(cutoff_hz)
    if not math.isfinite(fc) or fc <= 0.0 or fc >= 0.5 / dt:
        raise ValueError(
            f"cutoff_hz = {cutoff_hz!r} must lie in (0, {0.5 / dt:g}) Hz, below the "
            f"Nyquist frequency of dt_s = {dt:g} s; lower the cut-off or the sample time"
        )
    omega = math.tan(math.pi * fc * dt)
    return omega / (1.0 + omega), (1.0 - omega) / (1.0 + omega)


# --- the per-sample kernels ------------------------------------------------------------
@njit(cache=True, inline="always")
def clip(x: float, lo: float, hi: float) -> float:
    """``min(max(x, lo), hi)`` with Python's semantics: ``lo`` only if ``lo > x``, then
    ``hi`` only if ``hi < x`` (so a NaN passes through and -0.0 stays -0.0)."""
    if lo > x:
        x = lo
    if hi < x:
        x = hi
    return x


@njit(cache=True, inline="always")
def lowpass_step(st: np.ndarray, i: int, j: int, u: float, c0: float, c1: float) -> float:
    """One low-pass sample of signal ``i``, state in columns ``j .. j + 2`` of ``st``.

    ``y_k = c1 y_{k-1} + c0 (u_k + u_{k-1})``; an unprimed signal starts at rest on
    ``u`` (returns ``u``).
    """
    if st[i, j + 2] == 0.0:
        st[i, j] = u
        st[i, j + 1] = u
        st[i, j + 2] = 1.0
        return u
    y = c1 * st[i, j] + c0 * (u + st[i, j + 1])
    st[i, j] = y
    st[i, j + 1] = u
    return y


@njit(cache=True, inline="always")
def difference_step(st: np.ndarray, i: int, j: int, u: float, dt: float) -> float:
    """One backward difference ``(u_k - u_{k-1}) / dt`` of signal ``i``, state in columns
    ``j .. j + 2`` of ``st``; an unprimed signal returns its first output (column j + 2)."""
    if st[i, j + 1] == 0.0:
        st[i, j] = u
        st[i, j + 1] = 1.0
        return st[i, j + 2]
    d = (u - st[i, j]) / dt
    st[i, j] = u
    return d


@njit(cache=True, inline="always")
def integrator_peek(y: float, u: float, dt: float, lo: float, hi: float) -> float:
    """The integral after one more sample: ``clip(y + u dt, lo, hi)``."""
    return clip(y + u * dt, lo, hi)


@njit(cache=True)
def _run_lowpass(st: np.ndarray, u: np.ndarray, c0: float, c1: float,
                 out: np.ndarray) -> None:
    for i in range(u.shape[0]):
        out[i] = lowpass_step(st, i, 0, u[i], c0, c1)


@njit(cache=True)
def _run_difference(st: np.ndarray, u: np.ndarray, dt: float, out: np.ndarray) -> None:
    for i in range(u.shape[0]):
        out[i] = difference_step(st, i, 0, u[i], dt)


@njit(cache=True)
def _run_integrator(y: np.ndarray, u: np.ndarray, hold: np.ndarray, dt: float, lo: float,
                    hi: float, commit: bool, out: np.ndarray) -> None:
    for i in range(u.shape[0]):
        value = integrator_peek(y[i], u[i], dt, lo, hi)
        if commit and not hold[i]:
            y[i] = value
        out[i] = value if not commit else y[i]


# --- the array filters -----------------------------------------------------------------
def _signals(u: ArrayLike, n: int, owner: str) -> NDArray[np.float64]:
    """``u`` as a float64 array of shape (n,): one value per signal."""
    arr = np.asarray(u)
    if arr.dtype.kind not in "fiu" or arr.dtype == np.bool_:
        raise TypeError(f"{owner}: the input must be real numbers, got dtype {arr.dtype}")
    if arr.shape != (n,):
        raise ValueError(f"{owner} filters n = {n} signals: pass one value per signal, "
                         f"shape ({n},), got shape {arr.shape}")
    return np.ascontiguousarray(arr, dtype=np.float64)


def _per_signal(value: ArrayLike, n: int, owner: str) -> NDArray[np.float64]:
    """A scalar (the same for every signal) or one value per signal, as float64 (n,)."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape == ():
        return np.full(n, float(arr))
    return _signals(arr, n, owner)


class LowPass:
    """First-order low-pass H(s) = wc / (s + wc), discretised by the bilinear transform.

    .. math::

        y_k = c_1 y_{k-1} + c_0 (u_k + u_{k-1}), \\quad
        \\Omega = \\tan(\\pi f_c \\Delta t), \\;
        c_0 = \\frac{\\Omega}{1 + \\Omega}, \\; c_1 = \\frac{1 - \\Omega}{1 + \\Omega}

    The cut-off is pre-warped (``Omega`` instead of ``wc dt / 2``) so that the discrete
    filter's gain is exactly 1/sqrt(2) at ``cutoff_hz``; its DC gain is 1 and it has a
    zero at the Nyquist frequency (it removes the sample-to-sample toggling of a
    quantised reading). From rest at 0, a unit step gives ``y_k = 1 - (1 - c0) c1^k``.

    The first sample after :meth:`reset` initialises each signal at steady state on its
    input (no start-up transient) unless ``reset(initial)`` gave a value.

    :param cutoff_hz: -3 dB frequency, Hz; must be below the Nyquist frequency 1/(2 dt).
    :param dt_s: sample time, s.
    :param n: number of independent signals.
    """

    def __init__(self, cutoff_hz: float, dt_s: float, n: int = 1) -> None:
        self.dt_s = check_sample_time(dt_s)
        self.c0, self.c1 = lowpass_coefficients(cutoff_hz, self.dt_s)
        self.cutoff_hz = float(cutoff_hz)
        self.n = check_batch_size(n)
        #: per signal: output, previous input, primed (0/1); see :func:`lowpass_step`
        self.state = np.zeros((self.n, LOWPASS_COLUMNS))

    def reset(self, initial: ArrayLike | None = None) -> None:
        """Forget the past; with ``initial`` (one value, or one per signal), start at
        rest on that value."""
        self.state[:] = 0.0
        if initial is not None:
            value = _per_signal(initial, self.n, "LowPass.reset")
            self.state[:, 0] = value
            self.state[:, 1] = value
            self.state[:, 2] = 1.0

    def __call__(self, u: ArrayLike) -> NDArray[np.float64]:
        """Filter one sample of every signal: shape (n,) in, (n,) out (unit of ``u``)."""
        x = _signals(u, self.n, "LowPass")
        out = np.empty(self.n)
        _run_lowpass(self.state, x, self.c0, self.c1, out)
        return out


class BackwardDifference:
    """Derivative estimate ``d_k = (u_k - u_{k-1}) / dt`` (unit of u per second).

    The first sample after :meth:`reset` has no predecessor and returns ``initial``
    (default 0: the controllers start at rest).

    :param dt_s: sample time, s.
    :param n: number of independent signals.
    """

    def __init__(self, dt_s: float, n: int = 1) -> None:
        self.dt_s = check_sample_time(dt_s)
        self.n = check_batch_size(n)
        #: per signal: previous input, primed (0/1), first output; see :func:`difference_step`
        self.state = np.zeros((self.n, DIFFERENCE_COLUMNS))

    def reset(self, initial: ArrayLike = 0.0) -> None:
        """Forget the past; the next sample returns ``initial`` (one value, or one per
        signal)."""
        value = _per_signal(initial, self.n, "BackwardDifference.reset")
        self.state[:] = 0.0
        self.state[:, 2] = value

    def __call__(self, u: ArrayLike) -> NDArray[np.float64]:
        """Difference one sample of every signal: shape (n,) in, (n,) out."""
        x = _signals(u, self.n, "BackwardDifference")
        out = np.empty(self.n)
        _run_difference(self.state, x, self.dt_s, out)
        return out


class Integrator:
    """Backward-rectangle integral with clamping anti-windup.

    .. math:: y_k = \\mathrm{clip}(y_{k-1} + u_k \\Delta t, \\; lo, \\; hi)

    ``step(u, hold)`` leaves a signal's integral unchanged for that sample where
    ``hold`` is True (conditional integration, used by the controllers while their
    output is saturated).

    :param dt_s: sample time, s.
    :param lo: lower clamp (unit of u times s); ``-math.inf`` for none.
    :param hi: upper clamp; ``math.inf`` for none.
    :param n: number of independent signals.
    """

    def __init__(self, dt_s: float, lo: float = -math.inf, hi: float = math.inf,
                 n: int = 1) -> None:
        self.dt_s = check_sample_time(dt_s)
        if math.isnan(lo) or math.isnan(hi) or lo > hi:
            raise ValueError(f"integrator clamp [lo, hi] = [{lo}, {hi}] needs lo <= hi")
        self.lo = float(lo)
        self.hi = float(hi)
        self.n = check_batch_size(n)
        #: the integral of each signal
        self.y = np.zeros(self.n)

    def reset(self, initial: ArrayLike = 0.0) -> None:
        """Set the integrals to ``initial`` (one value, or one per signal; clamped)."""
        value = _per_signal(initial, self.n, "Integrator.reset")
        self.y[:] = np.minimum(np.maximum(value, self.lo), self.hi)

    def peek(self, u: ArrayLike) -> NDArray[np.float64]:
        """The values a :meth:`step` with ``u`` would give, without taking it."""
        x = _signals(u, self.n, "Integrator")
        out = np.empty(self.n)
        _run_integrator(self.y, x, np.zeros(self.n, np.bool_), self.dt_s, self.lo, self.hi,
                        False, out)
        return out

    def step(self, u: ArrayLike, hold: ArrayLike = False) -> NDArray[np.float64]:
        """Integrate one sample of every signal (except where ``hold``) and return the
        integrals; ``hold`` is one bool or one per signal."""
        x = _signals(u, self.n, "Integrator")
        h = np.asarray(hold)
        if h.dtype != np.bool_:
            raise TypeError(f"Integrator.step: hold must be True/False (one, or one per "
                            f"signal), got dtype {h.dtype}")
        h = np.broadcast_to(h, (self.n,)) if h.shape == () else h
        if h.shape != (self.n,):
            raise ValueError(f"Integrator.step: hold must be one bool or shape ({self.n},), "
                             f"got shape {h.shape}")
        out = np.empty(self.n)
        _run_integrator(self.y, x, np.ascontiguousarray(h), self.dt_s, self.lo, self.hi,
                        True, out)
        return out
