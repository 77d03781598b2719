"""RL baselines for PAM-Track-v0: PPO, SAC and TD3 agents trained with stable-baselines3.

- :mod:`pam_gym.baselines.train`: the ``pam-train`` CLI (hyperparameters in rl-zoo3 format,
  :mod:`pam_gym.baselines.config`, files in ``baselines/hyperparams/``);
- :mod:`pam_gym.baselines.policy`: a trained policy as a controller (``controllers.make("sac")``
  loads the shipped one from ``baselines/policies/sac/``; ``model_path=`` loads yours);
- :mod:`pam_gym.baselines.files`: where a model's zip, statistics and rate are, for
  pam-train runs and checkpoints, rl-zoo3 run folders and bare SB3 zips;
- :mod:`pam_gym.baselines.curves`: the learning-curve plot from the runs' ``evaluations.csv``;
- :mod:`pam_gym.baselines.vec_env`: the native vector env as an SB3 ``VecEnv`` (what
  ``pam-train`` trains on; a ``vec_env_wrapper`` for rl-zoo3);
- :mod:`pam_gym.baselines.throughput`: PPO's env steps/s on it against ``DummyVecEnv``.

Importing this package does not import torch; :mod:`pam_gym.baselines.policy` and
:mod:`pam_gym.baselines.train` do when used, after checking for the ``rl`` extra
(``pip install "pam-gym[rl]"``, :mod:`pam_gym.extras`).
"""

from pathlib import Path

__all__ = ["POLICIES_DIR"]

#: Where the shipped, pre-trained policies live (one folder per algorithm).
POLICIES_DIR = Path(__file__).resolve().parent / "policies"
