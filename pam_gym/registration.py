"""Registration of pam-gym's environments with Gymnasium.

:func:`register_envs` is called by ``pam_gym/__init__.py``; calling it again is harmless.
After it, ``gym.make("PAM-Track-v0")``, ``gym.make("pam_gym:PAM-Track-v0")`` and
``gym.make_vec("PAM-Track-v0", num_envs=n)`` (the native vector env) work, and the same
for the antagonistic joint, ``PAM-Joint-v0`` (:data:`JOINT_ENV_ID`).
"""

from __future__ import annotations

import gymnasium as gym

__all__ = ["ENV_ID", "JOINT_ENV_ID", "register_envs"]

#: The id of the tracking task.
ENV_ID = "PAM-Track-v0"
#: The id of the antagonistic joint's tracking task (docs/joint.md).
JOINT_ENV_ID = "PAM-Joint-v0"


def register_envs() -> None:
    """Register ``PAM-Track-v0`` and ``PAM-Joint-v0`` (idempotent).

    No ``max_episode_steps``: each env truncates itself at the end of its reference.
    """
    if ENV_ID not in gym.registry:
        gym.register(
            id=ENV_ID,
            entry_point="pam_gym.env:PAMTrackEnv",
            vector_entry_point="pam_gym.vector_env:PAMTrackVectorEnv",
        )
    if JOINT_ENV_ID not in gym.registry:
        gym.register(
            id=JOINT_ENV_ID,
            entry_point="pam_gym.joint_env:PAMJointEnv",
            vector_entry_point="pam_gym.joint_vector_env:PAMJointVectorEnv",
        )
