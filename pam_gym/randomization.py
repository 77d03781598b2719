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

__all__ = ["DomainRandomization", "Relative", "resolve_randomization"]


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

    def __post_init__(self) -> None:
        for name in _FIELDS:
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, _check_range(name, value))

    @classmethod
    def none(cls) -> DomainRandomization:
        """No field randomised (sampling returns the nominal plant and lab, drawing nothing)."""
        return cls(**dict.fromkeys(_FIELDS))

    def replace(self, **changes: Range | Relative | None) -> DomainRandomization:
        """A copy with some ranges changed (validated)."""
        return dataclasses.replace(self, **changes)

    def ranges(self) -> dict[str, Range | Relative | None]:
        """Field name -> its range or None, in the draw order."""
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
        :raises ValueError: a drawn value that the plant or rig refuses.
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
        return (resolve_params(params, plant) if plant else params,
                lab.replace(**rig) if rig else lab)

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


_FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(DomainRandomization))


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
    randomize: bool | DomainRandomization, params: PAMParams
) -> DomainRandomization | None:
    """``False`` -> None, ``True`` -> the default ranges, or a ``DomainRandomization``.

    The result is checked against ``params`` (:meth:`DomainRandomization.check`).

    :param randomize: what the user passed to the env.
    :param params: the env's nominal plant.
    :raises ValueError: any other value, or ranges that reach an impossible plant.
    """
    if randomize is False or randomize is None:
        return None
    if randomize is True:
        dr = DomainRandomization()
    elif isinstance(randomize, DomainRandomization):
        dr = randomize
    else:
        raise ValueError(
            f"randomize = {randomize!r} must be False, True (the documented default ranges) "
            "or a pam_gym.randomization.DomainRandomization"
        )
    dr.check(params)
    return dr
