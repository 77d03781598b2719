"""RL baselines for PAM-Track-v0: PPO, SAC and TD3 agents trained with stable-baselines3.

- :mod:`baselines.train`: the ``pam-train`` CLI (hyperparameters in rl-zoo3 format,
  :mod:`baselines.config`, files in ``baselines/hyperparams/``);
- :mod:`baselines.policy`: a trained policy as a controller (``controllers.make("sac")``
  loads the shipped one from ``baselines/policies/sac/``; ``model_path=`` loads yours);
- :mod:`baselines.curves`: the learning-curve plot from the runs' ``evaluations.csv``.

Importing this package does not import torch; :mod:`baselines.policy` and
:mod:`baselines.train` do when used.
"""

from pathlib import Path

__all__ = ["POLICIES_DIR"]

#: Where the shipped, pre-trained policies live (one folder per algorithm).
POLICIES_DIR = Path(__file__).resolve().parent / "policies"
