"""The quantities of the joint a study varies and records, each under one name.

The joint's counterpart of :data:`pam_gym.quantities.QUANTITIES`: ``pam-eval --env
PAM-Joint-v0 --sweep NAME=LO:HI:N`` sweeps one of them, and a joint study's
``cases.csv`` has one column each. The joint's own fields keep their
:class:`pam_gym.joint.JointParams` names in SI units (the issue's "payload m, r,
co-contraction level"); the muscles' and the lab's keep the linear rig's names:

=========================  ==========================================  =================
name                       what                                        unit
=========================  ==========================================  =================
``m``                      the link's point mass (the payload)         kg
``r``                      pulley radius                               m
``l``                      distance of the mass from the axis          m
``b_j``                    joint damping                               N m s/rad
``J_add``                  inertia besides the point mass              kg m^2
``co_contraction_pa``      sum of both gauge pressures held            Pa
                           (:class:`pam_gym.eval.joint_runner.
                           JointPlant`: the start and the drive's
                           set point)
``supply_kpa_gauge``       both muscles' supply pressure               kPa gauge
``discharge_coefficient``  both valves' discharge coefficient          -
``temperature_k``          air temperature                             K
``damping_n_s_per_mm``     each muscle's viscous damping c             N s/mm
``friction_mm_s``          each muscle's pressure friction mu          mm s
``valve_bandwidth_hz``     each valve's spool bandwidth                Hz
``angle_noise_rad``        encoder noise, 1 sigma                      rad
``angle_quantum_rad``      encoder resolution                          rad
``pressure_noise_pa``      each pressure sensor's noise, 1 sigma       Pa
``pressure_quantum_pa``    each pressure sensor's resolution           Pa
=========================  ==========================================  =================

Setting a quantity (:meth:`JointQuantity.apply`) changes the plant, not the task: the
result's references stay mapped with the joint they were mapped with before
(:attr:`pam_gym.eval.joint_runner.JointPlant.task`). A value the joint cannot take (its
contraction range x0 +- r theta_max outside the workspace, a weight it cannot hold, a
co-contraction that cannot hold +-theta_max) raises ``ValueError`` saying why.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from pam_gym.eval.joint_runner import JointPlant
from pam_gym.joint_lab import JointLabConfig
from pam_gym.lab import LabConfig
from pam_gym.quantities import QUANTITIES

__all__ = ["JOINT_QUANTITIES", "JointQuantity", "joint_quantity_values"]


@dataclass(frozen=True)
class JointQuantity:
    """A joint, co-contraction, muscle or lab quantity under its name (module table).

    :param name: the name (``m``, ``supply_kpa_gauge``, ...)
    :param target: ``"joint"`` (a JointParams field), ``"plant"`` (the JointPlant's
        ``co_contraction_pa``), ``"muscle"`` (a :data:`pam_gym.quantities.QUANTITIES`
        quantity of both muscles' PAMParams) or ``"lab"`` (a JointLabConfig field)
    :param field: the field it sets (for ``muscle``: the rig quantity's name)
    :param doc: what it is, with the unit (axis labels, reports)
    """

    name: str
    target: str
    field: str
    doc: str

    def of(self, plant: JointPlant, lab: JointLabConfig) -> float:
        """This quantity of a plant and lab, in its unit."""
        if self.target == "joint":
            return float(getattr(plant.joint, self.field))
        if self.target == "plant":
            return float(getattr(plant, self.field))
        if self.target == "muscle":
            return QUANTITIES[self.field].of(plant.muscle, _MUSCLE_LAB)
        return float(getattr(lab, self.field))

    def apply(self, plant: JointPlant, lab: JointLabConfig,
              value: float) -> tuple[JointPlant, JointLabConfig]:
        """The plant and lab with this quantity set to ``value`` (module docs).

        :raises ValueError: the result is not a valid joint or lab (the message says why)
        """
        v = float(value)
        task = plant.reference_joint
        if self.target == "plant":
            return plant.replace(**{self.field: v}, task=task), lab
        if self.target == "lab":
            return plant, lab.replace(**{self.field: v})
        if self.target == "joint":
            joint = dataclasses.replace(plant.joint, **{self.field: v})
        else:
            q = QUANTITIES[self.field]
            muscle = plant.muscle.replace(**{q.field: q.to_field(v, plant.muscle)})
            joint = dataclasses.replace(plant.joint, muscle=muscle)
        return plant.replace(joint=joint, task=task), lab


# a rig quantity reads a lab; a muscle quantity's value does not depend on it
_MUSCLE_LAB = LabConfig.lab()

JOINT_QUANTITIES: dict[str, JointQuantity] = {
    q.name: q
    for q in (
        JointQuantity("m", "joint", "m", "link mass m, kg"),
        JointQuantity("r", "joint", "r", "pulley radius r, m"),
        JointQuantity("l", "joint", "l", "link length l, m"),
        JointQuantity("b_j", "joint", "b_j", "joint damping b_j, N m s/rad"),
        JointQuantity("J_add", "joint", "J_add", "added inertia J_add, kg m^2"),
        JointQuantity("co_contraction_pa", "plant", "co_contraction_pa",
                      "co-contraction P1 + P2 (gauge), Pa"),
        *(JointQuantity(name, "muscle", name, f"both muscles' {QUANTITIES[name].doc}")
          for name in ("supply_kpa_gauge", "discharge_coefficient", "temperature_k",
                       "damping_n_s_per_mm", "friction_mm_s")),
        JointQuantity("valve_bandwidth_hz", "lab", "valve_bandwidth_hz",
                      "valve spool bandwidth, Hz"),
        JointQuantity("angle_noise_rad", "lab", "angle_noise_rad",
                      "angle noise (1 sigma), rad"),
        JointQuantity("angle_quantum_rad", "lab", "angle_quantum_rad", "angle quantum, rad"),
        JointQuantity("pressure_noise_pa", "lab", "pressure_noise_pa",
                      "pressure noise (1 sigma), Pa"),
        JointQuantity("pressure_quantum_pa", "lab", "pressure_quantum_pa",
                      "pressure quantum, Pa"),
    )
}
"""Every joint quantity by name, in the order of a joint study's columns (module table)."""


def joint_quantity_values(plant: JointPlant, lab: JointLabConfig) -> dict[str, float]:
    """Every quantity of :data:`JOINT_QUANTITIES` of a plant and lab, in its unit."""
    return {name: q.of(plant, lab) for name, q in JOINT_QUANTITIES.items()}
