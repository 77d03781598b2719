"""Finding a trained model's pieces (pam_gym.baselines.files): pam-train runs and
checkpoints, rl-zoo3 run folders, bare zips; what is refused rather than guessed.

The layouts are built from the shipped models (no training here); the rl-zoo3 YAML files
are written by ``yaml.dump`` of OrderedDicts, as rl-zoo3 writes them.
tests/test_rl_zoo3.py checks the same against a real rl-zoo3 run.
"""

from __future__ import annotations

import shutil
from collections import OrderedDict
from pathlib import Path

import pytest
import yaml

from pam_gym import controllers
from pam_gym.baselines import POLICIES_DIR
from pam_gym.baselines.files import (
    find_policy_files,
    interrupted_checkpoint,
    latest_checkpoint,
    stats_path_for,
    zip_algorithm,
)

STATS = POLICIES_DIR / "ppo" / "vecnormalize.pkl"


def _zoo_run(root: Path, algo: str = "ppo", normalize: object = True,
             env_kwargs: dict | None = None, cli_env_kwargs: dict | None = None,
             stats: bool = True) -> Path:
    """An rl-zoo3 run folder logs/<algo>/PAM-Track-v0_1 as rl-zoo3's ExperimentManager
    saves it (final model, <ENV>/ with config.yml, args.yml, vecnormalize.pkl)."""
    run = root / "logs" / algo / "PAM-Track-v0_1"
    params = run / "PAM-Track-v0"
    params.mkdir(parents=True)
    shutil.copy(POLICIES_DIR / algo / "model.zip", run / "PAM-Track-v0.zip")
    if stats:
        shutil.copy(STATS, params / "vecnormalize.pkl")
    env_kwargs = {"reference": "random", "control_hz": 100.0} if env_kwargs is None \
        else env_kwargs
    config = {"n_envs": 8, "n_timesteps": 3e6, "policy": "MlpPolicy", "gamma": 0.99,
              "env_kwargs": env_kwargs, "normalize": normalize}
    (params / "config.yml").write_text(yaml.dump(OrderedDict(sorted(config.items()))))
    args = {"algo": algo, "env": "PAM-Track-v0", "env_kwargs": cli_env_kwargs,
            "gym_packages": ["pam_gym"], "seed": 1}
    (params / "args.yml").write_text(yaml.dump(OrderedDict(sorted(args.items()))))
    return run


# --- pam-train naming -------------------------------------------------------------------
@pytest.mark.parametrize(("zip_name", "stats_name"), [
    ("model.zip", "vecnormalize.pkl"),
    ("best_model.zip", "best_vecnormalize.pkl"),
    ("model_98304_steps.zip", "model_vecnormalize_98304_steps.pkl"),
    ("model_interrupted_1234_steps.zip", "model_interrupted_vecnormalize_1234_steps.pkl"),
])
def test_every_pam_train_zip_names_its_statistics_file(zip_name, stats_name, tmp_path):
    assert stats_path_for(tmp_path / zip_name) == tmp_path / stats_name


def test_the_interrupted_checkpoint_name_maps_to_the_statistics_the_loader_reads(tmp_path):
    ckpt = interrupted_checkpoint(tmp_path, 172032)
    assert ckpt == tmp_path / "checkpoints" / "model_interrupted_172032_steps.zip"
    assert stats_path_for(ckpt).name == "model_interrupted_vecnormalize_172032_steps.pkl"


def test_the_latest_checkpoint_hint_sorts_step_counts_as_numbers(tmp_path):
    ckpts = tmp_path / "checkpoints"
    ckpts.mkdir()
    for n in (98304, 172032, 9000):  # as strings, "98304" sorts after "172032"
        (ckpts / f"model_{n}_steps.zip").write_bytes(b"")
    assert latest_checkpoint(tmp_path) == ckpts / "model_172032_steps.zip"
    with pytest.raises(FileNotFoundError, match="model_172032_steps.zip"):
        find_policy_files(tmp_path)


def test_a_running_pam_train_checkpoint_reads_rate_and_statistics_from_the_run_config(
        tmp_path):
    from pam_gym.baselines.config import default_config_path

    run = tmp_path / "run"
    (run / "checkpoints").mkdir(parents=True)
    shutil.copy(default_config_path("ppo"), run / "config.yml")  # pam-train's copy
    ckpt = run / "checkpoints" / "model_4096_steps.zip"
    shutil.copy(POLICIES_DIR / "ppo" / "model.zip", ckpt)
    with pytest.raises(FileNotFoundError, match="model_vecnormalize_4096_steps.pkl"):
        find_policy_files(ckpt)
    shutil.copy(STATS, run / "checkpoints" / "model_vecnormalize_4096_steps.pkl")
    files = find_policy_files(ckpt)
    assert files.policy_hz == 100.0 and files.layout == "pam-train"
    assert files.vecnormalize == run / "checkpoints" / "model_vecnormalize_4096_steps.pkl"


# --- rl-zoo3 ----------------------------------------------------------------------------
def test_an_rl_zoo3_run_folder_gives_its_zip_statistics_rate_and_algorithm(tmp_path):
    run = _zoo_run(tmp_path)
    files = find_policy_files(run)
    assert files.model == run / "PAM-Track-v0.zip"
    assert files.vecnormalize == run / "PAM-Track-v0" / "vecnormalize.pkl"
    assert (files.policy_hz, files.algo, files.layout) == (100.0, "ppo", "rl-zoo3")


def test_rl_zoo3_command_line_env_kwargs_win_over_the_config(tmp_path):
    run = _zoo_run(tmp_path, cli_env_kwargs={"control_hz": 50.0})
    assert find_policy_files(run).policy_hz == 50.0


def test_an_rl_zoo3_run_without_control_hz_was_trained_at_the_env_default(tmp_path):
    import gymnasium as gym

    run = _zoo_run(tmp_path, env_kwargs={"reference": "random"})
    env = gym.make("PAM-Track-v0")
    assert find_policy_files(run).policy_hz == env.unwrapped.control_hz == 1000.0


@pytest.mark.parametrize("name", ["PAM-Track-v0.zip", "best_model.zip",
                                  "rl_model_2048_steps.zip"])
def test_each_zip_of_an_rl_zoo3_run_uses_the_run_statistics_as_rl_zoo3_does(name, tmp_path):
    run = _zoo_run(tmp_path)
    if not (run / name).exists():
        shutil.copy(run / "PAM-Track-v0.zip", run / name)
    files = find_policy_files(run / name)
    assert files.model == run / name and files.policy_hz == 100.0
    assert files.vecnormalize == run / "PAM-Track-v0" / "vecnormalize.pkl"


def test_an_rl_zoo3_folder_without_its_final_model_scores_best_model(tmp_path):
    run = _zoo_run(tmp_path)
    (run / "PAM-Track-v0.zip").rename(run / "best_model.zip")
    assert find_policy_files(run).model == run / "best_model.zip"


def test_an_rl_zoo3_algorithm_folder_points_at_its_latest_run(tmp_path):
    run = _zoo_run(tmp_path)
    later = run.with_name("PAM-Track-v0_10")
    shutil.copytree(run, later)
    shutil.copytree(run, run.with_name("PAM-Track-v0_9"))
    with pytest.raises(FileNotFoundError, match="PAM-Track-v0_10'"):
        find_policy_files(run.parent)


@pytest.mark.parametrize("normalize", [True, "{'norm_obs': True, 'norm_reward': False}",
                                       {"norm_obs": True, "norm_reward": True}])
def test_an_rl_zoo3_model_trained_with_vecnormalize_is_refused_without_its_statistics(
        normalize, tmp_path):
    run = _zoo_run(tmp_path, normalize=normalize, stats=False)
    expected = run / "PAM-Track-v0" / "vecnormalize.pkl"
    with pytest.raises(FileNotFoundError, match="statistics '" + str(expected) + "' are missing"):
        find_policy_files(run)
    with pytest.raises(FileNotFoundError, match=str(expected)):
        controllers.make("ppo", model_path=run, policy_hz=100.0)


@pytest.mark.parametrize("normalize", [False, "{'norm_obs': False, 'norm_reward': True}"])
def test_an_rl_zoo3_model_trained_on_raw_observations_loads_without_statistics(
        normalize, tmp_path):
    run = _zoo_run(tmp_path, algo="sac", normalize=normalize, stats=False)
    assert find_policy_files(run).vecnormalize is None


def test_controllers_make_finds_rl_zoo3_statistics_in_the_env_subfolder(tmp_path):
    run = _zoo_run(tmp_path)
    ctrl = controllers.make("ppo", model_path=run, policy_hz=100)
    assert ctrl.files.vecnormalize == run / "PAM-Track-v0" / "vecnormalize.pkl"
    assert ctrl.obs_rms is not None and ctrl.policy_hz == 100.0


# --- bare zips and contradictions ---------------------------------------------------------
def test_a_bare_zip_needs_its_rate_and_its_normalisation_said(tmp_path):
    bare = tmp_path / "agent.zip"
    shutil.copy(POLICIES_DIR / "ppo" / "model.zip", bare)
    with pytest.raises(ValueError, match="cannot tell at which rate .*--policy-hz"):
        find_policy_files(bare)
    with pytest.raises(ValueError, match="--vecnormalize PATH.*--no-vecnormalize"):
        find_policy_files(bare, policy_hz=100)
    assert find_policy_files(bare, 100, vecnormalize=STATS).vecnormalize == STATS
    assert find_policy_files(bare, 100, vecnormalize=False).vecnormalize is None
    with pytest.raises(FileNotFoundError, match="nope.pkl"):
        find_policy_files(bare, 100, vecnormalize=tmp_path / "nope.pkl")


def test_a_bare_zip_may_be_named_without_its_suffix(tmp_path):
    shutil.copy(POLICIES_DIR / "sac" / "model.zip", tmp_path / "agent.zip")
    assert find_policy_files(tmp_path / "agent", 100, False).model == tmp_path / "agent.zip"


@pytest.mark.parametrize(("algo", "kwargs", "match"), [
    ("ppo", {"policy_hz": 1000.0}, "contradicts .* trained at 100 Hz"),
    ("ppo", {"vecnormalize": False}, "trained on normalised observations"),
    ("sac", {"vecnormalize": STATS}, "trained on raw observations"),
])
def test_explicit_values_that_contradict_the_files_are_refused(algo, kwargs, match):
    with pytest.raises(ValueError, match=match):
        find_policy_files(POLICIES_DIR / algo, **kwargs)


@pytest.mark.parametrize("algo", ["ppo", "sac", "td3"])
def test_the_algorithm_is_read_from_the_zip_itself(algo):
    assert zip_algorithm(POLICIES_DIR / algo / "model.zip") == algo


def test_a_bare_zip_of_another_algorithm_is_refused_by_name(tmp_path):
    bare = tmp_path / "agent.zip"
    shutil.copy(POLICIES_DIR / "sac" / "model.zip", bare)
    with pytest.raises(ValueError, match="holds a SAC model, not TD3"):
        controllers.make("td3", model_path=bare, policy_hz=100, vecnormalize=False)


def test_a_file_that_is_not_an_sb3_zip_is_refused(tmp_path):
    (tmp_path / "x.zip").write_text("not a zip")
    with pytest.raises(ValueError, match="not a stable-baselines3 model zip"):
        find_policy_files(tmp_path / "x.zip", 100, False)
    (tmp_path / "x.txt").write_text("")
    with pytest.raises(FileNotFoundError, match="not a .zip file"):
        find_policy_files(tmp_path / "x.txt")
