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
its result, rounded. That search is not in the repository. ``pam-tune`` is the route
that is (docs/tuning.md): ``pam-tune --controller pid --trials 500 --out
eval/tuned/lab/pid.json`` does not reproduce these defaults but replaces them in the
verdict (``pam-eval --controller pid --gains lab/pid``): on the five experiments, seeds
0-2, the step's overshoot falls from 1.325 to 0.006 mm and the 7th-order trajectory's
maximum error rises from 0.010 to 0.084 mm. ``pam-eval --controller pid`` keeps scoring
these defaults, so that its figures stay comparable with the committed results.

Batches: the state of n rigs is one float64 array (difference, low-pass, integral per
row) and :func:`_pid_step` runs the law rig by rig in compiled code; ``act`` is the case
n = 1 (:mod:`pam_gym.controllers.base`).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numba import njit

from pam_gym.controllers.base import BaseBatchController, gain, store_action
from pam_gym.controllers.filters import (
    DIFFERENCE_COLUMNS,
    LOWPASS_COLUMNS,
    clip,
    difference_step,
    integrator_peek,
    lowpass_coefficients,
    lowpass_step,
)
from pam_gym.observation import OBS_SCALES, OBS_V_REF, OBS_X_MEAS, OBS_X_REF

__all__ = ["PID", "PIDGains"]

# Columns of a rig's state row.
_DIFF = 0  # backward difference of x_meas (3 columns)
_LPF = _DIFF + DIFFERENCE_COLUMNS  # its low-pass (3 columns)
_INT = _LPF + LOWPASS_COLUMNS  # int e dt, m s
_COLUMNS = _INT + 1  # then the LAST values
_INF = math.inf


@njit(cache=True)
def _pid_step(obs: np.ndarray, st: np.ndarray, k: np.ndarray, out: np.ndarray) -> int:
    """One sample of the PID law for every rig (row) of ``obs``; returns the number of
    rigs whose command was not finite. ``k``: the constants of :meth:`PID._reset_state`."""
    c0, c1, dt = k[0], k[1], k[2]
    kp, ki, kd, kv = k[3], k[4], k[5], k[6]
    u_max, low, high = k[7], k[8], k[9]
    bad = 0
    for i in range(obs.shape[0]):
        x_meas = np.float64(obs[i, OBS_X_MEAS]) * OBS_SCALES[OBS_X_MEAS]
        x_ref = np.float64(obs[i, OBS_X_REF]) * OBS_SCALES[OBS_X_REF]
        v_ref = np.float64(obs[i, OBS_V_REF]) * OBS_SCALES[OBS_V_REF]
        e = x_ref - x_meas
        v_f = lowpass_step(st, i, _LPF, difference_step(st, i, _DIFF, x_meas, dt), c0, c1)
        u_fixed = kp * e + kd * (v_ref - v_f) + kv * v_ref
        trial = integrator_peek(st[i, _INT], e, dt, -_INF, _INF)
        u_raw = u_fixed + ki * trial
        winding = abs(u_raw) > u_max and u_raw * e > 0.0
        if not winding:
            st[i, _INT] = trial
        integral = st[i, _INT]
        u = clip(u_fixed + ki * integral, -u_max, u_max)
        L = _COLUMNS
        st[i, L], st[i, L + 1], st[i, L + 2], st[i, L + 3] = e, v_f, integral, u
        bad += store_action(out, i, u, u_max, low, high)
    return bad


@dataclass(frozen=True)
class PIDGains:
    """PID gains, SI: the error in m, the command in V."""

    kp: float = gain(2400.0, "V/m", doc="proportional gain (2400 V/m = 2.4 V/mm)",
                     tune=(100.0, 3e4))
    ki: float = gain(4.0e4, "V/(m s)", "nonnegative", doc="integral gain", tune=(1.0, 1e6))
    kd: float = gain(44.0, "V/(m/s)", "nonnegative", doc="derivative gain", tune=(1.0, 1000.0))
    kv: float = gain(17.0, "V/(m/s)", "nonnegative", doc="velocity feedforward gain",
                     tune=(1.0, 100.0))
    derivative_cutoff_hz: float = gain(50.0, "Hz", doc="derivative low-pass cut-off",
                                       tune=(5.0, 400.0))


class PID(BaseBatchController):
    """PID with filtered derivative, clamping anti-windup and velocity feedforward, for
    one rig or a batch (:class:`pam_gym.controllers.base.BatchController`).

    :param kp: V/m. :param ki: V/(m s). :param kd: V/(m/s). :param kv: V/(m/s).
    :param derivative_cutoff_hz: Hz.
    """

    name = "pid"
    Gains = PIDGains
    COLUMNS = _COLUMNS
    #: e m, filtered velocity m/s, int e m s, u V
    LAST = ("e", "v_f", "integral", "u")

    def __init__(self, **overrides: float) -> None:
        super().__init__(**overrides)
        self._k = np.zeros(10)

    def _reset_state(self) -> None:
        g, dt = self.gains, self.dt_s
        c0, c1 = lowpass_coefficients(g.derivative_cutoff_hz, dt)
        self._k = np.array([c0, c1, dt, g.kp, g.ki, g.kd, g.kv,
                            self.u_max_v, self._low, self._high])

    def compiled_step(self) -> tuple[Callable[..., int], tuple[np.ndarray, ...]]:
        """``(_pid_step, (state, constants))``: the law as one numba kernel
        (:meth:`pam_gym.controllers.base.BaseBatchController.compiled_step`)."""
        return _pid_step, (self._st, self._k)

    def _step(self, obs: np.ndarray, out: np.ndarray) -> int:
        # compiled_step's call written out: act() pays no tuple per sample
        return _pid_step(obs, self._st, self._k, out)
