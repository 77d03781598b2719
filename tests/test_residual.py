"""Residual RL on PISMC (``pismc+ppo``): the controller applies bit for bit what its
training env applied, the correction is bounded, a zero policy is PISMC itself, the
native training env is SB3's DummyVecEnv of the wrapper bit for bit, and the card
records what rebuilds the controller."""

from __future__ import annotations

import json
import math

import gymnasium as gym
import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")

import pam_gym  # noqa: E402, F401
from pam_gym import controllers  # noqa: E402
from pam_gym.baselines.config import ConfigError, parse_config  # noqa: E402
from pam_gym.baselines.families import get_family  # noqa: E402
from pam_gym.baselines.residual import (  # noqa: E402
    DEFAULT_BOUND_V,
    PISMCResidual,
    ResidualCore,
    ResidualSpec,
    check_bound,
)
from pam_gym.observation import residual_observation_size  # noqa: E402

CONFIG = get_family("pismc+ppo")


def _config_path():
    from pam_gym.baselines.config import HYPERPARAMS_DIR

    return HYPERPARAMS_DIR / CONFIG.config


def _env(**kw) -> gym.Env:
    kwargs = {"reference": "random", "fidelity": "lab", "control_hz": 1000.0,
              "random_duration_s": 1.0, **kw}
    return gym.make("PAM-Track-v0", disable_env_checker=True, **kwargs)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    from pam_gym.baselines.train import train

    folder = tmp_path_factory.mktemp("residual")
    doc = yaml.safe_load(_config_path().read_text())
    doc["PAM-Track-v0"].update({"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1})
    doc["PAM-Track-v0"]["env_kwargs"]["random_duration_s"] = 1.0  # 100 policy steps
    cfg = folder / "tiny.yml"
    cfg.write_text(yaml.safe_dump(doc))
    out = folder / "run"
    train("ppo", out, timesteps=256, seed=0, config=cfg, eval_freq=128, eval_episodes=1,
          checkpoint_freq=128)
    return out


def test_the_shipped_config_is_the_residual_at_the_default_bound():
    cfg = parse_config("ppo", yaml.safe_load(_config_path().read_text())["PAM-Track-v0"])
    assert cfg.residual.bound_v == DEFAULT_BOUND_V == 0.5
    assert cfg.family == "pismc+ppo" and cfg.policy_hz == 100.0
    assert cfg.env_kwargs["control_hz"] == 1000.0


def test_the_card_records_the_family_the_bound_and_the_base(tiny_run):
    card = json.loads((tiny_run / "model_card.json").read_text())
    assert card["family"] == "pismc+ppo" and card["algorithm"] == "PPO"
    res = card["residual"]
    assert res["bound_v"] == 0.5 and res["base"] == "pismc" and res["policy_hz"] == 100.0
    assert res["base_gains"] == ResidualSpec().base_gains  # the registry's defaults
    assert res["base_gains"]["kp"] == 1.3 and res["base_gains"]["lam"] == 10.0
    assert card["policy_hz"] == 100.0 and "held_out_base" in card
    ctrl = controllers.make("pismc+ppo", model_path=str(tiny_run))
    assert ctrl.spec == ResidualSpec.from_dict(res) and ctrl.policy_hz == 100.0
    assert ctrl.model.observation_space.shape == (residual_observation_size(False),)


def _policy_run(env: PISMCResidual, policy, seed: int) -> np.ndarray:
    """One episode of the training env driven by ``policy``: the actions it applied."""
    obs, _ = env.reset(seed=seed)
    applied = []
    while True:
        obs, _, term, trunc, _ = env.step(policy(obs[None])[0])
        applied.append(env.applied[:, 0])
        if term or trunc:
            return np.concatenate(applied)


def _controller_run(ctrl, seed: int) -> np.ndarray:
    env = _env()
    obs, _ = env.reset(seed=seed)
    ctrl.reset(dt_s=env.unwrapped.dt, observation_space=env.observation_space,
               action_space=env.action_space, u_max_v=float(env.unwrapped.params.u_max))
    applied = []
    while True:
        a = ctrl.act(obs)
        applied.append(a[0])
        obs, _, term, trunc, _ = env.step(a)
        if term or trunc:
            return np.array(applied, np.float32)


@pytest.mark.parametrize("seed", [3, 11])
def test_the_controller_applies_bit_for_bit_what_the_training_env_applied(tiny_run, seed):
    ctrl = controllers.make("pismc+ppo", model_path=str(tiny_run))
    # the training env's policy: the controller's own (normalised, compiled) policy
    trained = _policy_run(PISMCResidual(_env(), bound_v=0.5), ctrl._policy_actions, seed)
    applied = _controller_run(ctrl, seed)
    assert applied.shape == trained.shape == (1000,)
    assert np.array_equal(applied, trained)
    assert not np.array_equal(applied, _controller_run(controllers.make("pismc"), seed))


def test_a_zero_policy_gives_exactly_pismc():
    applied = _policy_run(PISMCResidual(_env()), lambda o: np.zeros((1, 1), np.float32), 5)
    assert np.array_equal(applied, _controller_run(controllers.make("pismc"), 5))


@pytest.mark.parametrize("bound", [0.5, 2.5])
def test_the_correction_is_bounded_by_bound_v(bound):
    env = PISMCResidual(_env(), bound_v=bound)
    env.reset(seed=2)
    rng = np.random.default_rng(0)
    gap = []
    for _ in range(100):
        a = rng.uniform(-3.0, 3.0, 1).astype(np.float32)  # beyond [-1, 1]: clipped
        env.step(a)
        diff = env.applied[:, 0].astype(np.float64) - env.pismc[:, 0]
        inside = np.abs(env.pismc[:, 0] + bound / 2.5 * np.clip(a[0], -1, 1)) < 1.0
        assert np.all(np.abs(diff) <= bound / 2.5 + 1e-6)
        assert np.allclose(diff[inside], bound / 2.5 * np.clip(a[0], -1, 1), atol=1e-6)
        assert np.all(np.abs(env.applied) <= 1.0)
        gap.append(np.abs(diff).max())
    assert max(gap) == pytest.approx(bound / 2.5, abs=1e-6)  # the bound is reached


@pytest.mark.parametrize(("bound", "error", "match"), [
    (0.0, ValueError, r"must lie in \(0, 2.5\] V"), (-0.5, ValueError, r"\(0, 2.5\] V"),
    (3.0, ValueError, r"bound_v = 3.0 V"), (math.nan, ValueError, r"\(0, 2.5\] V"),
    (math.inf, ValueError, r"\(0, 2.5\] V"), (True, TypeError, "must be a number of volts"),
    ("0.5", TypeError, "must be a number of volts"), (None, TypeError, "number of volts")])
def test_bad_bounds_are_refused_with_the_range(bound, error, match):
    with pytest.raises(error, match=match):
        check_bound(bound)
    with pytest.raises(error, match=match):
        PISMCResidual(_env(), bound_v=bound)


def test_a_config_with_a_bad_bound_is_refused_naming_the_file():
    section = yaml.safe_load(_config_path().read_text())["PAM-Track-v0"]
    section["env_wrapper"][0]["pam_gym.baselines.residual.PISMCResidual"]["bound_v"] = 0
    with pytest.raises(ConfigError, match=r"bad.yml: env_wrapper .*\(0, 2.5\] V"):
        parse_config("ppo", section, "bad.yml")


@pytest.mark.parametrize(("change", "match"), [
    ({"env_kwargs": {"error_integral": True, "control_hz": 1000.0}}, "nine-field"),
    ({"env_kwargs": {"control_hz": 250.0}}, "not an integer multiple"),
    ({"env_wrapper": ["some.Other"]}, "takes only 'pam_gym.baselines.residual"),
    ({"vec_env_wrapper": "pam_gym.baselines.vec_env.native_vec_env"}, "would drop"),
])
def test_a_residual_config_that_cannot_work_is_refused(change, match):
    section = yaml.safe_load(_config_path().read_text())["PAM-Track-v0"]
    section.update(change)
    with pytest.raises(ConfigError, match=match):
        parse_config("ppo", section, "bad.yml")


def test_a_bound_contradicting_the_card_is_refused(tiny_run):
    with pytest.raises(ValueError, match="bound_v = 1 V contradicts .* trained with 0.5 V"):
        controllers.make("pismc+ppo", model_path=str(tiny_run), bound_v=1.0)


def test_a_plain_policy_cannot_be_loaded_as_the_residual(tmp_path):
    from pam_gym.baselines import POLICIES_DIR

    with pytest.raises(ValueError, match="trained on observations of shape"):
        controllers.make("pismc+ppo", model_path=str(POLICIES_DIR / "ppo"))


# 1.005 s: episodes end inside a policy step, env 0's (the 6 s step) goes on alone
@pytest.mark.parametrize("duration_s", [1.0, 1.005])
def test_the_native_residual_env_is_dummyvecenv_of_the_wrapper_bit_for_bit(duration_s):
    from stable_baselines3.common.vec_env import DummyVecEnv

    from pam_gym.baselines.vec_env import ResidualVecEnv

    kw = {"reference": "random", "fidelity": "lab", "control_hz": 1000.0,
          "random_duration_s": duration_s}
    n = 3
    native = ResidualVecEnv(n, **kw)
    dummy = DummyVecEnv([lambda: PISMCResidual(gym.make("PAM-Track-v0",
                                                        disable_env_checker=True, **kw))
                         for _ in range(n)])
    native.seed(4)
    dummy.seed(4)
    options = [{"reference": "step"}, {}, {}] if duration_s != 1.0 else [{}, {}, {}]
    native.set_options(options)
    dummy.set_options(options)
    assert np.array_equal(native.reset(), dummy.reset())
    rng = np.random.default_rng(1)
    ends = 0
    for _ in range(230):  # two autoresets of every env
        a = rng.uniform(-1.0, 1.0, (n, 1)).astype(np.float32)
        o1, r1, d1, i1 = native.step(a)
        o2, r2, d2, i2 = dummy.step(a)
        assert np.array_equal(o1, o2) and np.array_equal(r1, r2) and np.array_equal(d1, d2)
        for e1, e2 in zip(i1, i2, strict=True):
            assert set(e1) == set(e2)
            for key, value in e1.items():
                if key == "terminal_observation":
                    assert np.array_equal(value, e2[key])
                else:
                    assert value == e2[key], key
        ends += int(d1.sum())
    assert ends == (2 * n if duration_s == 1.0 else 4)


def test_a_core_reset_for_some_rigs_is_a_fresh_reset_of_those():
    env = _env()
    spec = ResidualSpec()
    cores = [ResidualCore(spec) for _ in range(2)]
    for c, n in zip(cores, (2, 1), strict=True):
        c.reset(n, dt_s=1e-3, observation_space=env.observation_space,
                action_space=env.action_space)
    obs, _ = env.reset(seed=0)
    two = np.repeat(obs[None], 2, axis=0)
    cores[0].observe(two, cores[0].base_actions(two))
    cores[0].reset_rows(np.array([1]))
    b0 = cores[0].base_actions(two)
    b1 = cores[1].base_actions(obs[None])
    assert np.array_equal(b0[1], b1[0])
    assert np.array_equal(cores[0].observe(two, b0)[1], cores[1].observe(obs[None], b1)[0])


def test_rl_zoo3_builds_the_residual_from_the_config():
    pytest.importorskip("rl_zoo3")
    from rl_zoo3.utils import get_wrapper_class

    section = yaml.safe_load(_config_path().read_text())["PAM-Track-v0"]
    wrap = get_wrapper_class(section)
    env = wrap(gym.make("PAM-Track-v0", **section["env_kwargs"]))
    assert isinstance(env, PISMCResidual) and env.core.decimation == 10
    assert env.observation_space.shape == (residual_observation_size(False),)


def test_a_shipped_residual_seed_scores_under_its_family(tiny_run, tmp_path, monkeypatch):
    import pandas as pd

    import pam_gym.baselines as baselines
    from pam_gym.baselines.ship import copy_run
    from pam_gym.eval import cli

    root = tmp_path / "policies"
    with pytest.raises(ValueError, match="the run is a residual run on 'pismc'"):
        copy_run(tiny_run, "best", root, seed_folder=True, family="ppo")
    dest = copy_run(tiny_run, "best", root, seed_folder=True)  # the card's family
    assert dest == root / "pismc+ppo" / "seed_0"
    monkeypatch.setattr(baselines, "POLICIES_DIR", root)
    assert isinstance(controllers.make("pismc+ppo").spec, ResidualSpec)
    out = tmp_path / "out"
    assert cli.main(["--controller", "pismc+ppo", "--experiments", "step", "--out",
                     str(out), "--no-plots"]) == 0
    assert set(pd.read_csv(out / "results.csv")["controller"]) == {"pismc+ppo@0"}
