"""Fidelity ``rig``: the lab plus what real PAM rigs have and the paper's model lacks.

The plant of fidelity ``lab`` is the controllers' own nominal model (eqs 1-16) with a
valve lag and sensors, so a controller that inverts that model meets no model error at
all. A :class:`RigConfig` is a :class:`pam_gym.lab.LabConfig` (the same valve lag and
sensors) plus six elements, each switched on or off by its own flag and set by its own
parameters (the docs' model page, docs/model.md, "The rig tier", gives every formula):

=====================  ==============================================  ======================
element (flag)         what it adds                                    defaults
=====================  ==============================================  ======================
``hysteresis``         braid hysteresis, 4 Maxwell-slip elements in    beta 0.03, d_h 1 mm
                       eq 4, breakaway force (beta/4) Pg A(L0) each
``friction``           guide friction, one elastoplastic Coulomb       F_c 1 N, z0 20 um
                       element in eq 4
``line``               the tube between valve and muscle: the flow     L 0.5 m (1.46 ms),
                       sees the spool opening L / 343 m/s late and     phi 0.99, 8 cm^3
                       times phi; a dead volume adds to V(x)
``heat``               the energy equation with a gas temperature      hA 0.2 W/K
                       state instead of eq 6, wall heat transfer hA
``valve_nonideal``     dead band, offset, flow exponent, vent gain,    0.05 V, 0 V, 1, 1,
                       null leaks to supply and exhaust                0 mm^2, 0 mm^2
``io_latency_samples`` the command reaches the valve this many         0
                       control samples late (0 = off)
=====================  ==============================================  ======================

``RigConfig()`` has every element on at these defaults (``gym.make("PAM-Track-v0",
fidelity="rig")``); :meth:`RigConfig.off` switches every element off and is then exactly
fidelity ``lab``, bit for bit (the kernel integrates it as ``lab``). The controllers'
nominal models stay eqs 1-16.

Integration (:func:`rig_substeps`): RK4 with sub-steps of at most :data:`RIG_SUBSTEP_S`
= 0.1 ms (10 per 1 ms sample), the command held over the sample; after each sub-step the
pressure is clamped to [Patm, Ps] and each elastoplastic force to its bound. The line's
delay is a whole number of sub-steps (:func:`line_delay_stages`), read from a ring buffer
of the spool opening at every RK4 stage time, sized for the longest line allowed
(:data:`LINE_LENGTH_MAX_M`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pam_gym._rig_index import (
    N_Q,
    Q_FRIC,
    Q_FRIC_FC,
    Q_FRIC_K,
    Q_HEAT,
    Q_HEAT_HA,
    Q_HYST,
    Q_HYST_K1,
    Q_HYST_W,
    Q_LATENCY,
    Q_LEAK_IN,
    Q_LEAK_OUT,
    Q_LINE,
    Q_LINE_DELAY_S,
    Q_LINE_PHI,
    Q_V_DEAD,
    Q_VALVE,
    Q_VALVE_DB,
    Q_VALVE_NF,
    Q_VALVE_U0,
    Q_VALVE_VENT,
)
from pam_gym.dynamics import substeps_for
from pam_gym.lab import LabConfig
from pam_gym.muscle import force_area

__all__ = [
    "RigConfig",
    "SPEED_OF_SOUND_M_PER_S",
    "LINE_LENGTH_MAX_M",
    "MAX_LINE_DELAY_S",
    "MAX_LATENCY_SAMPLES",
    "HYSTERESIS_FRACTIONS",
    "RIG_SUBSTEP_S",
    "RIG_MIN_SUBSTEP_S",
    "DELAY_RING_SLOTS",
    "rig_substeps",
    "line_delay_stages",
]

#: Speed of sound in the line, m/s: the line's delay is length / this.
SPEED_OF_SOUND_M_PER_S = 343.0
#: Longest line accepted, m (the top of the randomisation range): it sizes the delay ring.
LINE_LENGTH_MAX_M = 2.0
#: Longest line delay, s (5.83 ms).
MAX_LINE_DELAY_S = LINE_LENGTH_MAX_M / SPEED_OF_SOUND_M_PER_S
#: Most control samples the command may take to reach the valve.
MAX_LATENCY_SAMPLES = 2
#: Slip lengths of the four Maxwell-slip elements as fractions of d_h.
HYSTERESIS_FRACTIONS = (0.1, 0.3, 0.6, 1.0)
#: Longest RK4 sub-step of the rig tier, s: 10 per 1 ms sample (metrics are unchanged
#: from 5 to 40 sub-steps per sample).
RIG_SUBSTEP_S = 1e-4
#: Shortest sub-step the delay ring is sized for, s: every control rate up to 10 kHz
#: gives at least this (a period just above 0.1 ms is split in two); only a plant so
#: stiff that it needs more than 20 sub-steps per millisecond goes below, and is refused.
RIG_MIN_SUBSTEP_S = 5e-5
#: Slots of the line's delay ring: the spool opening at every RK4 stage time (half a
#: sub-step apart) over the longest delay at the shortest sub-step, plus the two stages
#: of the sub-step being taken and one to spare.
DELAY_RING_SLOTS = 2 * math.ceil(MAX_LINE_DELAY_S / RIG_MIN_SUBSTEP_S) + 3

_SWITCHES = ("hysteresis", "friction", "line", "heat", "valve_nonideal")


@dataclass(frozen=True)
class RigConfig(LabConfig):
    """The lab (:class:`LabConfig`'s fields, same defaults) plus the rig's elements.

    Each element has a flag (True: on) and its parameters, SI units in the names; a
    parameter of an element that is off is kept but not used.

    :param hysteresis: braid hysteresis (Maxwell-slip, 4 elements). Eq 4 gains
        ``- sum F_h,i``; ``dF_h,i/dt = (w / delta_i) v``, clamped to ``|F_h,i| <= w``,
        ``w = (beta / 4) max(Pg, 0) A(L0)``, ``delta_i = d_h (0.1, 0.3, 0.6, 1.0)``.
    :param hysteresis_beta: beta, the four elements' breakaway force as a fraction of
        the muscle's force Pg A(L0), dimensionless, in [0, 1) (default 0.03: a loop about
        2 mm wide at constant pressure).
    :param hysteresis_length_m: d_h, the slip length of the loosest element, m, > 0
        (default 1 mm).
    :param friction: guide friction (elastoplastic Coulomb). Eq 4 gains ``- F_f``;
        ``dF_f/dt = (F_c / z0) v``, clamped to ``|F_f| <= F_c``.
    :param friction_force_n: F_c, Coulomb force, N, >= 0 (default 1 N).
    :param friction_presliding_m: z0, presliding displacement, m, > 0 (default 20 um).
    :param line: the line between valve and muscle: the flow uses the spool opening
        delayed by ``L / 343 m/s`` and scaled by ``phi``; the chamber volume is
        ``V(x) + V_dead``.
    :param line_length_m: L, m, in [0, 2] (default 0.5 m: 1.46 ms, integrated as 1.5 ms).
    :param line_attenuation: phi, dimensionless, in (0, 1] (default 0.99).
    :param line_dead_volume_m3: V_dead, m^3, >= 0 (default 8 cm^3).
    :param heat: heat transfer: a gas temperature state T_g and the energy equation
        instead of eq 6 (supply and wall at the plant's T); Psi uses the upstream
        temperature (the supply's filling, T_g venting).
    :param heat_transfer_w_per_k: hA, wall heat transfer coefficient times area, W/K,
        >= 0 (default 0.2 W/K: a thermal time constant of about 0.55 s mid-stroke; 0 is
        adiabatic).
    :param valve_nonideal: the valve's open area from the spool opening ``u_s``: zero for
        ``|u_s - u0| <= delta_v``, else
        ``Kav u_max ((|u_s - u0| - delta_v) / (u_max - delta_v))^n_f`` with its sign;
        vent flow times ``vent_gain``; null leak areas to supply and exhaust.
    :param valve_dead_band_v: delta_v, V, >= 0 and below u_max (default 0.05 V).
    :param valve_offset_v: u0, spool null offset, V, |u0| below u_max (default 0).
    :param valve_vent_gain: vent flow factor, dimensionless, > 0 (default 1).
    :param valve_flow_exponent: n_f, dimensionless, > 0 (default 1).
    :param valve_leak_supply_m2: null leak area to the supply, m^2, >= 0 (default 0).
    :param valve_leak_exhaust_m2: null leak area to the exhaust, m^2, >= 0 (default 0).
    :param io_latency_samples: the command reaches the valve this many control samples
        late, an integer in [0, 2] (default 0: off).
    :raises ValueError: a value of the wrong type or outside its range, naming it.
    """

    hysteresis: bool = True
    hysteresis_beta: float = 0.03
    hysteresis_length_m: float = 1e-3
    friction: bool = True
    friction_force_n: float = 1.0
    friction_presliding_m: float = 20e-6
    line: bool = True
    line_length_m: float = 0.5
    line_attenuation: float = 0.99
    line_dead_volume_m3: float = 8e-6
    heat: bool = True
    heat_transfer_w_per_k: float = 0.2
    valve_nonideal: bool = True
    valve_dead_band_v: float = 0.05
    valve_offset_v: float = 0.0
    valve_vent_gain: float = 1.0
    valve_flow_exponent: float = 1.0
    valve_leak_supply_m2: float = 0.0
    valve_leak_exhaust_m2: float = 0.0
    io_latency_samples: int = 0

    def __post_init__(self) -> None:
        super().__post_init__()  # the lab's fields
        for name in _SWITCHES:
            value = getattr(self, name)
            if not isinstance(value, (bool, np.bool_)):
                raise ValueError(
                    f"rig setting {name} = {value!r} must be True or False (the element on "
                    "or off)"
                )
        lat = self.io_latency_samples
        if isinstance(lat, (bool, np.bool_)) or not isinstance(lat, (int, np.integer)) or not (
            0 <= lat <= MAX_LATENCY_SAMPLES
        ):
            raise ValueError(
                f"rig setting io_latency_samples = {lat!r} must be an integer in "
                f"[0, {MAX_LATENCY_SAMPLES}] (whole control samples; 0 switches it off)"
            )
        _check("hysteresis_beta", self.hysteresis_beta, 0.0, 1.0, high_open=True,
               fix="the fraction of the muscle's force the braid holds, e.g. 0.03")
        _check("hysteresis_length_m", self.hysteresis_length_m, 0.0, math.inf, low_open=True,
               fix="a slip length in m, e.g. 1e-3")
        _check("friction_force_n", self.friction_force_n, 0.0, math.inf,
               fix="a Coulomb force in N, e.g. 1.0 (0 or friction=False: none)")
        _check("friction_presliding_m", self.friction_presliding_m, 0.0, math.inf,
               low_open=True, fix="a presliding displacement in m, e.g. 20e-6")
        _check("line_length_m", self.line_length_m, 0.0, LINE_LENGTH_MAX_M,
               fix=f"a length in m up to {LINE_LENGTH_MAX_M:g} (the longest line the delay "
                   "ring holds), e.g. 0.5")
        _check("line_attenuation", self.line_attenuation, 0.0, 1.0, low_open=True,
               fix="a factor in (0, 1], e.g. 0.99")
        _check("line_dead_volume_m3", self.line_dead_volume_m3, 0.0, math.inf,
               fix="a volume in m^3, e.g. 8e-6")
        _check("heat_transfer_w_per_k", self.heat_transfer_w_per_k, 0.0, math.inf,
               fix="hA in W/K, e.g. 0.2 (0: adiabatic)")
        _check("valve_dead_band_v", self.valve_dead_band_v, 0.0, math.inf,
               fix="a dead band in V, e.g. 0.05")
        _check("valve_offset_v", self.valve_offset_v, -math.inf, math.inf,
               fix="a spool null offset in V, e.g. 0.0")
        _check("valve_vent_gain", self.valve_vent_gain, 0.0, math.inf, low_open=True,
               fix="a factor > 0 on the vent flow, e.g. 1.0")
        _check("valve_flow_exponent", self.valve_flow_exponent, 0.0, math.inf,
               low_open=True, fix="an exponent > 0, e.g. 1.0")
        _check("valve_leak_supply_m2", self.valve_leak_supply_m2, 0.0, math.inf,
               fix="an area in m^2, e.g. 0.0 or 3e-8")
        _check("valve_leak_exhaust_m2", self.valve_leak_exhaust_m2, 0.0, math.inf,
               fix="an area in m^2, e.g. 0.0 or 3e-8")

    @classmethod
    def off(cls) -> RigConfig:
        """Every rig element off: exactly fidelity ``lab`` (the lab's defaults)."""
        return cls(hysteresis=False, friction=False, line=False, heat=False,
                   valve_nonideal=False, io_latency_samples=0)

    @property
    def any_on(self) -> bool:
        """Whether some rig element is on (else the env is exactly its lab)."""
        return any(getattr(self, name) for name in _SWITCHES) or self.io_latency_samples > 0

    @property
    def line_delay_s(self) -> float:
        """The line's transport delay L / 343 m/s, s (0 with the line off)."""
        return self.line_length_m / SPEED_OF_SOUND_M_PER_S if self.line else 0.0

    def check_plant(self, u_max_v: float) -> None:
        """Fail if the valve's dead band or offset does not fit the plant's command range.

        :param u_max_v: the plant's valve range, V (``PAMParams.u_max``).
        :raises ValueError: ``delta_v >= u_max`` or ``|u0| >= u_max``.
        """
        if self.valve_dead_band_v >= u_max_v:
            raise ValueError(
                f"rig setting valve_dead_band_v = {self.valve_dead_band_v!r} V must be below "
                f"the plant's valve range u_max = {u_max_v:g} V (else the valve never "
                "opens); pass e.g. 0.05"
            )
        if abs(self.valve_offset_v) >= u_max_v:
            raise ValueError(
                f"rig setting valve_offset_v = {self.valve_offset_v!r} V must be smaller in "
                f"magnitude than the plant's valve range u_max = {u_max_v:g} V; pass e.g. 0.0"
            )

    def as_array(self, p: np.ndarray) -> np.ndarray:
        """Pack the rig's elements for the compiled physics (order of ``_rig_index``).

        A flag is 1.0 (on) or 0.0; the hysteresis breakaway factor
        ``(beta / 4) A(L0)`` (m^2) and the slopes ``1 / delta_i`` (1/m) and ``F_c / z0``
        (N/m) are precomputed; the line's delay is stored in s; areas in m^2.

        :param p: the episode's packed plant (it gives A(L0)).
        """
        q = np.zeros(N_Q)
        q[Q_HYST] = float(self.hysteresis)
        q[Q_HYST_W] = self.hysteresis_beta / 4.0 * force_area(0.0, p)
        for i, frac in enumerate(HYSTERESIS_FRACTIONS):
            q[Q_HYST_K1 + i] = 1.0 / (self.hysteresis_length_m * frac)
        q[Q_FRIC] = float(self.friction)
        q[Q_FRIC_FC] = self.friction_force_n
        q[Q_FRIC_K] = self.friction_force_n / self.friction_presliding_m
        q[Q_LINE] = float(self.line)
        q[Q_LINE_PHI] = self.line_attenuation
        q[Q_LINE_DELAY_S] = self.line_length_m / SPEED_OF_SOUND_M_PER_S
        q[Q_V_DEAD] = self.line_dead_volume_m3
        q[Q_HEAT] = float(self.heat)
        q[Q_HEAT_HA] = self.heat_transfer_w_per_k
        q[Q_VALVE] = float(self.valve_nonideal)
        q[Q_VALVE_U0] = self.valve_offset_v
        q[Q_VALVE_DB] = self.valve_dead_band_v
        q[Q_VALVE_NF] = self.valve_flow_exponent
        q[Q_VALVE_VENT] = self.valve_vent_gain
        q[Q_LEAK_IN] = self.valve_leak_supply_m2
        q[Q_LEAK_OUT] = self.valve_leak_exhaust_m2
        q[Q_LATENCY] = float(self.io_latency_samples)
        return q


def _check(name: str, value: object, low: float, high: float, *, fix: str,
           low_open: bool = False, high_open: bool = False) -> None:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer,
                                                                     np.floating)):
        raise ValueError(f"rig setting {name} = {value!r} must be a real number; pass {fix}")
    v = float(value)
    too_low = v <= low if low_open else v < low
    too_high = v >= high if high_open else v > high
    if math.isnan(v) or too_low or too_high or math.isinf(v):
        lo = "(" if low_open else "["
        hi = ")" if high_open or math.isinf(high) else "]"
        raise ValueError(
            f"rig setting {name} = {value!r} must be finite and in {lo}{low:g}, {high:g}{hi}; "
            f"pass {fix}"
        )


def rig_substeps(period_s: float, p: np.ndarray) -> tuple[int, float]:
    """Number and length (s) of the rig tier's RK4 sub-steps of one control period.

    At most :data:`RIG_SUBSTEP_S` long (10 per 1 ms sample), and never longer than the
    plant's own sub-step (:func:`pam_gym.dynamics.substeps_for`).

    :param period_s: control period, s. :param p: packed plant parameters.
    :raises ValueError: the sub-step would be shorter than :data:`RIG_MIN_SUBSTEP_S`, the
        shortest the line's delay ring is sized for.
    """
    n_lab, _ = substeps_for(period_s, p)
    n = max(n_lab, math.ceil(period_s / RIG_SUBSTEP_S - 1e-9))
    h = period_s / n
    if h < RIG_MIN_SUBSTEP_S * (1.0 - 1e-9):
        raise ValueError(
            f"the rig tier would integrate this plant in sub-steps of {h * 1e6:.3g} us, "
            f"shorter than the {RIG_MIN_SUBSTEP_S * 1e6:g} us its line-delay ring is sized "
            f"for ({n} per control period of {period_s * 1e3:.6g} ms); raise the mass M or "
            "lower the stiffness k, damping c or friction mu, or use fidelity 'lab'"
        )
    return n, h


def line_delay_stages(delay_s: float, h: float) -> int:
    """The line's delay in RK4 stage steps (half a sub-step each): the nearest whole
    number of sub-steps, times two.

    The delay is resolved to a sub-step (0.1 ms at 1 kHz: L = 0.5 m, 1.458 ms, is
    15 sub-steps, 1.5 ms) and not to a stage step: the delayed opening bends where the
    command changed, at a sample boundary plus the delay, and RK4 keeps its order only
    if that bend falls on a sub-step boundary, never inside one (a bend at a sub-step's
    mid-point costs 0.5 Pa against a tight reference solution, 30 times the rest).

    :param delay_s: the line's delay, s. :param h: the sub-step, s.
    """
    return 2 * int(round(delay_s / h))

