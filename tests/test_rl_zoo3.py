"""The rl-zoo3 round trip: an agent trained by rl-zoo3 itself, with the repository's
hyperparameter file, is scored by pam-eval from its run folder; without its
VecNormalize statistics it is refused.

The run is tiny (2048 env steps at 100 Hz, a 1 s random reference, seconds of wall time)
but goes through rl-zoo3's own ExperimentManager, so the folder layout, the
OrderedDict YAML files and the statistics are exactly what a user's run leaves.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from pam_gym import controllers
from pam_gym.baselines.config import NATIVE_WRAPPER, default_config_path
from pam_gym.eval.cli import main as pam_eval

BIN = Path(sys.executable).parent


def _pam_eval_command() -> list[str]:
    script = BIN / "pam-eval"
    return [str(script)] if script.is_file() else [sys.executable, "-m", "pam_gym.eval"]


def _zoo_train(root: Path, *params: str) -> Path:
    """A tiny rl-zoo3 PPO run in ``root/logs`` (extra ``-params`` appended); its folder."""
    cmd = [sys.executable, "-m", "rl_zoo3.train", "--algo", "ppo", "--env", "PAM-Track-v0",
           "--gym-packages", "pam_gym", "--conf-file", str(default_config_path("ppo")),
           "-n", "2048", "-f", str(root / "logs"), "--seed", "0", "--num-threads", "1",
           "--verbose", "0", "--eval-freq", "1024", "--eval-episodes", "1",
           "--n-eval-envs", "1",
           "--env-kwargs", "control_hz:100.0", "random_duration_s:1.0", "reference:'random'",
           "-params", "n_envs:2", "n_steps:256", "batch_size:256", "n_epochs:1", *params]
    proc = subprocess.run(cmd, cwd=root, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-1500:] + proc.stderr[-1500:]
    (run,) = (root / "logs" / "ppo").glob("PAM-Track-v0_*")
    return run


@pytest.fixture(scope="module")
def zoo_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _zoo_train(tmp_path_factory.mktemp("zoo"))


@pytest.fixture(scope="module")
def zoo_native_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The same run on the native vector env, asked for as docs/rl.md says."""
    return _zoo_train(tmp_path_factory.mktemp("zoo_native"),
                      f"vec_env_wrapper:'{NATIVE_WRAPPER}'")


def test_rl_zoo3_leaves_the_layout_pam_eval_reads(zoo_run):
    for name in ("PAM-Track-v0.zip", "best_model.zip", "PAM-Track-v0/vecnormalize.pkl",
                 "PAM-Track-v0/config.yml", "PAM-Track-v0/args.yml"):
        assert (zoo_run / name).is_file(), name


def test_pam_eval_scores_an_rl_zoo3_run_folder(zoo_run, tmp_path):
    proc = subprocess.run([*_pam_eval_command(), "--controller", "ppo", "--model",
                           str(zoo_run), "--experiments", "step"], cwd=tmp_path,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "ppo" in proc.stdout and "real-time factor" in proc.stdout


def test_the_controller_acts_as_the_rl_zoo3_model_on_its_normalised_observations(zoo_run):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    ctrl = controllers.make("ppo", model_path=zoo_run)  # rate from the run's config
    assert ctrl.policy_hz == 100.0
    model = PPO.load(zoo_run / "PAM-Track-v0.zip", device="cpu")
    env = gym.make("PAM-Track-v0", control_hz=100.0)
    norm = VecNormalize.load(str(zoo_run / "PAM-Track-v0" / "vecnormalize.pkl"),
                             DummyVecEnv([lambda: gym.make("PAM-Track-v0")]))
    obs, _ = env.reset(seed=1)
    ctrl.reset(dt_s=0.01, observation_space=env.observation_space,
               action_space=env.action_space)
    moved = False
    for _ in range(40):
        a = ctrl.act(obs)
        expected, _ = model.predict(norm.normalize_obs(obs), deterministic=True)
        # float32 rounding of the compiled actor (tests/test_baselines.py, PREDICT_ATOL)
        np.testing.assert_allclose(a, np.asarray(expected, np.float32).reshape(1), rtol=0,
                                   atol=1e-4)
        raw, _ = model.predict(obs, deterministic=True)
        moved |= np.abs(a - np.asarray(raw, np.float32).reshape(1)).max() > 1e-3
        obs, *_ = env.step(a)
    assert moved  # normalisation changes the actions: the statistics really are applied


def test_an_rl_zoo3_run_without_its_vecnormalize_is_refused_naming_the_file(
        zoo_run, tmp_path, capsys):
    run = tmp_path / "PAM-Track-v0_1"
    shutil.copytree(zoo_run, run)
    (run / "PAM-Track-v0" / "vecnormalize.pkl").unlink()
    out = tmp_path / "results"
    with pytest.raises(SystemExit) as stop:
        pam_eval(["--controller", "ppo", "--model", str(run), "--experiments", "step",
                  "--out", str(out)])
    assert stop.value.code == 2
    captured = capsys.readouterr()
    err = captured.err
    assert err.count("\n") == 1 and err.startswith("pam-eval: error: --model")
    assert str(run / "PAM-Track-v0" / "vecnormalize.pkl") in err
    assert captured.out == "" and not out.exists()  # nothing ran, nothing written


def test_rl_zoo3_with_the_native_wrapper_trains_on_the_native_env_to_the_same_weights(
        zoo_run, zoo_native_run):
    import torch
    from stable_baselines3 import PPO

    # rl-zoo3's Monitor files stay empty; the VecMonitor over the native env logged the
    # episodes (2048 steps of 100-step episodes in 2 envs: 20, the rest unfinished).
    episodes = (zoo_native_run / "native.monitor.csv").read_text().splitlines()[2:]
    assert len(episodes) == 20
    per_env = sorted(zoo_native_run.glob("[0-9].monitor.csv"))
    assert len(per_env) == 2 and all(len(p.read_text().splitlines()) == 2 for p in per_env)
    assert not (zoo_run / "native.monitor.csv").exists()
    weights = [torch.cat([p.detach().flatten() for p in
                          PPO.load(run / "PAM-Track-v0.zip", device="cpu").policy.parameters()])
               for run in (zoo_run, zoo_native_run)]
    assert torch.equal(weights[0], weights[1])


def test_a_native_rl_zoo3_run_loads_as_a_controller_with_its_statistics(zoo_native_run):
    ctrl = controllers.make("ppo", model_path=zoo_native_run)
    assert ctrl.policy_hz == 100.0
    assert ctrl.files.vecnormalize == zoo_native_run / "PAM-Track-v0" / "vecnormalize.pkl"
