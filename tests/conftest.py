"""Fixtures several test files share: what is expensive to build is built once a session.

Tests must treat what these return as read-only (copy out of them, point pam-eval's
``--out`` elsewhere): every file that asks for one gets the same folder.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml


@pytest.fixture(scope="session")
def tiny_ppo_runs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two tiny pam-train PPO runs, seeds 0 and 1 (256 steps each, 100-step episodes,
    an evaluation and a checkpoint every 128 steps): ``<folder>/seed_0``, ``seed_1``."""
    pytest.importorskip("stable_baselines3")
    from pam_gym.baselines.config import default_config_path
    from pam_gym.baselines.train import train_seeds

    folder = tmp_path_factory.mktemp("tiny_ppo")
    doc = yaml.safe_load(default_config_path("ppo").read_text())
    doc["PAM-Track-v0"].update({"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1})
    doc["PAM-Track-v0"]["env_kwargs"]["random_duration_s"] = 1.0
    cfg = folder / "tiny.yml"
    cfg.write_text(yaml.safe_dump(doc))
    train_seeds("ppo", folder / "runs", [0, 1], timesteps=256, config=cfg, eval_freq=128,
                eval_episodes=1, checkpoint_freq=128)
    return folder / "runs"


@pytest.fixture(scope="session")
def tiny_ppo_policies(tiny_ppo_runs: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The two runs of :func:`tiny_ppo_runs` shipped as the ppo family's seeds:
    ``<root>/ppo/seed_0``, ``<root>/ppo/seed_1`` (pass ``<root>`` as POLICIES_DIR)."""
    from pam_gym.baselines.ship import copy_run

    root = tmp_path_factory.mktemp("tiny_ppo_policies") / "policies"
    for s in (0, 1):
        dest = copy_run(tiny_ppo_runs / f"seed_{s}", "best", root, seed_folder=True)
        assert dest == root / "ppo" / f"seed_{s}"
    return root
