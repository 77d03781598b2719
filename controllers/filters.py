"""Discrete filters shared by the controllers: low-pass, backward difference, integrator.

Each is a small stateful object for ONE signal sampled every ``dt_s`` seconds; ``reset``
clears it. All values are plain floats in whatever SI unit the signal has.

==========================  ==================================================================
filter                      discrete form (sample k, period dt)
==========================  ==================================================================
:class:`LowPass`            first-order ``wc / (s + wc)``, bilinear (Tustin) with the cut-off
                            pre-warped, so the -3 dB point is exactly ``cutoff_hz``
:class:`BackwardDifference` ``d_k = (u_k - u_{k-1}) / dt``; 0 on the first sample
:class:`Integrator`         backward rectangle ``y_k = clip(y_{k-1} + u_k dt, lo, hi)``
                            (clamping anti-windup), with optional freezing of a sample
==========================  ==================================================================
"""

from __future__ import annotations

import math

__all__ = ["LowPass", "BackwardDifference", "Integrator", "check_sample_time"]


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

    The first sample after :meth:`reset` initialises the filter at steady state on that
    input (no start-up transient) unless ``reset(initial)`` gave a value.

    :param cutoff_hz: -3 dB frequency, Hz; must be below the Nyquist frequency 1/(2 dt).
    :param dt_s: sample time, s.
    """

    def __init__(self, cutoff_hz: float, dt_s: float) -> None:
        dt = check_sample_time(dt_s)
        fc = float(cutoff_hz)
        if not math.isfinite(fc) or fc <= 0.0 or fc >= 0.5 / dt:
            raise ValueError(
                f"cutoff_hz = {cutoff_hz!r} must lie in (0, {0.5 / dt:g}) Hz, below the "
                f"Nyquist frequency of dt_s = {dt:g} s; lower the cut-off or the sample time"
            )
        omega = math.tan(math.pi * fc * dt)
        self.cutoff_hz = fc
        self.dt_s = dt
        self.c0 = omega / (1.0 + omega)
        self.c1 = (1.0 - omega) / (1.0 + omega)
        self._y = 0.0
        self._u = 0.0
        self._primed = False

    def reset(self, initial: float | None = None) -> None:
        """Forget the past; with ``initial``, start at rest on that value."""
        self._primed = initial is not None
        self._y = self._u = 0.0 if initial is None else float(initial)

    def __call__(self, u: float) -> float:
        """Filter one sample and return the output (unit of ``u``)."""
        if not self._primed:
            self._y = self._u = u
            self._primed = True
            return u
        self._y = self.c1 * self._y + self.c0 * (u + self._u)
        self._u = u
        return self._y


class BackwardDifference:
    """Derivative estimate ``d_k = (u_k - u_{k-1}) / dt`` (unit of u per second).

    The first sample after :meth:`reset` has no predecessor and returns ``initial``
    (default 0: the controllers start at rest).

    :param dt_s: sample time, s.
    """

    def __init__(self, dt_s: float) -> None:
        self.dt_s = check_sample_time(dt_s)
        self._prev = 0.0
        self._primed = False
        self._initial = 0.0

    def reset(self, initial: float = 0.0) -> None:
        """Forget the past; the next sample returns ``initial``."""
        self._primed = False
        self._initial = float(initial)

    def __call__(self, u: float) -> float:
        """Difference one sample."""
        if not self._primed:
            self._prev = u
            self._primed = True
            return self._initial
        d = (u - self._prev) / self.dt_s
        self._prev = u
        return d


class Integrator:
    """Backward-rectangle integral with clamping anti-windup.

    .. math:: y_k = \\mathrm{clip}(y_{k-1} + u_k \\Delta t, \\; lo, \\; hi)

    ``step(u, hold=True)`` leaves the integral unchanged for that sample (conditional
    integration, used by the controllers while their output is saturated).

    :param dt_s: sample time, s.
    :param lo: lower clamp (unit of u times s); ``-math.inf`` for none.
    :param hi: upper clamp; ``math.inf`` for none.
    """

    def __init__(self, dt_s: float, lo: float = -math.inf, hi: float = math.inf) -> None:
        self.dt_s = check_sample_time(dt_s)
        if math.isnan(lo) or math.isnan(hi) or lo > hi:
            raise ValueError(f"integrator clamp [lo, hi] = [{lo}, {hi}] needs lo <= hi")
        self.lo = float(lo)
        self.hi = float(hi)
        self._y = 0.0

    def reset(self, initial: float = 0.0) -> None:
        """Set the integral to ``initial`` (clamped)."""
        self._y = min(max(float(initial), self.lo), self.hi)

    def peek(self, u: float) -> float:
        """The value a :meth:`step` with ``u`` would give, without taking it."""
        return min(max(self._y + u * self.dt_s, self.lo), self.hi)

    def step(self, u: float, hold: bool = False) -> float:
        """Integrate one sample (unless ``hold``) and return the integral."""
        if not hold:
            self._y = self.peek(u)
        return self._y
