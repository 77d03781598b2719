"""pam-gym: a benchmark for controlling pneumatic artificial muscles.

``import pam_gym`` registers ``PAM-Track-v0`` (the linear rig) and ``PAM-Joint-v0`` (the
antagonistic joint) with Gymnasium (Gymnasium 1.x loads no plugins from entry points), so
``gym.make("PAM-Track-v0")`` and ``gym.make("pam_gym:PAM-Track-v0")`` both work.
"""

from pam_gym.lab import FIDELITIES, LabConfig
from pam_gym.params import PRESET_NAMES, PAMParams, preset, resolve_params
from pam_gym.registration import ENV_ID, register_envs
from pam_gym.rig import RigConfig

register_envs()

__all__ = [
    "ENV_ID",
    "FIDELITIES",
    "LabConfig",
    "PAMParams",
    "PRESET_NAMES",
    "preset",
    "register_envs",
    "resolve_params",
    "RigConfig",
]
__version__ = "0.1.0"
