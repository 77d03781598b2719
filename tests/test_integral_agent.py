"""An agent trained with ``error_integral=True`` is scored with it: pam-train records the
option in the model card, :mod:`pam_gym.baselines.files` reads it back and the policy
controller rebuilds the tenth field from the nine it is given."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")

import pam_gym  # noqa: E402, F401
from pam_gym.baselines.files import find_policy_files  # noqa: E402
from pam_gym.baselines.policy import PolicyController  # noqa: E402
from pam_gym.baselines.train import train  # noqa: E402

CONFIG = Path(__file__).resolve().parents[1] / "baselines" / "hyperparams" / "ppo_integral.yml"


@pytest.fixture(scope="module")
def integral_run(tmp_path_factory):
    folder = tmp_path_factory.mktemp("integral")
    doc = yaml.safe_load(CONFIG.read_text())
    doc["PAM-Track-v0"].update({"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1})
    doc["PAM-Track-v0"]["env_kwargs"]["random_duration_s"] = 1.0
    cfg = folder / "tiny.yml"
    cfg.write_text(yaml.safe_dump(doc))
    out = folder / "run"
    train("ppo", out, timesteps=256, seed=0, config=cfg, eval_freq=128, eval_episodes=1,
          checkpoint_freq=128)
    return out


def test_the_shipped_seed_config_trains_with_the_integral_and_long_rests():
    kw = yaml.safe_load(CONFIG.read_text())["PAM-Track-v0"]["env_kwargs"]
    assert kw["error_integral"] is True and kw["random_max_rest_s"] == 10.0
    assert kw["random_duration_s"] > kw["random_max_rest_s"]  # a whole rest fits


def test_the_model_card_records_the_option_and_the_files_read_it_back(integral_run):
    card = json.loads((integral_run / "model_card.json").read_text())
    assert card["env_kwargs"]["error_integral"] is True
    assert card["env_kwargs"]["random_max_rest_s"] == 10.0
    assert find_policy_files(integral_run).error_integral is True
    ctrl = PolicyController("ppo", integral_run)
    assert ctrl.error_integral and ctrl.model.observation_space.shape == (10,)


def test_decimation_rebuilds_the_100hz_observation_with_its_error_integral(integral_run):
    ctrl = PolicyController("ppo", integral_run)
    kw = {"reference": "poly7_rest", "fidelity": "ideal"}
    fast = gym.make("PAM-Track-v0", control_hz=1000.0, **kw)  # the harness: nine fields
    slow = gym.make("PAM-Track-v0", control_hz=100.0, error_integral=True, **kw)
    o_fast, _ = fast.reset(seed=0)
    o_slow, _ = slow.reset(seed=0)
    ctrl.reset(dt_s=1e-3, observation_space=fast.observation_space,
               action_space=fast.action_space)
    moved = 0.0
    for _ in range(300):  # 3 s
        a = ctrl.act(o_fast)
        assert ctrl.policy_obs.shape == (1, 10)
        np.testing.assert_allclose(ctrl.policy_obs[0], o_slow, rtol=0, atol=1e-5)
        moved = max(moved, abs(float(o_slow[9])))
        held = a.copy()
        for _ in range(9):
            o_fast, *_ = fast.step(a)
            a = ctrl.act(o_fast)
            np.testing.assert_array_equal(a, held)  # held for 10 ms
        o_fast, *_ = fast.step(a)
        o_slow, *_ = slow.step(held)
    assert moved > 0.01  # the field was not idle at zero


def test_a_card_that_contradicts_the_models_observation_is_refused(integral_run, tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    for f in ("best_model.zip", "best_vecnormalize.pkl", "model.zip", "vecnormalize.pkl"):
        (run / f).write_bytes((integral_run / f).read_bytes())
    card = json.loads((integral_run / "model_card.json").read_text())
    card["env_kwargs"]["error_integral"] = False
    (run / "model_card.json").write_text(json.dumps(card))
    with pytest.raises(ValueError, match="files say it was trained without error_integral"):
        PolicyController("ppo", run)
