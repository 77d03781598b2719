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
"""

from __future__ import annotations

from dataclasses import dataclass

from pam_gym.controllers.base import BaseController, gain
from pam_gym.controllers.filters import BackwardDifference, Integrator, LowPass
from pam_gym.observation import Measurement

__all__ = ["PISMC", "PISMCGains", "sat"]


def sat(z: float) -> float:
    """Saturation: z clipped to [-1, 1]."""
    return min(max(z, -1.0), 1.0)


@dataclass(frozen=True)
class PISMCGains:
    """The PISMC's settings: Table 3, with lambda squared as the paper uses it."""

    lpf_cutoff_hz: float = gain(100.0, "Hz", doc="cut-off of the position low-pass (Table 3)")
    lam: float = gain(
        10.0, "sqrt(1/s)", doc="tuning number lambda; the law uses lambda^2 = 100 1/s"
    )
    phi: float = gain(0.025, "m/s^2", doc="boundary layer of sat(s/phi) (Table 3: 25 mm/s^2)")
    eta: float = gain(0.05, "1/s", "nonnegative", doc="switching gain of eq 24 (Table 3)")
    kp: float = gain(1.3, "dimensionless", "nonnegative", doc="proportional gain of eq 25")
    ki: float = gain(0.125, "1/s", "nonnegative", doc="integral gain of eq 25")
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


class PISMC(BaseController):
    """PI sliding-mode controller (eqs 18, 24, 25; the module docstring).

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

    def __init__(self, **overrides: float | bool) -> None:
        super().__init__(**overrides)
        g = self.gains
        self.l2 = g.lam**2 if g.square_lambda else g.lam
        if not g.square_lambda:
            self.name = "pismc_unsquared"
        #: the latest internals (for plots and tests): e, de, dde, ie, s, u_smc, u
        self.last: dict[str, float] = {}

    def _reset_state(self) -> None:
        dt = self.dt_s
        self._lpf = LowPass(self.gains.lpf_cutoff_hz, dt)
        self._d1 = BackwardDifference(dt)
        self._d2 = BackwardDifference(dt)
        self._ie = Integrator(dt)
        self._pi = Integrator(dt)
        self.last = {}

    def _control(self, m: Measurement) -> float:
        g, l2 = self.gains, self.l2
        x_f = self._lpf(m.x_meas)
        v_f = self._d1(x_f)
        a_f = self._d2(v_f)
        e = x_f - m.x_ref
        de = v_f - m.v_ref
        dde = a_f - m.a_ref
        ie = self._ie.step(e)
        s = dde + 3.0 * l2 * de + 3.0 * l2**2 * e + l2**3 * ie  # eq 18
        u_smc = (
            m.j_ref
            - 3.0 * l2 * dde
            - 3.0 * l2**2 * de
            - l2**3 * e
            - g.eta * abs(s) * sat(s / g.phi)
        )  # eq 24
        u_raw = g.gain_v_per_m_s3 * (g.kp * u_smc + g.ki * self._pi.peek(u_smc))  # eq 25
        winding = abs(u_raw) > self.u_max_v and u_raw * u_smc > 0.0
        integral = self._pi.step(u_smc, hold=winding)
        u = self.clip_volts(g.gain_v_per_m_s3 * (g.kp * u_smc + g.ki * integral))
        self.last = {
            "e": e, "de": de, "dde": dde, "ie": ie, "s": s, "u_smc": u_smc, "u": u,
        }
        return u
