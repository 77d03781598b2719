"""RL baselines: pam-train's code path, saving and loading, the shipped agents as
controllers, decimation from the harness's 1 kHz to the agents' 100 Hz, and the CLI."""

from __future__ import annotations

import inspect
import json
import math
import shlex
import subprocess
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")

import pam_gym  # noqa: E402, F401
from pam_gym import controllers  # noqa: E402
from pam_gym.baselines import POLICIES_DIR  # noqa: E402
from pam_gym.baselines.config import ALGOS, ConfigError, default_config_path, load_config  # noqa: E402
from pam_gym.baselines.files import stats_path_for  # noqa: E402
from pam_gym.baselines.policy import PolicyController  # noqa: E402
from pam_gym.baselines.train import main, train  # noqa: E402

# Tiny budgets: each algorithm learns for a few hundred steps (seconds).
_TINY = {
    "ppo": {"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1},
    "sac": {"learning_starts": 100, "batch_size": 32, "train_freq": 8, "gradient_steps": 8},
    "td3": {"learning_starts": 100, "batch_size": 32},
}


def _tiny_config(algo: str, folder: Path) -> Path:
    doc = yaml.safe_load(default_config_path(algo).read_text())
    doc["PAM-Track-v0"].update(_TINY[algo])
    doc["PAM-Track-v0"]["env_kwargs"]["random_duration_s"] = 1.0  # 100-step episodes
    path = folder / f"{algo}_tiny.yml"
    path.write_text(yaml.safe_dump(doc))
    return path


def _ensure_registered(algo: str) -> None:
    # The lead registers these in controllers/__init__.py; until then, do it here.
    if algo not in controllers.available():
        controllers.register_lazy(algo, f"pam_gym.baselines.policy:make_{algo}")


@pytest.fixture(scope="module", params=ALGOS)
def tiny_run(request, tmp_path_factory):
    algo = request.param
    folder = tmp_path_factory.mktemp(f"run_{algo}")
    out = folder / "run"
    result = train(algo, out, timesteps=300, seed=0, config=_tiny_config(algo, folder),
                   eval_freq=200, eval_episodes=1, checkpoint_freq=200)
    return algo, out, result


# --- configs --------------------------------------------------------------------------
@pytest.mark.parametrize("algo", ALGOS)
def test_hyperparameter_files_are_rl_zoo3_format_and_train_on_random_references(algo):
    doc = yaml.safe_load(default_config_path(algo).read_text())
    assert list(doc) == ["PAM-Track-v0"]
    cfg = load_config(algo)
    assert cfg.env_kwargs["reference"] == "random"
    assert cfg.env_kwargs["fidelity"] == "lab"
    assert cfg.policy_hz == 100.0
    assert cfg.policy_kwargs["net_arch"] in ([64, 64], {"pi": [64, 64], "vf": [64, 64]})


def test_a_config_naming_an_evaluation_experiment_is_refused(tmp_path):
    doc = yaml.safe_load(default_config_path("sac").read_text())
    doc["PAM-Track-v0"]["env_kwargs"]["reference"] = "sine_1hz"
    path = tmp_path / "bad.yml"
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ConfigError, match="random"):
        load_config("sac", path)


# --- training ---------------------------------------------------------------------------
def test_a_few_hundred_steps_of_training_write_model_card_logs_and_checkpoints(tiny_run):
    algo, out, result = tiny_run
    for name in ("model.zip", "best_model.zip", "model_card.json", "evaluations.csv",
                 "progress.csv", "config.yml"):
        assert (out / name).is_file(), name
    assert list((out / "checkpoints").glob("model_*_steps.zip"))
    card = json.loads((out / "model_card.json").read_text())
    assert card["algorithm"] == algo.upper() and card["status"] == "done"
    assert card["timesteps_done"] >= 300 and card["policy_hz"] == 100.0
    assert min(card["held_out_env_seeds"]) >= 10_000 > max(card["training_env_seeds"])
    assert math.isfinite(result["held_out_final"]["mean_return"])
    assert (out / "vecnormalize.pkl").is_file() == (algo == "ppo")


#: How far the compiled actor (pam_gym.baselines.actor) may lie from model.predict, in
#: the action: float32 rounding of the layer sums summed in another order (measured up
#: to 2e-5 on the shipped agents, the error growing with the size of the activations).
PREDICT_ATOL = 1e-4


def test_save_load_round_trip_gives_identical_actions(tiny_run):
    from pam_gym.baselines.actor import compile_actor

    algo, out, result = tiny_run
    ctrl = PolicyController(algo, out)
    in_memory = compile_actor(result.model)  # the trained weights, never saved
    env = gym.make("PAM-Track-v0", control_hz=100.0)
    norm = result.model.get_vec_normalize_env()
    obs, _ = env.reset(seed=3)
    ctrl.reset(dt_s=0.01, observation_space=env.observation_space,
               action_space=env.action_space)
    for _ in range(50):  # at the policy's own rate the controller passes obs through
        a = ctrl.act(obs)
        o = norm.normalize_obs(obs) if norm is not None else obs
        np.testing.assert_array_equal(a, in_memory(o.astype(np.float32)[None])[0])
        expected, _ = result.model.predict(o, deterministic=True)
        np.testing.assert_allclose(a, np.asarray(expected, np.float32).reshape(1),
                                   rtol=0, atol=PREDICT_ATOL)
        obs, *_ = env.step(a)


# --- the policy as a controller -------------------------------------------------------------
@pytest.mark.parametrize("algo", ALGOS)
def test_shipped_policy_loads_by_name_and_scores_finite_figures(algo):
    from pam_gym import eval as harness

    _ensure_registered(algo)
    ctrl = controllers.make(algo)
    assert isinstance(ctrl, controllers.Controller)
    assert ctrl.files.model == POLICIES_DIR / algo / "model.zip"
    frame = harness.evaluate(controllers=[algo], experiments=["step"], seeds=1,
                             progress=False)
    row = frame.iloc[0]
    assert row["status"] == "ok", row["error"]
    assert math.isfinite(row["ss_error_mm"]) and math.isfinite(row["rmse_mm"])


@pytest.mark.parametrize("algo", ALGOS)
def test_shipped_models_are_small(algo):
    assert (POLICIES_DIR / algo / "model.zip").stat().st_size < 400_000


def test_policy_act_takes_the_observation_only():
    params = list(inspect.signature(PolicyController.act).parameters)
    assert params == ["self", "obs"]
    # The same observations give the same actions, whatever env produced them.
    a, b = PolicyController("sac"), PolicyController("sac")
    env = gym.make("PAM-Track-v0", reference="poly7")
    for c in (a, b):
        c.reset(dt_s=1e-3, observation_space=env.observation_space,
                action_space=env.action_space)
    obs, _ = env.reset(seed=0)
    for _ in range(200):
        act_a = a.act(obs)
        np.testing.assert_array_equal(act_a, b.act(obs.copy()))
        obs, *_ = env.step(act_a)


@pytest.mark.parametrize("algo", ALGOS)
def test_decimation_rebuilds_the_100hz_observation_at_ideal_fidelity(algo):
    """A 1 kHz loop through the controller == the policy on a 100 Hz env."""
    ctrl = PolicyController(algo)
    fast = gym.make("PAM-Track-v0", reference="sine_1hz", fidelity="ideal", control_hz=1000.0)
    slow = gym.make("PAM-Track-v0", reference="sine_1hz", fidelity="ideal", control_hz=100.0)
    o_fast, _ = fast.reset(seed=0)
    o_slow, _ = slow.reset(seed=0)
    ctrl.reset(dt_s=1e-3, observation_space=fast.observation_space,
               action_space=fast.action_space)
    assert ctrl.decimation == 10
    for _ in range(150):  # 1.5 s
        a = ctrl.act(o_fast)
        np.testing.assert_allclose(ctrl.policy_obs[0], o_slow, rtol=0, atol=1e-5)
        held = a.copy()
        for _ in range(9):
            o_fast, *_ = fast.step(a)
            a = ctrl.act(o_fast)
            np.testing.assert_array_equal(a, held)  # the action is held for 10 ms
        o_fast, *_ = fast.step(a)
        o_slow, *_ = slow.step(held)


def _alone_then_batch(algo, seeds, steps=300):
    """Each seed's lab rig alone through reset/act at 1 kHz, in closed loop (1 Hz sine and
    step references alternate): (observations (steps, K, 9), actions (steps, K, 1), the
    controller's rebuilt observations at its decisions (decisions, K, 9))."""
    obs_all, act_all, seen_all = [], [], []
    for j, seed in enumerate(seeds):
        ctrl = PolicyController(algo)
        env = gym.make("PAM-Track-v0", reference="step" if j % 2 else "sine_1hz")
        obs, _ = env.reset(seed=seed)
        ctrl.reset(dt_s=1e-3, observation_space=env.observation_space,
                   action_space=env.action_space)
        rows, acts, seen = [], [], []
        for k in range(steps):
            a = ctrl.act(obs)
            rows.append(obs)
            acts.append(a)
            if k % ctrl.decimation == 0:
                seen.append(ctrl.policy_obs[0])
            obs, *_ = env.step(a)
        obs_all.append(rows)
        act_all.append(acts)
        seen_all.append(seen)
    return tuple(np.array(x).transpose(1, 0, 2) for x in (obs_all, act_all, seen_all))


@pytest.mark.parametrize("algo", ALGOS)
def test_a_batch_gives_each_rig_bit_for_bit_the_actions_it_gets_alone(algo):
    from pam_gym.controllers.base import is_batched

    obs, alone, _ = _alone_then_batch(algo, seeds=[0, 1, 2, 3])
    ctrl = PolicyController(algo)
    assert is_batched(ctrl) and ctrl.actor is not None
    env = gym.make("PAM-Track-v0")
    ctrl.reset_batch(obs.shape[1], dt_s=1e-3, observation_space=env.observation_space,
                     action_space=env.action_space)
    batch = np.array([ctrl.act_batch(o) for o in obs])
    assert batch.dtype == np.float32 and batch.shape == alone.shape
    np.testing.assert_array_equal(batch, alone)
    assert ctrl.policy_obs.shape == (4, 9) and ctrl.decisions == 30


@pytest.mark.parametrize("algo", ALGOS)
def test_the_compiled_actor_acts_as_model_predict_to_float32_rounding(algo):
    _, actions, seen = _alone_then_batch(algo, seeds=[5], steps=1000)
    ctrl = PolicyController(algo)
    o = seen[:, 0]
    if ctrl.obs_rms is not None:
        o = np.clip((o - ctrl.obs_rms.mean) / np.sqrt(ctrl.obs_rms.var + ctrl._eps),
                    -ctrl._clip_obs, ctrl._clip_obs).astype(np.float32)
    expected = np.concatenate([ctrl.model.predict(r[None], deterministic=True)[0] for r in o])
    np.testing.assert_allclose(actions[::10, 0], np.clip(expected, -1, 1), rtol=0,
                               atol=PREDICT_ATOL)
    # and the kernel's clip/unscale is SB3's, bit for bit
    from pam_gym.baselines.actor import CompiledActor

    raw = np.linspace(-1.5, 1.5, 301, dtype=np.float32)[:, None]
    space = ctrl.model.policy.action_space
    for post, want in (("unscale", ctrl.model.policy.unscale_action(raw)),
                       ("clip", np.clip(raw, space.low, space.high))):
        identity = CompiledActor([("linear", (np.ones((1, 1)), np.zeros(1)))], 1, post, space)
        np.testing.assert_array_equal(identity(raw), want)


def test_policy_act_batch_refuses_a_batch_of_another_size():
    ctrl = PolicyController("td3")
    env = gym.make("PAM-Track-v0")
    ctrl.reset_batch(2, dt_s=1e-3, observation_space=env.observation_space,
                     action_space=env.action_space)
    with pytest.raises(ValueError, match="3 rows but reset_batch was given n = 2"):
        ctrl.act_batch(np.zeros((3, 9), np.float32))
    with pytest.raises(RuntimeError, match="n = 2 rigs: use act_batch"):
        ctrl.act(np.zeros(9, np.float32))
    with pytest.raises(TypeError, match="dtype int64"):
        ctrl.act_batch(np.zeros((2, 9), np.int64))


def test_a_policy_whose_actor_is_not_compiled_predicts_row_by_row_the_same():
    obs, alone, _ = _alone_then_batch("sac", seeds=[0, 1], steps=60)
    ctrl = PolicyController("sac")
    ctrl.actor = None  # as for an architecture compile_actor does not know
    env = gym.make("PAM-Track-v0")
    ctrl.reset_batch(2, dt_s=1e-3, observation_space=env.observation_space,
                     action_space=env.action_space)
    batch = np.array([ctrl.act_batch(o) for o in obs])
    np.testing.assert_allclose(batch, alone, rtol=0, atol=PREDICT_ATOL)
    single = PolicyController("sac")
    single.actor = None
    single.reset_batch(1, dt_s=1e-3, observation_space=env.observation_space,
                       action_space=env.action_space)
    np.testing.assert_array_equal(np.array([single.act_batch(o[:1]) for o in obs]),
                                  batch[:, :1])


def test_a_loop_rate_that_is_not_a_multiple_of_the_policy_rate_is_refused():
    ctrl = PolicyController("td3")
    env = gym.make("PAM-Track-v0")
    with pytest.raises(ValueError, match="integer multiple"):
        ctrl.reset(dt_s=1.0 / 150.0, observation_space=env.observation_space,
                   action_space=env.action_space)


def test_a_normalised_model_without_its_statistics_is_refused(tmp_path):
    for name in ("model.zip", "model_card.json"):
        (tmp_path / name).write_bytes((POLICIES_DIR / "ppo" / name).read_bytes())
    with pytest.raises(FileNotFoundError, match="vecnormalize.pkl"):
        PolicyController("ppo", tmp_path)


def test_a_model_of_another_algorithm_is_refused():
    with pytest.raises(ValueError, match="PPO model"):
        PolicyController("sac", POLICIES_DIR / "ppo")


# --- the CLI --------------------------------------------------------------------------------
@pytest.mark.parametrize("args", [
    ["--algo", "dqn"],
    ["--algo", "sac", "--timesteps", "0"],
    ["--algo", "sac", "--timesteps", "-5"],
    ["--algo", "sac", "--timesteps", "ten"],
    ["--algo", "sac", "--seed", "-1"],
])
def test_cli_bad_arguments_exit_2_with_one_line(args, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        code = main([*args, "--out", str(tmp_path / "o")])
        raise SystemExit(code)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("pam-train: error:")
    assert not (tmp_path / "o").exists()


def test_cli_refuses_a_non_empty_out_without_force(tmp_path):
    (tmp_path / "keep.txt").write_text("x")
    proc = subprocess.run([sys.executable, "-m", "pam_gym.baselines.train", "--algo", "ppo",
                           "--out", str(tmp_path)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "--force" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert (tmp_path / "keep.txt").is_file()


def test_force_refuses_a_folder_holding_files_pam_train_did_not_write(tmp_path, capsys):
    (tmp_path / "model_card.json").write_text("{}")
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(SystemExit) as stop:
        main(["--algo", "td3", "--out", str(tmp_path), "--force"])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "notes.txt, which pam-train did not write" in err
    assert (tmp_path / "notes.txt").read_text() == "mine"
    assert (tmp_path / "model_card.json").is_file()


def test_force_replaces_an_earlier_run(tmp_path):
    out = tmp_path / "run"
    (out / "checkpoints").mkdir(parents=True)
    (out / "checkpoints" / "model_999_steps.zip").write_bytes(b"old")
    (out / "model_card.json").write_text('{"algorithm": "TD3", "env_id": "PAM-Track-v0"}')
    train("td3", out, timesteps=150, config=_tiny_config("td3", tmp_path), eval_freq=0,
          eval_episodes=1, checkpoint_freq=10_000, force=True)
    assert not (out / "checkpoints" / "model_999_steps.zip").exists()
    assert json.loads((out / "model_card.json").read_text())["status"] == "done"


@pytest.mark.parametrize("algo", ["ppo", "td3"])  # with and without VecNormalize
def test_an_interrupted_run_is_scored_by_the_command_it_prints(algo, tmp_path, monkeypatch,
                                                                capsys):
    from stable_baselines3.common.callbacks import BaseCallback

    import pam_gym.baselines.train as bt
    from pam_gym.eval.cli import main as pam_eval

    class Interrupt(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps >= 150:
                raise KeyboardInterrupt
            return True

    real = bt._callbacks
    monkeypatch.setattr(bt, "_callbacks", lambda *a, **k: [*real(*a, **k), Interrupt()])
    code = main(["--algo", algo, "--timesteps", "1000", "--out", str(tmp_path / "r"),
                 "--config", str(_tiny_config(algo, tmp_path)), "--no-progress"])
    assert code == 130
    err = capsys.readouterr().err
    ckpts = list((tmp_path / "r" / "checkpoints").glob("model_interrupted_*_steps.zip"))
    assert len(ckpts) == 1 and str(ckpts[0]) in err
    card = json.loads((tmp_path / "r" / "model_card.json").read_text())
    assert card["status"] == "interrupted"
    printed = err.split("score it with ", 1)[1].strip()
    assert printed == f"pam-eval --controller {algo} --model {ckpts[0]}"
    assert pam_eval(shlex.split(printed)[1:]) == 0, capsys.readouterr().err
    assert "real-time factor" in capsys.readouterr().out


def test_every_checkpoint_pam_train_writes_loads_with_its_own_statistics(tiny_run):
    algo, out, _ = tiny_run
    ckpts = sorted((out / "checkpoints").glob("model_*_steps.zip"))
    assert ckpts
    for ckpt in ckpts:
        stats = stats_path_for(ckpt)
        assert stats.is_file() == (algo == "ppo"), stats  # SB3 saved it under this name
        ctrl = PolicyController(algo, ckpt)
        assert ctrl.files.vecnormalize == (stats if algo == "ppo" else None)
    best = PolicyController(algo, out / "best_model.zip")
    assert best.files.vecnormalize == (out / "best_vecnormalize.pkl" if algo == "ppo" else None)


def test_a_tiny_run_folder_scores_with_pam_eval(tiny_run, capsys):
    from pam_gym.eval.cli import main as pam_eval

    algo, out, _ = tiny_run
    assert pam_eval(["--controller", algo, "--model", str(out), "--experiments", "step"]) == 0
    assert algo in capsys.readouterr().out


def test_pam_train_refuses_an_unwritable_out_before_training(tmp_path, capsys):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    with pytest.raises(SystemExit) as stop:
        main(["--algo", "sac", "--out", str(blocker / "run")])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "cannot write to --out" in err


def test_pam_train_budgets_accept_exponents_but_not_fractions():
    from pam_gym.baselines.train import _parser

    assert _parser().parse_args(["--algo", "sac", "--out", "x", "--timesteps", "2e5"]
                                ).timesteps == 200_000
    with pytest.raises(SystemExit):
        _parser().parse_args(["--algo", "sac", "--out", "x", "--timesteps", "1.5"])


def test_a_non_finite_policy_action_fails_its_rig_and_the_others_move_on():
    from pam_gym.controllers import NonFiniteCommandError

    _ensure_registered("td3")
    ctrl = controllers.make("td3")
    env = gym.make("PAM-Track-v0")
    ctrl.reset_batch(2, dt_s=1e-3, observation_space=env.observation_space,
                     action_space=env.action_space)
    actor = ctrl.actor

    def nan_in_rig_0(o):
        a = actor(o)
        a[0, 0] = np.nan
        return a

    ctrl.actor = nan_in_rig_0
    obs = np.zeros((2, 9), np.float32)
    with pytest.raises(NonFiniteCommandError) as err:
        ctrl.act_batch(obs)
    assert list(err.value.rigs) == [0]
    assert ctrl.decisions == 1  # the decision was taken for rig 1
    ctrl.actor = actor
    held = ctrl.act_batch(obs)  # a held sample: rig 1 keeps the action it was given
    assert held[1, 0] == err.value.actions[1, 0]
    assert ctrl.decisions == 1
