"""The lab around the plant: valve spool lag and the sensors' noise and resolution.

Fidelity ``lab`` (the default) models the paper's rig (the docs' model page,
docs/model.md, "The lab around the plant"); ``ideal`` switches every element off and
leaves exactly the plant with noise-free, unquantised measurements. Each element is a
field and can be switched on its own
(``LabConfig.lab().replace(valve_bandwidth_hz=math.inf)``). Fidelity ``rig``
(:class:`pam_gym.rig.RigConfig`, a subclass) adds the elements of a real rig that the
paper's model lacks.

Where the default figures come from:

============================  =============  =================================================
element                       lab default    source
============================  =============  =================================================
valve spool lag               109 Hz         Enfield LS-V05s bandwidth (paper, Setup)
command saturation            +-2.5 V        paper; the action space maps [-1, 1] onto it
position quantum              9.69 um        SP2-12 pot, 317.5 mm over 0-10 V, read by a
                                             16-bit +-10 V DAQ (PCI-6221): 20 V / 2^16 per code
position noise (1 sigma)      3.5 um         calibrated once, for all experiments, against
                                             Table 4's two steady-state errors (0.05 mm):
                                             the value on a 0-8 um grid for which PISMC on
                                             the reconstructed plant gives both closest to
                                             0.05 mm over seeds 0-9 (mean squared log ratio)
pressure quantum              47.7 Pa        MPX5700GP, 6.4 mV/kPa, on the same DAQ
pressure noise (1 sigma)      300 Pa         "a few tenths of a kPa": the transducer's order
                                             of magnitude
============================  =============  =================================================

At the calibrated noise, ``pam-eval --controller pismc --seeds 10 --experiments poly7_rest
step`` gives steady-state errors of 0.042 +- 0.006 mm and 0.055 +- 0.003 mm (mean +-
sample std over seeds 0-9); ``python -m pam_gym.eval.calibration`` reruns the grid
(:mod:`pam_gym.eval.calibration`) and chooses 3.5 um.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

__all__ = ["LabConfig", "FIDELITIES", "resolve_fidelity"]

_DAQ_VOLTS_PER_CODE = 20.0 / 2**16  # PCI-6221, +-10 V input range, 16 bit
_POT_M_PER_VOLT = 317.5e-3 / 10.0  # SP2-12: 12.5 in stroke over 0-10 V
_PRESSURE_PA_PER_VOLT = 1e3 / 6.4e-3  # MPX5700GP: 6.4 mV/kPa


@dataclass(frozen=True)
class LabConfig:
    """Switchable elements of the rig around the plant (the module's table).

    :param valve_bandwidth_hz: first-order spool lag cut-off, Hz; ``math.inf`` = no lag.
    :param position_noise_m: white noise on the position reading, 1 sigma, m.
    :param position_quantum_m: position resolution, m; 0 = continuous.
    :param pressure_noise_pa: white noise on the pressure reading, 1 sigma, Pa.
    :param pressure_quantum_pa: pressure resolution, Pa; 0 = continuous.
    """

    valve_bandwidth_hz: float = 109.0
    position_noise_m: float = 3.5e-6
    position_quantum_m: float = _POT_M_PER_VOLT * _DAQ_VOLTS_PER_CODE
    pressure_noise_pa: float = 300.0
    pressure_quantum_pa: float = _PRESSURE_PA_PER_VOLT * _DAQ_VOLTS_PER_CODE

    def __post_init__(self) -> None:
        for f in dataclasses.fields(LabConfig):  # a subclass (RigConfig) checks its own
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or math.isnan(value) or value < 0.0:
                raise ValueError(
                    f"lab setting {f.name} = {value!r} must be a number >= 0 "
                    "(0 or, for the valve bandwidth, math.inf switches it off)"
                )
        if self.valve_bandwidth_hz == 0.0:
            raise ValueError(
                "lab setting valve_bandwidth_hz = 0 would freeze the valve; "
                "pass a positive bandwidth, or math.inf for no lag"
            )
        for name in ("position_noise_m", "position_quantum_m", "pressure_noise_pa",
                     "pressure_quantum_pa"):
            if math.isinf(getattr(self, name)):
                raise ValueError(f"lab setting {name} must be finite")

    @classmethod
    def lab(cls) -> LabConfig:
        """The paper's rig (the default)."""
        return cls()

    @classmethod
    def ideal(cls) -> LabConfig:
        """No valve lag, exact measurements: the plant alone."""
        return cls(math.inf, 0.0, 0.0, 0.0, 0.0)

    def replace(self, **changes: float) -> LabConfig:
        """A copy with some elements changed (validated)."""
        return dataclasses.replace(self, **changes)


FIDELITIES: tuple[str, ...] = ("lab", "ideal", "rig")


def resolve_fidelity(fidelity: str | LabConfig) -> LabConfig:
    """``"lab"``, ``"ideal"``, ``"rig"`` or a :class:`LabConfig` -> a :class:`LabConfig`.

    ``"rig"`` is :class:`pam_gym.rig.RigConfig` at its defaults: the lab plus the elements
    of a real rig that the paper's model lacks (a ``RigConfig`` is a ``LabConfig``).

    :raises ValueError: for any other value, listing the valid names.
    """
    if isinstance(fidelity, LabConfig):
        return fidelity
    if fidelity == "lab":
        return LabConfig.lab()
    if fidelity == "ideal":
        return LabConfig.ideal()
    if fidelity == "rig":
        from pam_gym.rig import RigConfig  # rig.py builds on this module

        return RigConfig()
    raise ValueError(
        f"unknown fidelity {fidelity!r}; valid: 'lab', 'ideal', 'rig', or a "
        "pam_gym.LabConfig (a pam_gym.RigConfig is one)"
    )
