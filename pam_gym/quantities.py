"""The plant and rig quantities a user varies, each under one name that carries its unit.

Domain randomisation (:class:`pam_gym.randomization.DomainRandomization`), the columns of
a robustness study (``cases.csv``) and ``pam-eval --sweep NAME=LO:HI:N`` all name a
quantity the same way: what it is, then the unit its numbers are in. The model's own
fields keep the paper's symbols in SI (:class:`pam_gym.params.PAMParams`: ``M`` in kg,
``k`` in N/m, ``Ps`` in Pa absolute, ...; :class:`pam_gym.lab.LabConfig`:
``position_noise_m``, ...). :data:`QUANTITIES` is the one table between the two ("plant":
a ``PAMParams`` field, "lab": a ``LabConfig`` field):

=========================  ===========================  ==============================  ============
name                       field                        meaning                         to SI
=========================  ===========================  ==============================  ============
``payload_kg``             plant ``M``                  moving mass                     x1
``stiffness_n_per_mm``     plant ``k``                  linear stiffness                x1e3
``supply_kpa_gauge``       plant ``Ps``                 supply pressure                 x1e3, + Patm
``discharge_coefficient``  plant ``Cf``                 valve discharge coefficient     x1
``temperature_k``          plant ``T``                  air temperature                 x1
``position_noise_um``      lab ``position_noise_m``     position noise, 1 sigma         x1e-6
``pressure_noise_pa``      lab ``pressure_noise_pa``    pressure noise, 1 sigma         x1
``damping_n_s_per_mm``     plant ``c``                  viscous damping                 x1e3
``friction_mm_s``          plant ``mu``                 pressure-proportional friction  x1e-3
``valve_bandwidth_hz``     lab ``valve_bandwidth_hz``   valve spool bandwidth           x1
``position_quantum_um``    lab ``position_quantum_m``   position resolution             x1e-6
``pressure_quantum_pa``    lab ``pressure_quantum_pa``  pressure resolution             x1
=========================  ===========================  ==============================  ============

The supply is a gauge pressure (what a regulator is set to): ``supply_kpa_gauge = 340``
is ``Ps = 340e3 + Patm`` of the same plant. The units are those a bench engineer reads
(N/mm, kPa, um); a dimensionless quantity has no unit in its name. The order of the
table is the order in which domain randomisation draws them (its first seven are the
training distribution) and the order of a study's columns.
"""

from __future__ import annotations

from dataclasses import dataclass

from pam_gym.lab import LabConfig
from pam_gym.params import PAMParams

__all__ = ["QUANTITIES", "Quantity", "quantity_values"]


@dataclass(frozen=True)
class Quantity:
    """A plant or rig quantity in its named unit: SI value = ``value * to_si`` (+ ``Patm``
    for a gauge pressure).

    :param name: the user-facing name, unit last (``payload_kg``)
    :param target: ``"plant"`` (a :class:`PAMParams` field) or ``"lab"`` (a
        :class:`LabConfig` field)
    :param field: the field it sets
    :param to_si: factor from the named unit to the field's SI unit
    :param doc: what it is, with the unit (axis labels, reports)
    :param gauge: a pressure above atmosphere (the plant's ``Patm`` is added)
    """

    name: str
    target: str
    field: str
    to_si: float
    doc: str
    gauge: bool = False

    def to_field(self, value: float, params: PAMParams) -> float:
        """The field's SI value for ``value`` in the named unit (``params`` gives Patm)."""
        return float(value) * self.to_si + (params.Patm if self.gauge else 0.0)

    def from_field(self, si: float, params: PAMParams) -> float:
        """The named-unit value of the field's SI value ``si``."""
        if self.gauge:
            si = si - params.Patm
        return float(si) / self.to_si

    def scaled_field(self, factor: float, params: PAMParams, lab: LabConfig) -> float:
        """The field's SI value for ``factor`` times this quantity's nominal value (a
        gauge pressure scales above atmosphere). Equal to ``factor`` times the field for
        every other quantity: the conversion to SI is then a pure factor."""
        si = float(getattr(params if self.target == "plant" else lab, self.field))
        if self.gauge:
            return params.Patm + factor * (si - params.Patm)
        return factor * si

    def of(self, params: PAMParams, lab: LabConfig) -> float:
        """This quantity of a plant and rig, in the named unit."""
        source = params if self.target == "plant" else lab
        return self.from_field(float(getattr(source, self.field)), params)

    def apply(self, params: PAMParams, lab: LabConfig,
              value: float) -> tuple[PAMParams, LabConfig]:
        """The plant and rig with this quantity set to ``value`` (named unit).

        :raises ValueError: the result is not a valid plant or rig (the message says why)
        """
        si = self.to_field(value, params)
        if self.target == "plant":
            return params.replace(**{self.field: si}), lab
        return params, lab.replace(**{self.field: si})


QUANTITIES: dict[str, Quantity] = {
    q.name: q
    for q in (
        Quantity("payload_kg", "plant", "M", 1.0, "moving mass, kg"),
        Quantity("stiffness_n_per_mm", "plant", "k", 1e3, "stiffness, N/mm"),
        Quantity("supply_kpa_gauge", "plant", "Ps", 1e3, "supply pressure, kPa gauge",
                 gauge=True),
        Quantity("discharge_coefficient", "plant", "Cf", 1.0,
                 "valve discharge coefficient"),
        Quantity("temperature_k", "plant", "T", 1.0, "air temperature, K"),
        Quantity("position_noise_um", "lab", "position_noise_m", 1e-6,
                 "position noise (1 sigma), um"),
        Quantity("pressure_noise_pa", "lab", "pressure_noise_pa", 1.0,
                 "pressure noise (1 sigma), Pa"),
        Quantity("damping_n_s_per_mm", "plant", "c", 1e3, "viscous damping, N s/mm"),
        Quantity("friction_mm_s", "plant", "mu", 1e-3, "pressure friction, mm s"),
        Quantity("valve_bandwidth_hz", "lab", "valve_bandwidth_hz", 1.0,
                 "valve spool bandwidth, Hz"),
        Quantity("position_quantum_um", "lab", "position_quantum_m", 1e-6,
                 "position quantum, um"),
        Quantity("pressure_quantum_pa", "lab", "pressure_quantum_pa", 1.0,
                 "pressure quantum, Pa"),
    )
}
"""Every quantity by name, in the draw order (module table)."""


def quantity_values(params: PAMParams, lab: LabConfig) -> dict[str, float]:
    """Every quantity of :data:`QUANTITIES` of a plant and rig, in its named unit."""
    return {name: q.of(params, lab) for name, q in QUANTITIES.items()}
