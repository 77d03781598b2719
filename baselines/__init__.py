"""RL baselines for PAM-Track-v0: PPO, SAC and TD3 agents trained with stable-baselines3.

- :mod:`pam_gym.baselines.train`: the ``pam-train`` CLI (hyperparameters in rl-zoo3 format,
  :mod:`pam_gym.baselines.config`, files in ``baselines/hyperparams/``);
- :mod:`pam_gym.baselines.policy`: a trained policy as a controller (``controllers.make("sac")``
  loads the shipped one from ``baselines/policies/sac/``; ``model_path=`` loads yours);
- :mod:`pam_gym.baselines.curves`: the learning-curve plot from the runs' ``evaluations.csv``.

Importing this package does not import torch; :mod:`pam_gym.baselines.policy` and
:mod:`pam_gym.baselines.train` do when used.
"""

from pathlib import Path

__all__ = ["POLICIES_DIR"]

#: Where the shipped, pre-trained policies live (one folder per algorithm).
POLICIES_DIR = Path(__file__).resolve().parent / "policies"
