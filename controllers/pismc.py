"""The paper's PI sliding-mode controller, eqs 17-25 as restored for the bench.

What was restored and why is on the docs' model page (docs/model.md, "The controllers,
as implemented").

Error ``e = x_f - x_D`` with ``x_f`` the measured position through a first-order
low-pass (:class:`pam_gym.controllers.filters.LowPass`, Tustin, 100 Hz). ``de`` and ``dde`` are
backward differences of ``x_f`` (once, twice) minus the reference's analytic velocity
and acceleration; ``ie`` is the backward-rectangle integral of ``e``. With
``l2 = lambda^2`` (the paper squares its tuning number: "10 Hz" -> 100 1/s):

.. math::

    s = \\ddot e + 3 l_2 \\dot e + 3 l_2^2 e + l_2^3 \\textstyle\\int e
    \\qquad (18)

.. math::

    u_{SMC} = \\dddot x_D - 3 l_2 \\ddot e - 3 l_2^2 \\dot e - l_2^3 e
              - \\eta \\, |s| \\, \\mathrm{sat}(s / \\phi)
    \\qquad (24, \\text{minus restored})

.. math::

    u = \\mathrm{clip}\\Big(G \\big(K_p u_{SMC} + K_i \\textstyle\\int u_{SMC}\\,dt\\big),
        \\; \\pm u_{max}\\Big)
    \\qquad (25)

Units: e in m, de in m/s, dde in m/s^2, s in m/s^2, u_SMC in m/s^3, u in V.
``G`` (V per m/s^3) is the one constant the paper omits: eq 24 drops ``1/g_hat`` and
nothing converts m/s^3 into volts; with ``G = 1e-3`` the restored law comes within 25 %
of every Table 4 error on the reconstructed plant (0.82x to 1.19x, seed 0:
``pam-eval --controller pismc``).

Honest note: without ``f_hat`` and ``g_hat`` this law is LINEAR in e, de, dde and ie
plus the jerk feedforward, apart from the small ``eta |s| sat(s/phi)`` term: with the
default gains it is a PID-like law on the filtered error (1.3 V/mm proportional) with a
PI post-compensator, not a model-based sliding-mode design; the reaching argument of
eqs 20-23 needs f_hat and g_hat and so does not carry over to eq 24. The twice
differenced position makes the command noisy: on the lab plant the ``3 l2 dde`` term
(0.39 V per m/s^2 through G Kp) reverses the valve 186 to 423 times per second over the
five experiments, where ``pid`` and ``smc`` reverse it 2 to 134 times
(``pam-eval --controller pismc pid smc``, column ``valve_reversals_per_s`` of
``results.csv``, seed 0).

Anti-windup: conditional integration (clamping) of the PI integral of eq 25: the
sample's ``u_SMC dt`` is not added while the unclipped command exceeds +-u_max and
``u_SMC`` has the same sign (it would drive the integral further into saturation).
``ie`` (the surface's integral of e) is integrated always, as eq 18 asks.

Start-up: the low-pass starts at rest on the first reading, and the first (second)
sample's difference de (dde) uses zero measured velocity (acceleration): episodes start
at rest.

The ablation ``square_lambda=False`` ("pismc_unsquared") uses ``lambda`` itself where
the law has ``lambda^2``: the traditional integral surface ``(d/dt + lambda)^3 int e``
with the same number, everything else unchanged.

Batches: the state of n rigs is one float64 array (one row per rig: low-pass, the two
differences, the two integrals) and :func:`_pismc_step` runs the law above rig by rig
in compiled code; ``act`` is the case n = 1 (:mod:`pam_gym.controllers.base`).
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
from pam_gym.observation import (
    OBS_A_REF,
    OBS_J_REF,
    OBS_SCALES,
    OBS_V_REF,
    OBS_X_MEAS,
    OBS_X_REF,
)

__all__ = ["PISMC", "PISMCGains", "sat"]

# Columns of a rig's state row.
_LPF = 0  # the position low-pass (3 columns)
_D1 = _LPF + LOWPASS_COLUMNS  # first difference of x_f (3 columns)
_D2 = _D1 + DIFFERENCE_COLUMNS  # second difference (3 columns)
_IE = _D2 + DIFFERENCE_COLUMNS  # int e dt of the surface, m s
_PI = _IE + 1  # int u_SMC dt of eq 25, m/s^2
_COLUMNS = _PI + 1  # then the LAST values
_INF = math.inf


def sat(z: float) -> float:
    """Saturation: z clipped to [-1, 1]."""
    return min(max(z, -1.0), 1.0)


@njit(cache=True)
def _pismc_step(obs: np.ndarray, st: np.ndarray, k: np.ndarray, out: np.ndarray) -> int:
    """One sample of eqs 18, 24, 25 for every rig (row) of ``obs``; returns the number of
    rigs whose command was not finite. ``k``: the constants of :meth:`PISMC._reset_state`."""
    c0, c1, dt = k[0], k[1], k[2]
    l2_3, l2sq_3, l2cube = k[3], k[4], k[5]
    eta, phi, kp, ki, g_v = k[6], k[7], k[8], k[9], k[10]
    u_max, low, high = k[11], k[12], k[13]
    bad = 0
    for i in range(obs.shape[0]):
        x_meas = np.float64(obs[i, OBS_X_MEAS]) * OBS_SCALES[OBS_X_MEAS]
        x_ref = np.float64(obs[i, OBS_X_REF]) * OBS_SCALES[OBS_X_REF]
        v_ref = np.float64(obs[i, OBS_V_REF]) * OBS_SCALES[OBS_V_REF]
        a_ref = np.float64(obs[i, OBS_A_REF]) * OBS_SCALES[OBS_A_REF]
        j_ref = np.float64(obs[i, OBS_J_REF]) * OBS_SCALES[OBS_J_REF]
        x_f = lowpass_step(st, i, _LPF, x_meas, c0, c1)
        v_f = difference_step(st, i, _D1, x_f, dt)
        a_f = difference_step(st, i, _D2, v_f, dt)
        e = x_f - x_ref
        de = v_f - v_ref
        dde = a_f - a_ref
        ie = integrator_peek(st[i, _IE], e, dt, -_INF, _INF)
        st[i, _IE] = ie
        s = dde + l2_3 * de + l2sq_3 * e + l2cube * ie  # eq 18
        u_smc = (
            j_ref - l2_3 * dde - l2sq_3 * de - l2cube * e - eta * abs(s) * clip(s / phi, -1.0, 1.0)
        )  # eq 24
        trial = integrator_peek(st[i, _PI], u_smc, dt, -_INF, _INF)
        u_raw = g_v * (kp * u_smc + ki * trial)  # eq 25
        winding = abs(u_raw) > u_max and u_raw * u_smc > 0.0
        if not winding:
            st[i, _PI] = trial
        integral = st[i, _PI]
        u = clip(g_v * (kp * u_smc + ki * integral), -u_max, u_max)
        L = _COLUMNS
        st[i, L], st[i, L + 1], st[i, L + 2], st[i, L + 3] = e, de, dde, ie
        st[i, L + 4], st[i, L + 5], st[i, L + 6], st[i, L + 7] = s, u_smc, integral, u
        bad += store_action(out, i, u, u_max, low, high)
    return bad


@dataclass(frozen=True)
class PISMCGains:
    """The PISMC's settings: Table 3, with lambda squared as the paper uses it."""

    lpf_cutoff_hz: float = gain(100.0, "Hz", doc="cut-off of the position low-pass (Table 3)",
                                tune=(5.0, 400.0))
    lam: float = gain(
        10.0, "sqrt(1/s)", doc="tuning number lambda; the law uses lambda^2 = 100 1/s",
        tune=(1.0, 40.0),
    )
    phi: float = gain(0.025, "m/s^2", doc="boundary layer of sat(s/phi) (Table 3: 25 mm/s^2)",
                      tune=(1e-4, 10.0))
    eta: float = gain(0.05, "1/s", "nonnegative", doc="switching gain of eq 24 (Table 3)",
                      tune=(1e-4, 10.0))
    kp: float = gain(1.3, "dimensionless", "nonnegative", doc="proportional gain of eq 25",
                     tune=(0.01, 100.0))
    ki: float = gain(0.125, "1/s", "nonnegative", doc="integral gain of eq 25",
                     tune=(1e-4, 100.0))
    gain_v_per_m_s3: float = gain(
        1e-3, "V/(m/s^3)", doc="G: converts u_SMC (m/s^3) to volts (docs/model.md)"
    )
    square_lambda: bool = gain(
        True, "", "bool", doc="True: lambda^2 in eqs 18/24 (the paper); False: the ablation"
    )

    def __post_init__(self) -> None:
        if self.kp == 0.0 and self.ki == 0.0:
            raise ValueError(
                "PISMCGains: kp = ki = 0 gives no output at all (eq 25); pass kp > 0 "
                "(default 1.3) or ki > 0 (default 0.125)"
            )


class PISMC(BaseBatchController):
    """PI sliding-mode controller (eqs 18, 24, 25; the module docstring), for one rig or
    a batch (:class:`pam_gym.controllers.base.BatchController`).

    :param lpf_cutoff_hz: position low-pass cut-off, Hz (100).
    :param lam: lambda, the law uses l2 = lam^2 (10 -> 100 1/s).
    :param phi: boundary layer, m/s^2 (0.025).
    :param eta: switching gain, 1/s (0.05).
    :param kp: proportional gain, dimensionless (1.3).
    :param ki: integral gain, 1/s (0.125).
    :param gain_v_per_m_s3: G, V/(m/s^3) (1e-3).
    :param square_lambda: True for the paper's squared lambda, False for the ablation.
    """

    name = "pismc"
    Gains = PISMCGains
    COLUMNS = _COLUMNS
    #: e m, de m/s, dde m/s^2, int e m s, s m/s^2, u_SMC m/s^3, int u_SMC m/s^2, u V
    LAST = ("e", "de", "dde", "ie", "s", "u_smc", "integral", "u")

    def __init__(self, **overrides: float | bool) -> None:
        super().__init__(**overrides)
        g = self.gains
        self.l2 = g.lam**2 if g.square_lambda else g.lam
        if not g.square_lambda:
            self.name = "pismc_unsquared"
        self._k = np.zeros(14)

    def _reset_state(self) -> None:
        g, l2, dt = self.gains, self.l2, self.dt_s
        c0, c1 = lowpass_coefficients(g.lpf_cutoff_hz, dt)
        self._k = np.array([
            c0, c1, dt,
            3.0 * l2, 3.0 * l2**2, l2**3,
            g.eta, g.phi, g.kp, g.ki, g.gain_v_per_m_s3,
            self.u_max_v, self._low, self._high,
        ])

    def compiled_step(self) -> tuple[Callable[..., int], tuple[np.ndarray, ...]]:
        """``(_pismc_step, (state, constants))``: the law as one numba kernel
        (:meth:`pam_gym.controllers.base.BaseBatchController.compiled_step`)."""
        return _pismc_step, (self._st, self._k)

    def _step(self, obs: np.ndarray, out: np.ndarray) -> int:
        # compiled_step's call written out: act() pays no tuple per sample
        return _pismc_step(obs, self._st, self._k, out)
