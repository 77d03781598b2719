"""Domain randomisation: a distribution over plants and sensors, sampled per episode.

A :class:`DomainRandomization` is a frozen set of uniform ranges. ``PAM-Track-v0`` with
``randomize=True`` uses the documented defaults below and draws one plant per reset from
its own ``np_random``; pass a ``DomainRandomization`` to change the ranges, or use
:meth:`DomainRandomization.sample` on its own (e.g. for a robustness study) with any
``numpy.random.Generator``.

==========================  ===================  ======================================
field                       default range        what it draws
==========================  ===================  ======================================
``mass_kg``                 0.45 .. 1.35 kg      payload mass M, absolute (nominal 0.45 kg)
``stiffness_scale``         x0.8 .. x1.2         factor on the stiffness k
``supply_pressure_pa``      391.3 .. 491.3 kPa   supply pressure Ps, absolute (nominal 441.3)
``discharge_scale``         x0.85 .. x1.15       factor on the discharge coefficient Cf
``temperature_k``           283 .. 308 K         air temperature T, absolute (nominal 293.15)
``position_noise_scale``    x0.5 .. x2           factor on the position noise (1 sigma)
``pressure_noise_scale``    x0.5 .. x2           factor on the pressure noise (1 sigma)
``damping_scale``           None (off)           factor on the viscous damping c
``friction_scale``          None (off)           factor on the pressure friction mu
``valve_bandwidth_hz``      None (off)           valve spool bandwidth, Hz, absolute
``position_quantum_scale``  None (off)           factor on the position quantum
``pressure_quantum_scale``  None (off)           factor on the pressure quantum
==========================  ===================  ======================================

Every value is uniform on its range, drawn in the order of the table (one
``rng.uniform(low, high)`` call each); a field set to ``None`` is not randomised and
draws nothing. "Factor" fields multiply the value of the plant or lab they are given;
the others replace it.

The last five fields are off by default, so ``randomize=True`` (training) draws exactly
the first seven; they exist for robustness studies (:mod:`pam_gym.eval.robustness`). They come
last in the draw order, so switching them on leaves the first seven draws of a seed
unchanged. A larger ``damping_scale`` or ``friction_scale``, or a lighter mass, makes the
plant stiffer: the env then takes more RK4 sub-steps per period
(:func:`pam_gym.dynamics.max_stable_substep`) and runs slower.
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

__all__ = ["DomainRandomization", "resolve_randomization"]

Range = tuple[float, float]

# field -> (plant or lab field it acts on, "absolute" (replaces it) or "scale" (multiplies it))
_TARGETS: dict[str, tuple[str, str]] = {
    "mass_kg": ("M", "absolute"),
    "stiffness_scale": ("k", "scale"),
    "supply_pressure_pa": ("Ps", "absolute"),
    "discharge_scale": ("Cf", "scale"),
    "temperature_k": ("T", "absolute"),
    "position_noise_scale": ("position_noise_m", "scale"),
    "pressure_noise_scale": ("pressure_noise_pa", "scale"),
    # off by default (robustness studies); appended so that existing seeds reproduce
    "damping_scale": ("c", "scale"),
    "friction_scale": ("mu", "scale"),
    "valve_bandwidth_hz": ("valve_bandwidth_hz", "absolute"),
    "position_quantum_scale": ("position_quantum_m", "scale"),
    "pressure_quantum_scale": ("pressure_quantum_pa", "scale"),
}
_PLANT_FIELDS = ("mass_kg", "stiffness_scale", "supply_pressure_pa", "discharge_scale",
                 "temperature_k", "damping_scale", "friction_scale")
_LAB_FIELDS = tuple(name for name in _TARGETS if name not in _PLANT_FIELDS)


@dataclass(frozen=True)
class DomainRandomization:
    """Uniform ranges (low, high) for the per-episode plant and sensors (module table).

    :param mass_kg: payload mass M, kg (absolute), or None.
    :param stiffness_scale: factor on k, dimensionless, or None.
    :param supply_pressure_pa: supply pressure Ps, Pa absolute, or None.
    :param discharge_scale: factor on Cf, dimensionless, or None.
    :param temperature_k: air temperature T, K, or None.
    :param position_noise_scale: factor on the position noise std, or None.
    :param pressure_noise_scale: factor on the pressure noise std, or None.
    :param damping_scale: factor on the viscous damping c, or None (default).
    :param friction_scale: factor on the pressure friction mu, or None (default).
    :param valve_bandwidth_hz: valve spool bandwidth, Hz (absolute), or None (default).
    :param position_quantum_scale: factor on the position quantum, or None (default).
    :param pressure_quantum_scale: factor on the pressure quantum, or None (default).
    :raises ValueError: a range that is not two finite numbers with 0 < low <= high.
    """

    mass_kg: Range | None = (0.45, 1.35)
    stiffness_scale: Range | None = (0.8, 1.2)
    supply_pressure_pa: Range | None = (391.3e3, 491.3e3)
    discharge_scale: Range | None = (0.85, 1.15)
    temperature_k: Range | None = (283.0, 308.0)
    position_noise_scale: Range | None = (0.5, 2.0)
    pressure_noise_scale: Range | None = (0.5, 2.0)
    damping_scale: Range | None = None
    friction_scale: Range | None = None
    valve_bandwidth_hz: Range | None = None
    position_quantum_scale: Range | None = None
    pressure_quantum_scale: Range | None = None

    def __post_init__(self) -> None:
        for name in _TARGETS:
            value = getattr(self, name)
            if value is None:
                continue
            object.__setattr__(self, name, _check_range(name, value))

    @classmethod
    def none(cls) -> DomainRandomization:
        """No field randomised (sampling returns the nominal plant and lab, drawing nothing)."""
        return cls(**{name: None for name in _TARGETS})

    def replace(self, **changes: Range | None) -> DomainRandomization:
        """A copy with some ranges changed (validated)."""
        return dataclasses.replace(self, **changes)

    def ranges(self) -> dict[str, Range | None]:
        """Field name -> (low, high) or None, in the draw order."""
        return {name: getattr(self, name) for name in _TARGETS}

    def sample_params(self, rng: np.random.Generator, params: PAMParams) -> PAMParams:
        """Draw a plant only: M, k, Ps, Cf, T, c, mu from their ranges (table order).

        :param rng: the only source of randomness.
        :param params: the nominal plant that the scale factors multiply.
        :raises ValueError: the drawn plant is not physical (see :meth:`check`).
        """
        overrides = self._draw_all(rng, _PLANT_FIELDS, params)
        return resolve_params(params, overrides) if overrides else params

    def sample_lab(self, rng: np.random.Generator, lab: LabConfig) -> LabConfig:
        """Draw the lab only: the noise factors, then bandwidth and quanta (table order).

        :param rng: the only source of randomness. :param lab: the nominal lab.
        """
        changes = self._draw_all(rng, _LAB_FIELDS, lab)
        return lab.replace(**changes) if changes else lab

    def sample(
        self,
        rng: np.random.Generator,
        params: PAMParams | None = None,
        lab: LabConfig | None = None,
    ) -> tuple[PAMParams, LabConfig]:
        """Draw one episode's plant and lab, every field in the table's order (module docs).

        :param rng: the only source of randomness (e.g. the env's ``np_random``).
        :param params: nominal plant; None = preset ``reconstructed``.
        :param lab: nominal lab; None = ``LabConfig.lab()``.
        :return: (plant, lab) for the episode.
        """
        if not isinstance(rng, np.random.Generator):
            raise ValueError(
                f"rng = {rng!r} must be a numpy.random.Generator; "
                "pass e.g. numpy.random.default_rng(seed) or the env's np_random"
            )
        params = resolve_params(params)
        lab = LabConfig.lab() if lab is None else lab
        overrides: dict[str, float] = {}
        changes: dict[str, float] = {}
        for name in _TARGETS:  # the table's order, plant and lab fields interleaved
            value = self._draw(rng, name, params if name in _PLANT_FIELDS else lab)
            if value is not None:
                target = overrides if name in _PLANT_FIELDS else changes
                target[_TARGETS[name][0]] = value
        return (resolve_params(params, overrides) if overrides else params,
                lab.replace(**changes) if changes else lab)

    def check(self, params: PAMParams) -> None:
        """Fail now if some plant inside the ranges is not physical.

        Builds every corner of the plant ranges (the extremes of M, k, Ps, Cf, T, c, mu) around
        ``params`` and validates it.

        :param params: the nominal plant the env will randomise.
        :raises ValueError: naming the corner and what is violated.
        """
        axes = []
        for name in _PLANT_FIELDS:
            rng_ = getattr(self, name)
            if rng_ is not None:
                axes.append([(name, v) for v in sorted(set(rng_))])
        for corner in itertools.product(*axes):
            overrides = {}
            for name, v in corner:
                target, kind = _TARGETS[name]
                overrides[target] = v * getattr(params, target) if kind == "scale" else v
            try:
                resolve_params(params, overrides)
            except ValueError as err:
                described = ", ".join(f"{n} = {v:g}" for n, v in corner)
                raise ValueError(
                    f"domain randomisation reaches an impossible plant at {described}: "
                    f"{err}. Narrow that range."
                ) from None

    def _draw_all(self, rng: np.random.Generator, names: Sequence[str],
                  base: object) -> dict[str, float]:
        out: dict[str, float] = {}
        for name in names:
            value = self._draw(rng, name, base)
            if value is not None:
                out[_TARGETS[name][0]] = value
        return out

    def _draw(self, rng: np.random.Generator, name: str, base: object) -> float | None:
        bounds = getattr(self, name)
        if bounds is None:
            return None
        value = float(rng.uniform(bounds[0], bounds[1]))
        target, kind = _TARGETS[name]
        return value * float(getattr(base, target)) if kind == "scale" else value


def _check_range(name: str, value: Sequence[float]) -> Range:
    try:
        low, high = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(
            f"domain randomisation {name} = {value!r} must be a pair (low, high) of numbers "
            "or None"
        ) from None
    if not (math.isfinite(low) and math.isfinite(high)):
        raise ValueError(f"domain randomisation {name} = ({low}, {high}) must be finite")
    if low > high:
        raise ValueError(
            f"domain randomisation {name} = ({low}, {high}) has low > high; "
            "pass (low, high) with low <= high"
        )
    if low <= 0.0:
        raise ValueError(
            f"domain randomisation {name} = ({low}, {high}) must be > 0 throughout "
            "(masses, pressures, temperatures, bandwidths and factors are positive)"
        )
    return (low, high)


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
