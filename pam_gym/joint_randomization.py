"""Domain randomisation of ``PAM-Joint-v0``: a distribution over joints, muscles and sensors.

A :class:`JointRandomization` is a frozen set of uniform ranges in the style of
:class:`pam_gym.randomization.DomainRandomization` (whose machinery it reuses): each range
is an absolute ``(low, high)`` in the unit of its name or a
:class:`pam_gym.randomization.Relative` range of factors on the nominal value, and None
switches a field off. ``gym.make("PAM-Joint-v0", randomize=True)`` draws one joint per
reset from the env's own ``np_random`` with the defaults below:

===============================  ====================  ===========================================
field                            default range         what it draws
===============================  ====================  ===========================================
``link_mass_kg``                 0.15 .. 0.6           the link's point mass m, kg (nominal 0.3)
``pulley_radius_mm``             18 .. 22              pulley radius r, mm (nominal 20)
``joint_damping_n_m_s_per_rad``  Relative(0.5, 2)      joint damping b_j, N m s/rad (nominal 0.01)
``angle_noise_urad``             Relative(0.5, 2)      encoder noise, 1 sigma, urad (nominal 50)
``muscle``                       see below             both muscles' preset and pressure sensors
===============================  ====================  ===========================================

``muscle`` is a :class:`pam_gym.randomization.DomainRandomization` on the muscles' preset
(both muscles get the same draw: one supply, one valve type, one room) and on the
pressure sensors' noise. Its default is the linear rig's training distribution without
what the joint does not have: the payload and the spring (the joint drops M and k) and
the position sensor (the joint has an encoder, ``angle_noise_urad``). So it draws
``supply_kpa_gauge`` 290 .. 390, ``discharge_coefficient`` Relative(0.85, 1.15),
``temperature_k`` 283 .. 308 and ``pressure_noise_pa`` Relative(0.5, 2)
(:data:`DEFAULT_MUSCLE_RANDOMIZATION`).

Draw order (one ``rng.uniform`` call each, a field set to None draws nothing): the four
joint fields in the table's order, then ``muscle``'s fields in its own order
(:meth:`pam_gym.randomization.DomainRandomization.sample`). :meth:`JointRandomization.check`
builds every corner of the ranges and validates it as a joint (:class:`pam_gym.joint.JointParams`:
the contraction range inside the workspace at supply, the weight holdable), so
``randomize`` is refused when the env is made, never at a later reset.

The references are mapped onto the angle with the NOMINAL joint
(:mod:`pam_gym.joint_references`): a randomised pulley changes the plant, not the task.
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass

import numpy as np

from pam_gym.joint import JointParams, holding_pressures
from pam_gym.joint_lab import JointLabConfig
from pam_gym.lab import LabConfig
from pam_gym.params import PAMParams, resolve_params
from pam_gym.quantities import QUANTITIES
from pam_gym.randomization import DomainRandomization, Range, Relative, _check_range

__all__ = [
    "DEFAULT_MUSCLE_RANDOMIZATION",
    "JointRandomization",
    "resolve_joint_randomization",
]

#: The muscles' default ranges: the linear rig's training distribution without the
#: payload, the spring and the position sensor (module docs).
DEFAULT_MUSCLE_RANDOMIZATION = DomainRandomization(
    payload_kg=None, stiffness_n_per_mm=None, position_noise_um=None)

# joint field -> (JointParams or JointLabConfig field, factor from the named unit to SI)
_JOINT_QUANTITIES: dict[str, tuple[str, str, float]] = {
    "link_mass_kg": ("joint", "m", 1.0),
    "pulley_radius_mm": ("joint", "r", 1e-3),
    "joint_damping_n_m_s_per_rad": ("joint", "b_j", 1.0),
    "angle_noise_urad": ("lab", "angle_noise_rad", 1e-6),
}


@dataclass(frozen=True)
class JointRandomization:
    """Uniform ranges for the per-episode joint, muscles and sensors (module table).

    :param link_mass_kg: the link's point mass, kg.
    :param pulley_radius_mm: pulley radius, mm.
    :param joint_damping_n_m_s_per_rad: joint damping, N m s/rad.
    :param angle_noise_urad: encoder noise, 1 sigma, urad.
    :param muscle: the muscles' and pressure sensors' ranges, or None (not randomised);
        a ``DomainRandomization`` whose position fields must be off (the joint has no
        position sensor) and which has no rig ranges.
    :raises ValueError: a range that is not two finite numbers with low <= high, a factor
        that is not > 0, or a muscle randomisation with position or rig ranges.
    """

    link_mass_kg: Range | Relative | None = (0.15, 0.6)
    pulley_radius_mm: Range | Relative | None = (18.0, 22.0)
    joint_damping_n_m_s_per_rad: Range | Relative | None = Relative(0.5, 2.0)
    angle_noise_urad: Range | Relative | None = Relative(0.5, 2.0)
    muscle: DomainRandomization | None = DEFAULT_MUSCLE_RANDOMIZATION

    def __post_init__(self) -> None:
        for name in _JOINT_QUANTITIES:
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, _check_range(name, value))
        m = self.muscle
        if m is None:
            return
        if not isinstance(m, DomainRandomization):
            raise ValueError(f"joint randomisation muscle = {m!r} must be a "
                             "pam_gym.randomization.DomainRandomization or None")
        on = [name for name in ("position_noise_um", "position_quantum_um")
              if getattr(m, name) is not None]
        if on or m.rig is not None:
            raise ValueError(
                "joint randomisation muscle randomises " + ", ".join(on or ["rig"])
                + ", which the joint does not have (an encoder replaces the position sensor: "
                "angle_noise_urad; no rig tier); set it to None"
            )

    def replace(self, **changes: object) -> JointRandomization:
        """A copy with some ranges changed (validated)."""
        return dataclasses.replace(self, **changes)

    def sample(self, rng: np.random.Generator, joint: JointParams,
               lab: JointLabConfig) -> tuple[JointParams, JointLabConfig]:
        """Draw one episode's joint and lab around the nominal ones (module's draw order).

        :param rng: the only source of randomness (the env's ``np_random``).
        :param joint: the nominal joint. :param lab: the nominal lab.
        :raises ValueError: a drawn joint that :class:`JointParams` refuses (never inside
            ranges that passed :meth:`check`).
        """
        joint_changes: dict[str, float] = {}
        lab_changes: dict[str, float] = {}
        for name, (target, field, to_si) in _JOINT_QUANTITIES.items():
            bounds = getattr(self, name)
            if bounds is None:
                continue
            nominal = getattr(joint if target == "joint" else lab, field)
            if isinstance(bounds, Relative):
                value = float(rng.uniform(bounds.low, bounds.high)) * nominal
            else:
                value = float(rng.uniform(bounds[0] * to_si, bounds[1] * to_si))
            (joint_changes if target == "joint" else lab_changes)[field] = value
        muscle = joint.muscle
        if self.muscle is not None:
            muscle, muscle_lab = self.muscle.sample(rng, joint.muscle, _as_muscle_lab(lab))
            lab_changes["pressure_noise_pa"] = muscle_lab.pressure_noise_pa
            lab_changes["pressure_quantum_pa"] = muscle_lab.pressure_quantum_pa
            lab_changes["valve_bandwidth_hz"] = muscle_lab.valve_bandwidth_hz
        joint_changes["muscle"] = muscle
        return (dataclasses.replace(joint, **joint_changes),
                lab.replace(**lab_changes) if lab_changes else lab)

    def check(self, joint: JointParams, pressure_sum_pa: float | None = None) -> None:
        """Fail now if some joint inside the ranges is not valid.

        Every corner of the joint fields' ranges together with every corner of the
        muscles' plant ranges is built and validated as a :class:`JointParams`; with
        ``pressure_sum_pa``, each corner must also hold +-theta_max at rest at that
        co-contraction (:func:`pam_gym.joint.holding_pressures`), as a reset needs.

        :param joint: the nominal joint the env will randomise.
        :param pressure_sum_pa: the env's co-contraction, Pa, or None (not checked).
        :raises ValueError: naming the corner and what is violated.
        """
        axes = []
        for name, (target, field, to_si) in _JOINT_QUANTITIES.items():
            bounds = getattr(self, name)
            if bounds is None or target != "joint":
                continue
            nominal = getattr(joint, field)
            ends = ({f * nominal for f in (bounds.low, bounds.high)}
                    if isinstance(bounds, Relative) else {b * to_si for b in bounds})
            axes.append([(name, field, v, to_si) for v in sorted(ends)])
        if self.muscle is not None:
            self.muscle.check(joint.muscle)
            muscles = _muscle_corners(self.muscle, joint)
        else:
            muscles = [(joint.muscle, "")]
        for muscle, described_muscle in muscles:
            for corner in itertools.product(*axes):
                try:
                    drawn = dataclasses.replace(joint, muscle=muscle,
                                                **{field: v for _, field, v, _ in corner})
                    if pressure_sum_pa is not None:
                        for theta in (-drawn.theta_max, drawn.theta_max):
                            holding_pressures(drawn, theta, pressure_sum_pa)
                except ValueError as err:
                    described = ", ".join(f"{name} = {v / to_si:g}"
                                          for name, _, v, to_si in corner)
                    raise ValueError(
                        "joint randomisation reaches an impossible joint at "
                        f"{described}{described_muscle}: {err}. Narrow that range."
                    ) from None


def _as_muscle_lab(lab: JointLabConfig) -> LabConfig:
    """The joint's lab as a :class:`LabConfig` of one muscle (no position sensor), for
    :meth:`DomainRandomization.sample`."""
    return LabConfig(valve_bandwidth_hz=lab.valve_bandwidth_hz, position_noise_m=0.0,
                     position_quantum_m=0.0, pressure_noise_pa=lab.pressure_noise_pa,
                     pressure_quantum_pa=lab.pressure_quantum_pa)


def _muscle_corners(dr: DomainRandomization, joint: JointParams) -> list[tuple[PAMParams, str]]:
    """Every corner of ``dr``'s plant ranges around the joint's muscle, with a description."""
    lab = LabConfig.lab()
    axes = []
    for name, bounds in dr.ranges().items():
        q = QUANTITIES[name]
        if bounds is None or q.target != "plant":
            continue
        if isinstance(bounds, Relative):
            ends = {q.scaled_field(f, joint.muscle, lab) for f in (bounds.low, bounds.high)}
        else:
            ends = {q.to_field(b, joint.muscle) for b in bounds}
        axes.append([(q, si) for si in sorted(ends)])
    out = []
    for corner in itertools.product(*axes):
        muscle = resolve_params(joint.muscle, {q.field: si for q, si in corner})
        text = "".join(f", {q.name} = {q.from_field(si, joint.muscle):g}" for q, si in corner)
        out.append((muscle, text))
    return out


def resolve_joint_randomization(randomize: bool | JointRandomization, joint: JointParams,
                                pressure_sum_pa: float | None = None
                                ) -> JointRandomization | None:
    """``False`` -> None, ``True`` -> the default ranges, or a ``JointRandomization``;
    checked against ``joint`` and the co-contraction (:meth:`JointRandomization.check`).

    :raises ValueError: any other value, or ranges that reach an impossible joint.
    """
    if randomize is False or randomize is None:
        return None
    if randomize is True:
        jr = JointRandomization()
    elif isinstance(randomize, JointRandomization):
        jr = randomize
    else:
        raise ValueError(
            f"randomize = {randomize!r} must be False, True (the documented default ranges) "
            "or a pam_gym.joint_randomization.JointRandomization"
        )
    jr.check(joint, pressure_sum_pa)
    return jr
