"""The envs pam-eval scores, and what differs between them: names, plants, labs, quantities.

``pam-eval --env PAM-Track-v0`` (the default: the linear rig) or ``--env PAM-Joint-v0``
(the antagonistic joint, docs/joint_evaluation.md). Everything env-specific that the
suite, the studies and the CLI need is looked up here:

- :data:`JOINT_CONTROLLERS`, the one table of pam-eval's controller names on the joint:
  ``--controller pismc smc pid ppo sac`` run the joint's laws ``pismc_joint``,
  ``smc_joint``, ``pid_joint`` and the agent families ``ppo_joint``, ``sac_joint``; the
  ``_joint`` names themselves work too (:func:`resolve_controllers`).
- :func:`resolve_plant` and :func:`resolve_lab`: a plant (``PAMParams`` on the rig, a
  :class:`pam_gym.eval.joint_runner.JointPlant` on the joint) and its lab
  (``LabConfig``, ``JointLabConfig``) from what a user passed.
- :func:`env_of`: which env a plant is for (a run's env is its plant's type).
- :func:`quantities`: the quantities a study of the env sweeps and records
  (:data:`pam_gym.quantities.QUANTITIES`,
  :data:`pam_gym.eval.joint_quantities.JOINT_QUANTITIES`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from pam_gym.registration import ENV_ID, JOINT_ENV_ID

__all__ = ["EVAL_ENVS", "JOINT_CONTROLLERS", "check_env", "env_of", "is_joint_controller",
           "joint_name", "quantities", "quantity_values", "resolve_controllers",
           "resolve_lab", "resolve_plant"]

EVAL_ENVS: tuple[str, ...] = (ENV_ID, JOINT_ENV_ID)
"""The envs pam-eval scores; the first is the default."""

JOINT_CONTROLLERS: dict[str, str] = {
    "pismc": "pismc_joint",
    "smc": "smc_joint",
    "pid": "pid_joint",
    "ppo": "ppo_joint",
    "sac": "sac_joint",
}
"""pam-eval's controller name -> the controller it runs on PAM-Joint-v0 (module docs).
A name on the right that this install does not register yet is refused with a message
(:func:`resolve_controllers`)."""


def check_env(env: Any) -> str:
    """``env`` if it is one of :data:`EVAL_ENVS`.

    :raises ValueError: any other value, listing the valid ones
    """
    if env not in EVAL_ENVS:
        raise ValueError(f"env = {env!r} is not an env pam-eval scores; valid: "
                         f"{', '.join(EVAL_ENVS)}")
    return env


def env_of(params: Any) -> str:
    """The env a plant is for: PAM-Joint-v0 for a JointPlant, else PAM-Track-v0."""
    from pam_gym.eval.joint_runner import JointPlant

    return JOINT_ENV_ID if isinstance(params, JointPlant) else ENV_ID


def is_joint_controller(name: str) -> bool:
    """Whether ``name`` (or the family of a seed label ``ppo_joint@3``) is one of the
    joint's controllers (a value of :data:`JOINT_CONTROLLERS`)."""
    return name.partition("@")[0] in JOINT_CONTROLLERS.values()


def joint_name(name: str) -> str | None:
    """The joint's controller for pam-eval's ``name`` (``pid`` -> ``pid_joint``,
    ``ppo@3`` -> ``ppo_joint@3``, ``pid_joint`` -> itself), or None if it has none."""
    base, at, seed = name.partition("@")
    target = JOINT_CONTROLLERS.get(base, base if base in JOINT_CONTROLLERS.values()
                                   else None)
    return None if target is None else target + at + seed


def resolve_controllers(names: Sequence[str], env: str,
                        available: Sequence[str] | None = None) -> list[str]:
    """The controllers pam-eval runs for ``--controller names`` on ``env``.

    On PAM-Track-v0 the names stay as they are, but a joint controller is refused; on
    PAM-Joint-v0 each becomes its joint controller (:func:`joint_name`).

    :param available: the registered names (default ``controllers.available()``)
    :raises ValueError: a joint controller on the rig, a name with no joint counterpart,
        or one whose joint controller this install does not have yet; each message says
        why and what to pass instead
    """
    check_env(env)
    if available is None:
        from pam_gym import controllers

        available = controllers.available()
    out = []
    for name in names:
        if env == ENV_ID:
            if is_joint_controller(name):
                rig = [k for k, v in JOINT_CONTROLLERS.items()
                       if v == name.partition("@")[0]][0]
                raise ValueError(f"{name!r} is a {JOINT_ENV_ID} controller (two valves); "
                                 f"pass --env {JOINT_ENV_ID}, or {rig!r} for {ENV_ID}")
            out.append(name)
            continue
        target = joint_name(name)
        if target is None:
            raise ValueError(f"{name!r} has no {JOINT_ENV_ID} counterpart; on the joint "
                             f"pass one of {', '.join(JOINT_CONTROLLERS)} (or their _joint "
                             f"names), or --env {ENV_ID} for the rig's {name!r}")
        base = target.partition("@")[0]
        if base not in available:
            have = [k for k, v in JOINT_CONTROLLERS.items() if v in available]
            raise ValueError(f"{name!r} on {JOINT_ENV_ID} is {base!r}, which this install "
                             f"does not provide yet; available on the joint: "
                             f"{', '.join(have) or 'none'}")
        out.append(target)
    return out


def resolve_plant(env: str, params: Any) -> Any:
    """The plant of ``env`` from what a user passed (None: the default one).

    PAM-Track-v0: :func:`pam_gym.params.resolve_params` (a preset name, overrides dict,
    PAMParams). PAM-Joint-v0: :func:`pam_gym.eval.joint_runner.resolve_joint_plant` (a
    JointPlant, JointParams, muscle preset name, PAMParams or a dict of JointParams
    fields and ``co_contraction_pa``).

    :raises ValueError: a plant the env cannot take (the message says why)
    """
    if check_env(env) == ENV_ID:
        from pam_gym.params import resolve_params

        return resolve_params(params)
    from pam_gym.eval.joint_runner import resolve_joint_plant

    return resolve_joint_plant(params)


def resolve_lab(env: str, fidelity: Any) -> Any:
    """The lab of ``env``: ``"lab"``, ``"ideal"`` (both envs), ``"rig"`` (PAM-Track-v0
    only) or the env's config object.

    :raises ValueError: an unknown fidelity, or ``rig`` on the joint (it has no rig tier)
    """
    if check_env(env) == ENV_ID:
        from pam_gym.lab import resolve_fidelity

        return resolve_fidelity(fidelity)
    from pam_gym.joint_lab import resolve_joint_fidelity

    if fidelity == "rig":
        raise ValueError(f"fidelity 'rig' is the linear rig's tier; {JOINT_ENV_ID} has "
                         "'lab' and 'ideal' (or a pam_gym.joint_lab.JointLabConfig)")
    return resolve_joint_fidelity(fidelity)


def quantities(env: str) -> Mapping[str, Any]:
    """The quantities a study of ``env`` sweeps and records, by name."""
    if check_env(env) == ENV_ID:
        from pam_gym.quantities import QUANTITIES

        return QUANTITIES
    from pam_gym.eval.joint_quantities import JOINT_QUANTITIES

    return JOINT_QUANTITIES


def quantity_values(params: Any, lab: Any) -> dict[str, float]:
    """Every quantity of :func:`quantities` of a plant's env, of the plant and its lab."""
    return {name: q.of(params, lab) for name, q in quantities(env_of(params)).items()}
