"""Domain randomisation: a distribution over plants and sensors, sampled per episode.

A :class:`DomainRandomization` is a frozen set of uniform ranges, one per quantity of
:data:`pam_gym.quantities.QUANTITIES` and under the same name (``payload_kg``,
``stiffness_n_per_mm``, ...: the names of a robustness study's columns and of
``pam-eval --sweep``). ``PAM-Track-v0`` with ``randomize=True`` uses the documented
defaults below and draws one plant per reset from its own ``np_random``; pass a
``DomainRandomization`` to change the ranges, or call :meth:`DomainRandomization.sample`
on its own (a robustness study does) with any ``numpy.random.Generator``.

A range is one of two kinds, and the value says which:

- ``(low, high)``: absolute, in the unit of the name (``payload_kg=(0.45, 1.35)`` is
  0.45 to 1.35 kg, ``supply_kpa_gauge=(290, 390)`` 290 to 390 kPa above atmosphere);
- ``Relative(low, high)``: factors on the nominal value, whatever the nominal plant or
  rig is (``stiffness_n_per_mm=Relative(0.8, 1.2)`` is 80 to 120 % of its ``k``; a
  factor on ``supply_kpa_gauge`` scales the pressure above atmosphere). A relative range
  follows a non-default nominal plant, and a factor on a noise or quantum that the
  nominal rig switches off (fidelity ``ideal``: 0) leaves it off.

Whether a range is physical (a positive payload, a supply above atmosphere, a
non-negative noise) is decided by the model's own validation, which
:meth:`DomainRandomization.check` applies to every corner of the ranges; the env and a
robustness study call it before anything runs.

=========================  ====================  ============================================
field                      default range         what it draws
=========================  ====================  ============================================
``payload_kg``             0.45 .. 1.35          moving mass, kg (nominal 0.45)
``stiffness_n_per_mm``     Relative(0.8, 1.2)    stiffness, N/mm (nominal 9.5)
``supply_kpa_gauge``       290 .. 390            supply pressure, kPa gauge (nominal 340)
``discharge_coefficient``  Relative(0.85, 1.15)  valve discharge coefficient (nominal 0.5898)
``temperature_k``          283 .. 308            air temperature, K (nominal 293.15)
``position_noise_um``      Relative(0.5, 2)      position noise, 1 sigma, um (nominal 3.5)
``pressure_noise_pa``      Relative(0.5, 2)      pressure noise, 1 sigma, Pa (nominal 300)
``damping_n_s_per_mm``     None (off)            viscous damping, N s/mm
``friction_mm_s``          None (off)            pressure-proportional friction, mm s
``valve_bandwidth_hz``     None (off)            valve spool bandwidth, Hz
``position_quantum_um``    None (off)            position resolution, um
``pressure_quantum_pa``    None (off)            pressure resolution, Pa
=========================  ====================  ============================================

Every value is uniform on its range, drawn in the order of the table (one
``rng.uniform(low, high)`` call each): an absolute range is drawn between its bounds
converted to SI, a relative one between its factors, which then scale the nominal value.
A field set to ``None`` is not randomised and draws nothing.

The last five fields are off by default, so ``randomize=True`` (training) draws exactly
the first seven; a robustness study (:mod:`pam_gym.eval.studies`) switches them on. They
come last in the draw order, so switching them on leaves the first seven draws of a seed
unchanged. More damping or friction, or a lighter payload, makes the plant stiffer: the
env then takes more RK4 sub-steps per period (:func:`pam_gym.dynamics.max_stable_substep`)
and runs slower.

At fidelity ``rig`` (a :class:`pam_gym.rig.RigConfig` with some element on),
``randomize=True`` also draws the rig's elements: ``DomainRandomization(rig=
RigRandomization())``, the ranges below (absolute, in the unit of the name, each a
:class:`pam_gym.rig.RigConfig` field), drawn after the twelve fields above in this order
(one ``rng.uniform`` each; the latency ``rng.integers(low, high + 1)``, whole samples).
An element that is switched off keeps its drawn parameters unused; a rig with every
element off draws none of them (it is fidelity ``lab``).

=========================  ====================  ============================================
rig field                  default range         what it draws
=========================  ====================  ============================================
``hysteresis_beta``        0 .. 0.06             braid breakaway force / muscle force
``hysteresis_length_m``    0.0003 .. 0.0015      slip length d_h, m
``friction_force_n``       0 .. 3                guide Coulomb force, N
``line_length_m``          0.2 .. 2              line length, m (delay 0.58 .. 5.83 ms)
``line_dead_volume_m3``    2e-06 .. 3e-05        dead volume, m^3 (2 .. 30 cm^3)
``line_attenuation``       0.95 .. 1             the line's attenuation phi
``heat_transfer_w_per_k``  0.05 .. 1             wall heat transfer hA, W/K
``valve_dead_band_v``      0 .. 0.1              valve dead band, V
``valve_offset_v``         -0.03 .. 0.03         spool null offset, V
``valve_vent_gain``        0.85 .. 1.15          vent flow factor
``valve_flow_exponent``    0.8 .. 1.3            flow exponent n_f
``valve_leak_supply_m2``   0 .. 3e-08            null leak to the supply, m^2 (0 .. 0.03 mm^2)
``valve_leak_exhaust_m2``  0 .. 3e-08            null leak to the exhaust, m^2
``io_latency_samples``     0 .. 2                I/O latency, whole control samples
=========================  ====================  ============================================
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from pam_gym.lab import LabConfig
from pam_gym.params import PAMParams, resolve_params
from pam_gym.quantities import QUANTITIES
from pam_gym.rig import RigConfig

__all__ = ["DomainRandomization", "Relative", "RigRandomization", "resolve_randomization"]


@dataclass(frozen=True)
class Relative:
    """A range as factors on the nominal value: ``Relative(0.8, 1.2)`` draws between 80 %
    and 120 % of it (dimensionless; validated by the :class:`DomainRandomization` that
    holds it).

    :param low: smallest factor, > 0
    :param high: largest factor, >= low
    """

    low: float
    high: float

    def __str__(self) -> str:
        return f"x{self.low:g} .. x{self.high:g}"


Range = tuple[float, float]
"""An absolute range (low, high), in the unit of the field's name."""


@dataclass(frozen=True)
class RigRandomization:
    """Uniform ranges for the rig tier's elements (module's second table).

    Each field is a :class:`pam_gym.rig.RigConfig` field, an absolute range
    ``(low, high)`` in that field's unit, or None (not randomised).

    :param hysteresis_beta: braid breakaway fraction, dimensionless.
    :param hysteresis_length_m: Maxwell-slip length d_h, m.
    :param friction_force_n: guide Coulomb force, N.
    :param line_length_m: line length, m (at most 2).
    :param line_dead_volume_m3: dead volume, m^3.
    :param line_attenuation: the line's attenuation, dimensionless.
    :param heat_transfer_w_per_k: hA, W/K.
    :param valve_dead_band_v: dead band, V. :param valve_offset_v: null offset, V.
    :param valve_vent_gain: vent flow factor. :param valve_flow_exponent: n_f.
    :param valve_leak_supply_m2: leak to supply, m^2.
    :param valve_leak_exhaust_m2: leak to exhaust, m^2.
    :param io_latency_samples: I/O latency, whole samples (integer bounds).
    :raises ValueError: a range that is not two finite numbers with low <= high, a
        Relative range, or latency bounds that are not integers (limits: :meth:`check`).
    """

    hysteresis_beta: Range | None = (0.0, 0.06)
    hysteresis_length_m: Range | None = (0.3e-3, 1.5e-3)
    friction_force_n: Range | None = (0.0, 3.0)
    line_length_m: Range | None = (0.2, 2.0)
    line_dead_volume_m3: Range | None = (2e-6, 30e-6)
    line_attenuation: Range | None = (0.95, 1.0)
    heat_transfer_w_per_k: Range | None = (0.05, 1.0)
    valve_dead_band_v: Range | None = (0.0, 0.1)
    valve_offset_v: Range | None = (-0.03, 0.03)
    valve_vent_gain: Range | None = (0.85, 1.15)
    valve_flow_exponent: Range | None = (0.8, 1.3)
    valve_leak_supply_m2: Range | None = (0.0, 0.03e-6)
    valve_leak_exhaust_m2: Range | None = (0.0, 0.03e-6)
    io_latency_samples: Range | None = (0, 2)

    def __post_init__(self) -> None:
        for name in _RIG_FIELDS:
            value = getattr(self, name)
            if value is None:
                continue
            if isinstance(value, Relative):
                raise ValueError(
                    f"rig randomisation {name} = {value} must be an absolute (low, high) in "
                    "the unit of its name; Relative ranges are for DomainRandomization's "
                    "plant and sensor fields"
                )
            low, high = _check_range(f"rig {name}", value)
            if name == "io_latency_samples" and not (low.is_integer() and high.is_integer()):
                raise ValueError(
                    f"rig randomisation io_latency_samples = {value!r} must be whole samples, "
                    "e.g. (0, 2)"
                )
            object.__setattr__(self, name, (low, high))

    def ranges(self) -> dict[str, Range | None]:
        """Field name -> its range or None, in the draw order."""
        return {name: getattr(self, name) for name in _RIG_FIELDS}

    def sample(self, rng: np.random.Generator, rig: RigConfig) -> RigConfig:
        """Draw one episode's rig around ``rig``, every field in the table's order.

        :param rng: the only source of randomness. :param rig: the nominal rig.
        """
        changes: dict[str, float | int] = {}
        for name in _RIG_FIELDS:
            bounds = getattr(self, name)
            if bounds is None:
                continue
            if name == "io_latency_samples":
                changes[name] = int(rng.integers(int(bounds[0]), int(bounds[1]) + 1))
            else:
                changes[name] = float(rng.uniform(bounds[0], bounds[1]))
        return rig.replace(**changes) if changes else rig

    def check(self, u_max_v: float | None = None) -> None:
        """Fail now if an end of a range is not a valid rig (:class:`RigConfig`).

        :param u_max_v: the plant's valve range, V: the dead band and offset must fit it
            (:meth:`RigConfig.check_plant`); None skips that check.
        :raises ValueError: naming the field, the value and what is violated.
        """
        for name in _RIG_FIELDS:
            bounds = getattr(self, name)
            for value in bounds or ():
                if name == "io_latency_samples":
                    value = int(value)
                try:
                    rig = RigConfig().replace(**{name: value})
                    if u_max_v is not None:
                        rig.check_plant(u_max_v)
                except ValueError as err:
                    raise ValueError(
                        f"domain randomisation reaches an impossible rig at {name} = "
                        f"{value:g}: {err}. Narrow that range."
                    ) from None


_RIG_FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(RigRandomization))


@dataclass(frozen=True)
class DomainRandomization:
    """Uniform ranges for the per-episode plant and sensors (module table).

    Each field is an absolute range ``(low, high)`` in the unit of its name, a
    :class:`Relative` range of factors on the nominal value, or None (not randomised).

    :param payload_kg: moving mass, kg.
    :param stiffness_n_per_mm: stiffness, N/mm.
    :param supply_kpa_gauge: supply pressure, kPa above atmosphere.
    :param discharge_coefficient: valve discharge coefficient, dimensionless.
    :param temperature_k: air temperature, K.
    :param position_noise_um: position noise (1 sigma), um.
    :param pressure_noise_pa: pressure noise (1 sigma), Pa.
    :param damping_n_s_per_mm: viscous damping, N s/mm (default off).
    :param friction_mm_s: pressure-proportional friction, mm s (default off).
    :param valve_bandwidth_hz: valve spool bandwidth, Hz (default off).
    :param position_quantum_um: position resolution, um (default off).
    :param pressure_quantum_pa: pressure resolution, Pa (default off).
    :param rig: the rig tier's ranges (:class:`RigRandomization`), drawn after the
        others; only for a rig at fidelity ``rig``. None (default): not randomised.
    :raises ValueError: a range that is not two finite numbers with low <= high, or a
        factor that is not > 0 (physical limits: :meth:`check`).
    """

    payload_kg: Range | Relative | None = (0.45, 1.35)
    stiffness_n_per_mm: Range | Relative | None = Relative(0.8, 1.2)
    supply_kpa_gauge: Range | Relative | None = (290.0, 390.0)
    discharge_coefficient: Range | Relative | None = Relative(0.85, 1.15)
    temperature_k: Range | Relative | None = (283.0, 308.0)
    position_noise_um: Range | Relative | None = Relative(0.5, 2.0)
    pressure_noise_pa: Range | Relative | None = Relative(0.5, 2.0)
    damping_n_s_per_mm: Range | Relative | None = None
    friction_mm_s: Range | Relative | None = None
    valve_bandwidth_hz: Range | Relative | None = None
    position_quantum_um: Range | Relative | None = None
    pressure_quantum_pa: Range | Relative | None = None
    rig: RigRandomization | None = None

    def __post_init__(self) -> None:
        for name in _FIELDS:
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, _check_range(name, value))
        if self.rig is not None and not isinstance(self.rig, RigRandomization):
            raise ValueError(
                f"domain randomisation rig = {self.rig!r} must be a RigRandomization or None"
            )

    @classmethod
    def none(cls) -> DomainRandomization:
        """No field randomised (sampling returns the nominal plant and lab, drawing nothing)."""
        return cls(**dict.fromkeys(_FIELDS))

    def replace(self, **changes: Range | Relative | None) -> DomainRandomization:
        """A copy with some ranges changed (validated)."""
        return dataclasses.replace(self, **changes)

    def ranges(self) -> dict[str, Range | Relative | None]:
        """Field name -> its range or None, in the draw order (the rig's: ``rig.ranges()``)."""
        return {name: getattr(self, name) for name in _FIELDS}

    def sample(
        self,
        rng: np.random.Generator,
        params: PAMParams | None = None,
        lab: LabConfig | None = None,
    ) -> tuple[PAMParams, LabConfig]:
        """Draw one episode's plant and lab, every field in the table's order (module docs).

        Ranges are not checked here (:meth:`check` is, once, by the env or study).

        :param rng: the only source of randomness (e.g. the env's ``np_random``).
        :param params: nominal plant; None = preset ``reconstructed``.
        :param lab: nominal lab; None = ``LabConfig.lab()``.
        :return: (plant, lab) for the episode.
        :raises ValueError: a drawn value that the plant or rig refuses, or rig ranges
            with a nominal lab that is not a :class:`pam_gym.rig.RigConfig`.
        """
        if not isinstance(rng, np.random.Generator):
            raise ValueError(
                f"rng = {rng!r} must be a numpy.random.Generator; "
                "pass e.g. numpy.random.default_rng(seed) or the env's np_random"
            )
        params = resolve_params(params)
        lab = LabConfig.lab() if lab is None else lab
        plant: dict[str, float] = {}
        rig: dict[str, float] = {}
        for name in _FIELDS:  # the table's order, plant and lab fields interleaved
            bounds = getattr(self, name)
            if bounds is None:
                continue
            q = QUANTITIES[name]
            if isinstance(bounds, Relative):
                factor = float(rng.uniform(bounds.low, bounds.high))
                value = q.scaled_field(factor, params, lab)
            else:
                value = float(rng.uniform(q.to_field(bounds[0], params),
                                          q.to_field(bounds[1], params)))
            (plant if q.target == "plant" else rig)[q.field] = value
        lab = lab.replace(**rig) if rig else lab
        if self.rig is not None:
            if not isinstance(lab, RigConfig):
                raise ValueError(
                    f"domain randomisation has rig ranges but the nominal lab is a "
                    f"{type(lab).__name__}; pass fidelity 'rig' (a pam_gym.RigConfig) or "
                    "rig=None"
                )
            lab = self.rig.sample(rng, lab)
        return (resolve_params(params, plant) if plant else params), lab

    def check(self, params: PAMParams) -> None:
        """Fail now if some plant or rig inside the ranges is not physical.

        Builds every corner of the plant ranges (the extremes of each randomised plant
        quantity, together) around ``params`` and validates it as a plant
        (:class:`PAMParams`); then each end of each rig range, as a rig
        (:class:`LabConfig`: the rig's limits hold for each element on its own, and a
        positive factor keeps a valid rig valid, so the nominal rig does not matter).

        :param params: the nominal plant the env will randomise.
        :raises ValueError: naming the corner and what is violated.
        """
        lab = LabConfig.lab()
        axes = []
        for name in _FIELDS:
            q, bounds = QUANTITIES[name], getattr(self, name)
            if bounds is None:
                continue
            if isinstance(bounds, Relative):
                ends = {q.scaled_field(f, params, lab) for f in (bounds.low, bounds.high)}
            else:
                ends = {q.to_field(b, params) for b in bounds}
            if q.target == "plant":
                axes.append([(q, si) for si in sorted(ends)])
                continue
            for si in sorted(ends):
                try:
                    lab.replace(**{q.field: si})
                except ValueError as err:
                    raise ValueError(
                        f"domain randomisation reaches an impossible rig at {q.name} = "
                        f"{q.from_field(si, params):g}: {err}. Narrow that range."
                    ) from None
        for corner in itertools.product(*axes):
            try:
                resolve_params(params, {q.field: si for q, si in corner})
            except ValueError as err:
                described = ", ".join(f"{q.name} = {q.from_field(si, params):g}"
                                      for q, si in corner)
                raise ValueError(
                    f"domain randomisation reaches an impossible plant at {described}: "
                    f"{err}. Narrow that range."
                ) from None
        if self.rig is not None:
            self.rig.check(params.u_max)


#: The plant and sensor fields, in draw order (the rig's ranges come after, in ``rig``).
_FIELDS: tuple[str, ...] = tuple(
    f.name for f in dataclasses.fields(DomainRandomization) if f.name != "rig"
)


def _check_range(name: str, value: Range | Relative | Sequence[float]) -> Range | Relative:
    relative = isinstance(value, Relative)
    try:
        low, high = ((value.low, value.high) if relative else value)
        low, high = float(low), float(high)
    except (TypeError, ValueError):
        raise ValueError(
            f"domain randomisation {name} = {value!r} must be a pair (low, high) of numbers "
            "in the unit of its name, a Relative(low, high) of factors on the nominal "
            "value, or None"
        ) from None
    if not (math.isfinite(low) and math.isfinite(high)):
        raise ValueError(f"domain randomisation {name} = {value!r} must be finite")
    if low > high:
        raise ValueError(
            f"domain randomisation {name} = {value!r} has low > high; "
            "pass (low, high) with low <= high"
        )
    if relative and low <= 0.0:
        raise ValueError(
            f"domain randomisation {name} = {value!r}: factors must be > 0; pass e.g. "
            "Relative(0.5, 2.0), or an absolute (low, high) in the unit of the name"
        )
    return Relative(low, high) if relative else (low, high)


def resolve_randomization(
    randomize: bool | DomainRandomization, params: PAMParams, lab: LabConfig | None = None
) -> DomainRandomization | None:
    """``False`` -> None, ``True`` -> the default ranges, or a ``DomainRandomization``.

    ``True`` at fidelity ``rig`` (``lab`` a :class:`RigConfig` with some element on) adds
    the rig's default ranges (:class:`RigRandomization`). The result is checked against
    ``params`` (:meth:`DomainRandomization.check`).

    :param randomize: what the user passed to the env.
    :param params: the env's nominal plant. :param lab: the env's nominal lab (None: lab).
    :raises ValueError: any other value, ranges that reach an impossible plant or rig,
        or rig ranges without a RigConfig.
    """
    if randomize is False or randomize is None:
        return None
    rig_on = isinstance(lab, RigConfig) and lab.any_on
    if randomize is True:
        dr = DomainRandomization(rig=RigRandomization() if rig_on else None)
    elif isinstance(randomize, DomainRandomization):
        dr = randomize
    else:
        raise ValueError(
            f"randomize = {randomize!r} must be False, True (the documented default ranges) "
            "or a pam_gym.randomization.DomainRandomization"
        )
    if dr.rig is not None and not isinstance(lab, RigConfig):
        raise ValueError(
            "randomize has rig ranges (rig=RigRandomization(...)) but the fidelity is not "
            "a rig; pass fidelity='rig' or a pam_gym.RigConfig, or rig=None"
        )
    dr.check(params)
    return dr
