"""pam-gym: a benchmark for controlling pneumatic artificial muscles."""

from pam_gym.params import PRESET_NAMES, PAMParams, preset, resolve_params

__all__ = ["PAMParams", "PRESET_NAMES", "preset", "resolve_params"]
__version__ = "0.1.0"
