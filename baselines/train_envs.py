"""The envs pam-train trains on, and what differs between them: one table, one place.

==================  ============================  ====================================
env id              scalar env                    held-out error
==================  ============================  ====================================
``PAM-Track-v0``    :class:`pam_gym.env.          ``|x - x_D|``, mm
                    PAMTrackEnv`
``PAM-Joint-v0``    :class:`pam_gym.joint_env.    ``|theta - theta_D|`` as mm of cable
                    PAMJointEnv`                  at the pulley (``r |theta -
                                                  theta_D|``, the episode's r) and as
                                                  degrees
==================  ============================  ====================================

The held-out error is read from ``info`` (the true state: scoring only, never the
agent's input). Options that only PAM-Track-v0 has are refused for the joint
(:func:`check_env_kwargs`): the error integral (``env_kwargs.error_integral``), the
residual policy on PISMC (``env_wrapper``), and the rig fidelity tier (``fidelity:
rig``); the joint's own keyword arguments are those of
:class:`pam_gym.joint_env.PAMJointEnv`.
"""

from __future__ import annotations

import inspect
import math
from typing import Any

from pam_gym.registration import ENV_ID, JOINT_ENV_ID

__all__ = ["JOINT_FIDELITIES", "TRAIN_ENV_IDS", "check_env_id", "check_env_kwargs",
           "env_class", "env_default", "error_columns", "tracking_errors"]

#: The env ids pam-train trains on (a config's top-level key).
TRAIN_ENV_IDS: tuple[str, ...] = (ENV_ID, JOINT_ENV_ID)
#: The fidelity names the joint takes in a config (``pam_gym.joint_lab``).
JOINT_FIDELITIES: tuple[str, ...] = ("lab", "ideal")


def check_env_id(env_id: Any) -> str:
    """``env_id`` if pam-train trains on it.

    :raises ValueError: another id (the message lists :data:`TRAIN_ENV_IDS`).
    """
    if env_id not in TRAIN_ENV_IDS:
        raise ValueError(f"env id {env_id!r}: pam-train trains on "
                         f"{' and '.join(TRAIN_ENV_IDS)} only")
    return str(env_id)


def env_class(env_id: str) -> type:
    """The scalar env class of ``env_id``."""
    if check_env_id(env_id) == JOINT_ENV_ID:
        from pam_gym.joint_env import PAMJointEnv

        return PAMJointEnv
    from pam_gym.env import PAMTrackEnv

    return PAMTrackEnv


def env_default(env_id: str, name: str) -> Any:
    """The default of the scalar env's argument ``name`` (read from its signature, not
    copied)."""
    return inspect.signature(env_class(env_id)).parameters[name].default


def check_env_kwargs(env_id: str, env_kwargs: dict[str, Any], where: str,
                     env_wrapper: Any = None) -> None:
    """Refuse, for the joint, the options only PAM-Track-v0 has and arguments its env
    does not take (module docs); the rig's arguments are checked by its env as before.

    :raises ValueError: naming the option, why, and what to do instead.
    """
    if check_env_id(env_id) != JOINT_ENV_ID:
        return
    if env_wrapper is not None:
        raise ValueError(f"{where}: env_wrapper = {env_wrapper!r} is a {ENV_ID} option (the "
                         f"residual policy on PISMC); {JOINT_ENV_ID} agents act on both "
                         "valves directly: drop env_wrapper")
    if "error_integral" in env_kwargs:
        raise ValueError(f"{where}: env_kwargs.error_integral is a {ENV_ID} option; "
                         f"{JOINT_ENV_ID}'s observation has no error integral: drop it")
    fidelity = env_kwargs.get("fidelity", "lab")
    if fidelity not in JOINT_FIDELITIES:
        raise ValueError(f"{where}: env_kwargs.fidelity = {fidelity!r}; {JOINT_ENV_ID} "
                         f"takes {' or '.join(map(repr, JOINT_FIDELITIES))} (the rig tier "
                         f"'rig' is {ENV_ID}'s)")
    valid = [p for p in inspect.signature(env_class(env_id)).parameters if p != "self"]
    unknown = sorted(set(env_kwargs) - set(valid))
    if unknown:
        raise ValueError(f"{where}: env_kwargs {', '.join(unknown)} are not arguments of "
                         f"{JOINT_ENV_ID}; valid: {', '.join(valid)}")


def error_columns(env_id: str) -> tuple[str, ...]:
    """The held-out error figures of ``env_id`` (after ``mean_return``), in the order
    of ``evaluations.csv``: mean over all policy steps, then the mean over episodes of
    the worst error after the first second."""
    base = ("mean_abs_error_mm", "max_error_mm")
    if check_env_id(env_id) == JOINT_ENV_ID:
        return (*base, "mean_abs_error_deg", "max_error_deg")
    return base


def tracking_errors(env_id: str, env: Any, info: dict[str, Any]) -> tuple[float, ...]:
    """One step's tracking errors from ``info`` (true state), in the units of
    :func:`error_columns`: (mm,) for the rig; (mm of cable at the pulley, degrees) for
    the joint, with the pulley radius r of the env's current episode (``env.joint.r``)."""
    if env_id == JOINT_ENV_ID:
        e_rad = abs(info["theta"] - info["theta_ref"])
        return (e_rad * env.unwrapped.joint.r * 1e3, math.degrees(e_rad))
    return (abs(info["x"] - info["x_ref"]) * 1e3,)
