"""The lab around the antagonistic joint: each muscle's valve spool and pressure sensor,
and the joint's angle encoder (fidelity ``lab``; docs/joint.md, "The lab around the joint").

Each muscle has the linear rig's lab elements (:class:`pam_gym.lab.LabConfig`, whose
defaults are used here, not repeated): its own valve with the 109 Hz first-order spool
lag and the +-2.5 V saturation, and its own MPX5700GP pressure sensor (300 Pa noise, 47.7
Pa quantum). The string potentiometer is replaced by an angle encoder:

=====================  ==============  ===============================================
element                lab default     source
=====================  ==============  ===============================================
angle quantum          95.9 urad       16 bits per revolution, 2 pi / 2^16 (1.92 um of
                                       cable at r = 20 mm, a fifth of the pot's 9.69 um)
angle noise (1 sigma)  50 urad         chosen, not measured: about half a code (1 um of
                                       cable), the jitter of a coupling and mount; the
                                       linear rig's 3.5 um noise is the pot's analogue
                                       path, which an encoder does not have
=====================  ==============  ===============================================

Fidelity ``ideal`` (:meth:`JointLabConfig.ideal`) switches every element off. A reading
is :func:`pam_gym.sensors.measure`: the true value plus white noise, rounded to the
quantum.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

from pam_gym.lab import LabConfig
from pam_gym.sensors import measure

__all__ = [
    "ANGLE_QUANTUM_RAD",
    "ANGLE_NOISE_RAD",
    "JointLabConfig",
    "JOINT_FIDELITIES",
    "resolve_joint_fidelity",
    "read_sensors",
]

#: A 16-bit encoder's resolution over one revolution, rad.
ANGLE_QUANTUM_RAD = 2.0 * math.pi / 2**16
#: White noise on the angle reading at fidelity lab, 1 sigma, rad (module table).
ANGLE_NOISE_RAD = 50e-6

_LAB = LabConfig.lab()


@dataclass(frozen=True)
class JointLabConfig:
    """Switchable elements of the lab around the joint (the module's table).

    :param valve_bandwidth_hz: each valve's first-order spool lag cut-off, Hz;
        ``math.inf`` = no lag.
    :param angle_noise_rad: white noise on the angle reading, 1 sigma, rad.
    :param angle_quantum_rad: angle resolution, rad; 0 = continuous.
    :param pressure_noise_pa: white noise on each pressure reading, 1 sigma, Pa.
    :param pressure_quantum_pa: pressure resolution, Pa; 0 = continuous.
    """

    valve_bandwidth_hz: float = _LAB.valve_bandwidth_hz
    angle_noise_rad: float = ANGLE_NOISE_RAD
    angle_quantum_rad: float = ANGLE_QUANTUM_RAD
    pressure_noise_pa: float = _LAB.pressure_noise_pa
    pressure_quantum_pa: float = _LAB.pressure_quantum_pa

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if (isinstance(value, bool) or not isinstance(value, (int, float))
                    or math.isnan(value) or value < 0.0):
                raise ValueError(
                    f"joint lab setting {f.name} = {value!r} must be a number >= 0 "
                    "(0 or, for the valve bandwidth, math.inf switches it off)"
                )
            if f.name != "valve_bandwidth_hz" and math.isinf(value):
                raise ValueError(f"joint lab setting {f.name} = {value!r} must be finite; "
                                 "pass 0 to switch it off")
        if self.valve_bandwidth_hz == 0.0:
            raise ValueError("joint lab setting valve_bandwidth_hz = 0 would freeze the "
                             "valves; pass a positive bandwidth, or math.inf for no lag")

    @classmethod
    def lab(cls) -> JointLabConfig:
        """The paper's rig around the joint (the default)."""
        return cls()

    @classmethod
    def ideal(cls) -> JointLabConfig:
        """No valve lag, exact measurements: the plant alone."""
        return cls(math.inf, 0.0, 0.0, 0.0, 0.0)

    def replace(self, **changes: float) -> JointLabConfig:
        """A copy with some elements changed (validated)."""
        return dataclasses.replace(self, **changes)


JOINT_FIDELITIES: tuple[str, ...] = ("lab", "ideal")


def resolve_joint_fidelity(fidelity: str | JointLabConfig) -> JointLabConfig:
    """``"lab"``, ``"ideal"`` or a :class:`JointLabConfig` -> a :class:`JointLabConfig`.

    :raises ValueError: for any other value, listing the valid ones.
    """
    if isinstance(fidelity, JointLabConfig):
        return fidelity
    if fidelity == "lab":
        return JointLabConfig.lab()
    if fidelity == "ideal":
        return JointLabConfig.ideal()
    raise ValueError(f"unknown joint fidelity {fidelity!r}; valid: 'lab', 'ideal' or a "
                     "pam_gym.joint_lab.JointLabConfig")


def read_sensors(theta: float, p1: float, p2: float, patm: float, lab: JointLabConfig,
                 z: tuple[float, float, float]) -> tuple[float, float, float]:
    """The joint's readings: (angle rad, gauge pressure 1 Pa, gauge pressure 2 Pa).

    Each is :func:`pam_gym.sensors.measure` of the true value with its noise and quantum.

    :param theta: true angle, rad. :param p1, p2: true absolute pressures, Pa.
    :param patm: atmospheric pressure, Pa. :param lab: the lab elements.
    :param z: three standard-normal draws (angle, pressure 1, pressure 2).
    """
    return (measure(theta, lab.angle_noise_rad, lab.angle_quantum_rad, z[0]),
            measure(p1 - patm, lab.pressure_noise_pa, lab.pressure_quantum_pa, z[1]),
            measure(p2 - patm, lab.pressure_noise_pa, lab.pressure_quantum_pa, z[2]))
