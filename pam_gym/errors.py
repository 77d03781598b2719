"""Exceptions of pam-gym.

Bad arguments raise the built-in ``ValueError`` with a message that names the value, the
constraint and the fix; this module holds the errors that are not about arguments.
"""

from __future__ import annotations

__all__ = ["SimulationError"]


class SimulationError(RuntimeError):
    """The plant's integration produced a non-finite state (NaN or inf).

    Raised by ``PAM-Track-v0`` (and its vector env) instead of returning NaN. The message
    holds the state before the step (x m, v m/s, P Pa absolute, spool V), the valve
    command (V) and the state the integrator returned. The env must be reset afterwards.
    """
