"""PID on the measured position error, with reference velocity feedforward.

.. math::

    u = \\mathrm{clip}\\Big(K_p e + K_i \\textstyle\\int e\\,dt
        + K_d \\big(\\dot x_D - \\mathrm{LPF}_{f_d}[\\Delta x_{meas} / \\Delta t]\\big)
        + K_v \\dot x_D, \\; \\pm u_{max}\\Big), \\qquad e = x_D - x_{meas}

Units: e in m, u in V; ``kp`` V/m, ``ki`` V/(m s), ``kd`` V/(m/s), ``kv`` V/(m/s).
The derivative acts on the measured velocity (backward difference of the measured
position through a first-order low-pass at ``derivative_cutoff_hz``, Tustin,
:class:`pam_gym.controllers.filters.LowPass`) against the reference's analytic velocity, so a
step in the reference kicks only the proportional term. ``kv`` is the velocity
feedforward: the plant is close to an integrator from the valve to the position (the
chamber pressure integrates the flow, and the position follows the pressure
quasi-statically), so a command proportional to the desired speed does most of the
tracking and feedback corrects the rest. Anti-windup: conditional integration (the
sample's ``e dt`` is not added while the unclipped command is saturated and e would
push it further).

Tuning, on the training family and never on the five evaluation experiments:
Nelder-Mead on the log-gains, on the lab-fidelity reconstructed plant over
``pam_gym.references.random_reference`` seeds 100-115 (6 s each), minimising
``J = mean over smooth references of max|e| (mm) + mean over step references of RMS e
(mm) + mean |u_k - u_{k-1}| (V)``, errors for t >= 0.5 s. The last term (1 mm per V of
step-to-step command change) keeps the valve from chattering: without it the search
buys a little J with much higher kp and kd and a valve that chatters. The search
started from a loop shaping at mid-stroke (kv = 15 V/(m/s), near the inverse of the
open-loop speed per volt; kp = 500 V/m; kd = 30 V/(m/s), a zero near the plant's slow
mode of -13.3 1/s from ``tests/test_physics.py``; ki = 1000 V/(m s)). The defaults are
its result, rounded; no command in the repository reruns the search, and
``pam-eval --controller pid`` scores the defaults.
"""

from __future__ import annotations

from dataclasses import dataclass

from pam_gym.controllers.base import BaseController, gain
from pam_gym.controllers.filters import BackwardDifference, Integrator, LowPass
from pam_gym.observation import Measurement

__all__ = ["PID", "PIDGains"]


@dataclass(frozen=True)
class PIDGains:
    """PID gains, SI: the error in m, the command in V."""

    kp: float = gain(2400.0, "V/m", doc="proportional gain (2400 V/m = 2.4 V/mm)")
    ki: float = gain(4.0e4, "V/(m s)", "nonnegative", doc="integral gain")
    kd: float = gain(44.0, "V/(m/s)", "nonnegative", doc="derivative gain")
    kv: float = gain(17.0, "V/(m/s)", "nonnegative", doc="velocity feedforward gain")
    derivative_cutoff_hz: float = gain(50.0, "Hz", doc="derivative low-pass cut-off")


class PID(BaseController):
    """PID with filtered derivative, clamping anti-windup and velocity feedforward.

    :param kp: V/m. :param ki: V/(m s). :param kd: V/(m/s). :param kv: V/(m/s).
    :param derivative_cutoff_hz: Hz.
    """

    name = "pid"
    Gains = PIDGains

    def _reset_state(self) -> None:
        dt = self.dt_s
        self._diff = BackwardDifference(dt)
        self._lpf = LowPass(self.gains.derivative_cutoff_hz, dt)
        self._int = Integrator(dt)
        self.last: dict[str, float] = {}

    def _control(self, m: Measurement) -> float:
        g = self.gains
        e = m.x_ref - m.x_meas
        v_f = self._lpf(self._diff(m.x_meas))
        u_fixed = g.kp * e + g.kd * (m.v_ref - v_f) + g.kv * m.v_ref
        u_raw = u_fixed + g.ki * self._int.peek(e)
        winding = abs(u_raw) > self.u_max_v and u_raw * e > 0.0
        integral = self._int.step(e, hold=winding)
        u = self.clip_volts(u_fixed + g.ki * integral)
        self.last = {"e": e, "v_f": v_f, "integral": integral, "u": u}
        return u
