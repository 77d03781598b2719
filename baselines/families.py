"""The shipped policy families: one table of every trained-agent name.

A *family* is what ``controllers.make(name)`` and ``pam-eval --controller name`` take
for a trained agent: an SB3 algorithm trained one way, whose agents are shipped in
``baselines/policies/<name>/`` (one agent in the folder itself, and/or training seeds in
``<name>/seed_<s>/``; ``pam-eval --controller <name>`` scores every shipped seed and
reports their interquartile mean, ``<name>@<s>`` one seed). Everything that lists,
finds, loads, ships or scores trained agents reads this table (:data:`FAMILIES`):

==============  =========  ========================  ==========================================
family          algorithm  hyperparameter file       what it is
==============  =========  ========================  ==========================================
``ppo``         PPO        ``ppo_integral.yml``      PPO with the error integral (its seeds;
                                                     the agent in ``ppo/`` is ``ppo.yml``'s)
``sac``         SAC        ``sac.yml``               SAC
``td3``         TD3        ``td3.yml``               TD3
``ppo_rig``     PPO        ``ppo_rig.yml``           PPO trained on the rig tier
``pismc+ppo``   PPO        ``pismc_ppo.yml``         residual RL: PPO's bounded correction
                                                     added to PISMC's command
                                                     (:mod:`pam_gym.baselines.residual`)
``sac_rig``     SAC        ``sac_rig.yml``           SAC trained on the rig tier
``td3_rig``     TD3        ``td3_rig.yml``           TD3 trained on the rig tier
``ppo_joint``   PPO        ``ppo_joint.yml``         PPO on PAM-Joint-v0: both valves directly
                                                     (observation (11,), action (2,))
``sac_joint``   SAC        ``sac_joint.yml``         SAC on PAM-Joint-v0: both valves directly
==============  =========  ========================  ==========================================

Each family records the env its agents act on (:attr:`PolicyFamily.env_id`): the rig's
``PAM-Track-v0`` for all but the ``*_joint`` ones, ``PAM-Joint-v0`` for those. A
controller of one env is refused on the other's spaces with the name to use instead,
and a model trained on one env is refused by a family of the other
(:mod:`pam_gym.baselines.policy`).

``pam-train --algo`` takes the SB3 algorithm (:data:`pam_gym.baselines.config.ALGOS`);
the family is chosen by the hyperparameter file (the residual one records itself in the
model card) and by ``python -m pam_gym.baselines.ship copy RUN --family NAME``, which
ships a run into the family's folder. A family with nothing shipped yet is refused with
the folder it looked in and the commands that train and ship it
(:meth:`PolicyFamily.nothing_shipped`).

A new family is one more row of :data:`FAMILIES`; this module imports nothing heavy
(``import controllers`` reads it to register the names).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from pam_gym.registration import ENV_ID, JOINT_ENV_ID

__all__ = [
    "FAMILIES",
    "FAMILY_NAMES",
    "PolicyFamily",
    "families_of_env",
    "get_family",
    "is_family",
]


@dataclass(frozen=True)
class PolicyFamily:
    """One row of :data:`FAMILIES`.

    :param name: the controller name (``controllers.make(name)``) and the folder name in
        ``baselines/policies/``.
    :param algo: the SB3 algorithm, ``ppo``, ``sac`` or ``td3`` (``pam-train --algo``).
    :param config: the hyperparameter file its shipped seeds train with, in
        ``baselines/hyperparams/``.
    :param residual_on: the registered classical controller whose command the policy
        corrects (``"pismc"``), or None for a policy that commands the valve itself.
    :param description: one line for listings.
    :param env_id: the env its agents act on (and train on): ``PAM-Track-v0`` or
        ``PAM-Joint-v0``.
    """

    name: str
    algo: str
    config: str
    residual_on: str | None = None
    description: str = ""
    env_id: str = ENV_ID

    @property
    def is_joint(self) -> bool:
        """Whether its agents act on ``PAM-Joint-v0`` (both valves, observation (11,))."""
        return self.env_id == JOINT_ENV_ID

    @property
    def is_residual(self) -> bool:
        """Whether the policy adds a correction to a classical controller's command."""
        return self.residual_on is not None

    @property
    def factory(self) -> str:
        """The registry spec of its controller factory, ``module:attr``
        (``pam_gym.baselines.policy:make_pismc_ppo`` for ``pismc+ppo``)."""
        return "pam_gym.baselines.policy:make_" + re.sub(r"[^a-z0-9_]", "_", self.name)

    def folder(self, root: Path | None = None) -> Path:
        """The family's folder: ``<root>/<name>/`` (root default
        :data:`pam_gym.baselines.POLICIES_DIR`, read when called)."""
        if root is None:
            from pam_gym import baselines

            root = baselines.POLICIES_DIR
        return Path(root) / self.name

    def train_command(self) -> str:
        """The ``pam-train`` command that trains its five seeds into ``runs/<name>/``."""
        return (f"pam-train --algo {self.algo} --config baselines/hyperparams/{self.config} "
                f"--seeds 0-4 --out runs/{self.name}")

    def ship_command(self) -> str:
        """The command that ships one trained seed into ``<name>/seed_<s>/``."""
        return (f"python -m pam_gym.baselines.ship copy runs/{self.name}/seed_<s> "
                f"--seed-folder --family {self.name}")

    def nothing_shipped(self, root: Path | None = None) -> str:
        """The message for a family with no agent in its folder: where it looked and how
        to train and ship one."""
        return (f"{self.name!r} has no shipped agent: {str(self.folder(root))!r} holds "
                f"neither a model.zip nor seed_<s>/model.zip; train it with "
                f"`{self.train_command()}` and ship each seed with `{self.ship_command()}` "
                f"(or pass model_path=..., pam-eval --model PATH)")


#: Every shipped policy family, by name (module table).
FAMILIES: dict[str, PolicyFamily] = {f.name: f for f in (
    PolicyFamily("ppo", "ppo", "ppo_integral.yml",
                 description="PPO (its seeds trained with the error integral)"),
    PolicyFamily("sac", "sac", "sac.yml", description="SAC"),
    PolicyFamily("td3", "td3", "td3.yml", description="TD3"),
    PolicyFamily("ppo_rig", "ppo", "ppo_rig.yml", description="PPO trained on the rig tier"),
    PolicyFamily("pismc+ppo", "ppo", "pismc_ppo.yml", residual_on="pismc",
                 description="residual RL: PPO's bounded correction to PISMC's command"),
    PolicyFamily("sac_rig", "sac", "sac_rig.yml", description="SAC trained on the rig tier"),
    PolicyFamily("td3_rig", "td3", "td3_rig.yml", description="TD3 trained on the rig tier"),
    PolicyFamily("ppo_joint", "ppo", "ppo_joint.yml", env_id=JOINT_ENV_ID,
                 description="PPO on PAM-Joint-v0, acting on both valves"),
    PolicyFamily("sac_joint", "sac", "sac_joint.yml", env_id=JOINT_ENV_ID,
                 description="SAC on PAM-Joint-v0, acting on both valves"),
)}
#: The family names, in table order.
FAMILY_NAMES: tuple[str, ...] = tuple(FAMILIES)


def is_family(name: str) -> bool:
    """Whether ``name`` is a policy family (``"ppo@3"`` is a seed's label, not one)."""
    return name in FAMILIES


def get_family(name: str) -> PolicyFamily:
    """The family called ``name``.

    :raises ValueError: not a family (the message lists them).
    """
    try:
        return FAMILIES[name]
    except (KeyError, TypeError):
        raise ValueError(f"{name!r} is not a policy family; the trained agents are "
                         f"{', '.join(FAMILY_NAMES)}") from None


def families_of_env(env_id: str) -> tuple[str, ...]:
    """The names of the families whose agents act on ``env_id``, in table order."""
    return tuple(f.name for f in FAMILIES.values() if f.env_id == env_id)
