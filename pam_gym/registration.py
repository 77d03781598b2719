"""Registration of pam-gym's environments with Gymnasium.

:func:`register_envs` is called by ``pam_gym/__init__.py``; calling it again is harmless.
After it, ``gym.make("PAM-Track-v0")``, ``gym.make("pam_gym:PAM-Track-v0")`` and
``gym.make_vec("PAM-Track-v0", num_envs=n)`` (the native vector env) work.
"""

from __future__ import annotations

import gymnasium as gym

__all__ = ["ENV_ID", "register_envs"]

#: The id of the tracking task.
ENV_ID = "PAM-Track-v0"


def register_envs() -> None:
    """Register ``PAM-Track-v0`` (idempotent).

    No ``max_episode_steps``: the env truncates itself at the end of its reference.
    """
    if ENV_ID in gym.registry:
        return
    gym.register(
        id=ENV_ID,
        entry_point="pam_gym.env:PAMTrackEnv",
        vector_entry_point="pam_gym.vector_env:PAMTrackVectorEnv",
    )
