"""Controllers for PAM-Track: the paper's PISMC, a traditional model-based SMC and a PID.

``controllers.make(name, **gains)`` builds one; ``controllers.available()`` lists the
names; ``@controllers.register(name)`` and ``controllers.register_lazy(name,
"module:attr")`` add more, and so does an entry point in the group
``pam_gym.controllers``. Every controller acts on the observation only
(:mod:`pam_gym.observation`) and follows :class:`pam_gym.controllers.base.Controller`;
the built-in ones also follow :class:`pam_gym.controllers.base.BatchController` (n rigs
at once, ``reset_batch``/``act_batch``; :func:`is_batched` tells which do).

=========================  ==========================================================
name                       controller
=========================  ==========================================================
``pismc``                  the paper's PI sliding-mode law, eqs 17-25 (docs/model.md)
``pismc_unsquared``        the same with lambda instead of lambda^2 (ablation)
``smc``                    traditional integral SMC with model-based equivalent control
``pid``                    PID with derivative filter, anti-windup, velocity feedforward
``pismc_joint``,           PISMC and PID on PAM-Joint-v0: the angle carried to the cable
``pid_joint``              (r theta), the command through the differential drive
                           (:mod:`pam_gym.controllers.joint_position`), imported lazily
``smc_joint``              the traditional SMC on PAM-Joint-v0, from the joint's own
                           third-order model, through the same drive
                           (:mod:`pam_gym.controllers.joint_smc`), imported lazily
``ppo``, ``sac``, ``td3``  the RL baselines (:mod:`pam_gym.baselines.policy`), imported lazily
``ppo_rig``, ``pismc+ppo``  and every other policy family of
                           :data:`pam_gym.baselines.families.FAMILIES` (PPO on the rig
                           tier; PPO's bounded correction of PISMC's command)
=========================  ==========================================================
"""

from pam_gym.controllers.base import (
    BaseBatchController,
    BaseController,
    BatchController,
    Controller,
    NonFiniteCommandError,
    is_batched,
)
from pam_gym.controllers.pid import PID
from pam_gym.controllers.pismc import PISMC
from pam_gym.controllers.registry import (
    ENTRY_POINT_GROUP,
    available,
    make,
    register,
    register_lazy,
    unregister,
)
from pam_gym.controllers.smc import SMC

__all__ = [
    "BaseBatchController",
    "BaseController",
    "BatchController",
    "Controller",
    "NonFiniteCommandError",
    "ENTRY_POINT_GROUP",
    "PID",
    "PISMC",
    "SMC",
    "available",
    "is_batched",
    "make",
    "register",
    "register_lazy",
    "unregister",
]


def _pismc_unsquared(**overrides: float | bool) -> PISMC:
    """The ablation: PISMC with lambda instead of lambda^2 (square_lambda=False)."""
    overrides.setdefault("square_lambda", False)
    return PISMC(**overrides)


register("pismc")(PISMC)
register("pismc_unsquared")(_pismc_unsquared)
register("smc")(SMC)
register("pid")(PID)
# The laws on the joint (PAM-Joint-v0's spaces): own names, as pam-eval's rig runs refuse them.
register_lazy("pismc_joint", "pam_gym.controllers.joint_position:pismc_joint")
register_lazy("pid_joint", "pam_gym.controllers.joint_position:pid_joint")
register_lazy("smc_joint", "pam_gym.controllers.joint_smc:smc_joint")
# The RL baselines, one per row of the family table: imported (with torch) only when made.
def _register_families() -> None:
    from pam_gym.baselines.families import FAMILIES

    for family in FAMILIES.values():
        register_lazy(family.name, family.factory)


_register_families()
