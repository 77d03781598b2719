"""``python -m pam_gym.baselines.time_to_target``: PPO trained until its held-out max error
reaches PISMC's, on tiny budgets (a thousand env steps, 2 s references). No timings are
asserted: the wall times are measured and reported in docs/time_to_target.md."""

from __future__ import annotations

import csv
import json

import gymnasium as gym
import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")

import pam_gym  # noqa: E402, F401
from pam_gym.baselines import time_to_target as ttt  # noqa: E402
from pam_gym.baselines.config import ConfigError, load_config  # noqa: E402
from pam_gym.baselines.files import find_policy_files  # noqa: E402

TINY = {"n_timesteps": 1024, "policy": "MlpPolicy", "n_envs": 4,
        "env_kwargs": {"reference": "random", "fidelity": "lab", "control_hz": 100.0,
                       "error_integral": True, "random_duration_s": 2.0},
        "normalize": True, "n_steps": 64, "batch_size": 128, "n_epochs": 2,
        "use_sde": True, "sde_sample_freq": 4,
        "policy_kwargs": "dict(log_std_init=-2, ortho_init=False, activation_fn=nn.Tanh, "
                         "net_arch=dict(pi=[16], vf=[16]))"}
#: Every run below: 4 envs x 64 steps = 256 env steps per rollout, 2 held-out references.
COMMON = {"eval_episodes": 2, "max_steps": 1024}


@pytest.fixture(scope="module")
def tiny_config(tmp_path_factory):
    path = tmp_path_factory.mktemp("ttt_config") / "tiny.yml"
    path.write_text(yaml.safe_dump({"PAM-Track-v0": TINY}))
    return path


@pytest.fixture(scope="module")
def first(tiny_config, tmp_path_factory):
    """Seed 0 against PISMC's figure (not reached in 1024 steps), an evaluation every
    rollout."""
    out = tmp_path_factory.mktemp("ttt") / "run"
    return ttt.run(out, config=tiny_config, seed=0, eval_freq=256, **COMMON), out


def _csv(out):
    with (out / ttt.CSV_NAME).open() as f:
        return list(csv.DictReader(f))


def test_the_csv_has_a_row_per_evaluation_with_wall_time_steps_and_figures(first):
    result, out = first
    with (out / ttt.CSV_NAME).open() as f:
        assert next(csv.reader(f)) == list(ttt.CSV_COLUMNS)
    rows = _csv(out)
    assert [int(r["env_steps"]) for r in rows] == [0, 256, 512, 768, 1024]
    walls = [float(r["wall_s"]) for r in rows]
    assert walls[0] == 0.0 and walls == sorted(walls) and walls[-1] > 0
    for r in rows:  # the time without the evaluations is the wall time less them
        assert float(r["wall_without_eval_s"]) == pytest.approx(
            float(r["wall_s"]) - float(r["eval_s"]), abs=0.011)
        assert float(r["max_error_mm"]) <= float(r["worst_max_error_mm"])
        assert r["failed"] == "0"
    for steps, r in zip((0, 256, 512, 768, 1024), rows, strict=True):
        assert float(r["max_error_mm"]) == pytest.approx(result.evaluations[steps].mean_mm,
                                                         abs=5e-5)
    assert float(rows[-1]["eval_s"]) == pytest.approx(result.eval_s, abs=0.006)


def test_without_reaching_the_target_it_stops_at_the_step_cap_and_says_so(first):
    result, out = first
    assert not result.reached and result.stop == "step cap"
    assert result.env_steps == 1024
    assert result.target_mm == result.pismc.mean_mm  # PISMC's figure, criterion mean
    assert result.agent.mean_mm > result.target_mm
    assert result.line.startswith("time_to_target: NOT REACHED (step cap)")
    assert "1024 env steps" in result.line and f"{result.target_mm:.3f} mm" in result.line
    saved = json.loads((out / ttt.RESULT_NAME).read_text())
    assert saved["line"] == result.line and saved["reached"] is False
    assert saved["held_out_env_seeds"] == [10000, 10001]
    assert saved["others_cores"] is None or saved["others_cores"] >= 0


def test_same_seed_same_figures_and_the_run_stops_at_the_first_evaluation_at_the_target(
        first, tiny_config, tmp_path):
    before, _ = first
    trained = {n: f.mean_mm for n, f in before.evaluations.items() if n > 0}
    target = min(trained.values())  # reached exactly, at its first evaluation
    at = min(n for n, v in trained.items() if v <= target)
    again = ttt.run(tmp_path / "again", config=tiny_config, seed=0, eval_freq=256,
                    target_mm=target, **COMMON)
    assert again.reached and again.stop == "reached"
    assert again.env_steps == at
    assert max(again.evaluations) == at  # no evaluation after it
    for n, figures in again.evaluations.items():  # bit for bit the first run's
        assert figures == before.evaluations[n]
    assert again.line.startswith("time_to_target: REACHED (reached)")


def test_evaluating_does_not_change_what_is_trained(first, tiny_config, tmp_path):
    before, _ = first
    sparse = ttt.run(tmp_path / "sparse", config=tiny_config, seed=0, eval_freq=512,
                     target_mm=1e-3, **COMMON)
    assert sorted(sparse.evaluations) == [0, 512, 1024]
    for n in (512, 1024):
        assert sparse.evaluations[n] == before.evaluations[n]


def test_another_seed_trains_another_policy(first, tiny_config, tmp_path):
    before, _ = first
    other = ttt.run(tmp_path / "other", config=tiny_config, seed=1, eval_freq=512,
                    target_mm=1e-3, **COMMON)
    assert other.evaluations[1024] != before.evaluations[1024]
    assert other.evaluations[0] != before.evaluations[0]  # other initial weights


def test_the_wall_cap_stops_training(tiny_config, tmp_path):
    result = ttt.run(tmp_path / "capped", config=tiny_config, seed=0, eval_freq=256,
                     eval_episodes=1, max_steps=100_000, max_wall_s=1e-3, target_mm=1e-3)
    assert not result.reached and result.stop == "wall cap"
    assert result.env_steps < 100_000
    assert result.line.startswith("time_to_target: NOT REACHED (wall cap)")


def test_pam_eval_scores_the_run_folder_as_the_result_says(first):
    result, out = first
    files = find_policy_files(out)
    assert files.layout == "pam-train" and files.model == out / "model.zip"
    assert files.error_integral is True
    held = ttt.held_out(load_config("ppo", out / "config.yml").env_kwargs, 2)
    figures = ttt._score("ppo", held, {"model_path": str(out)})
    assert figures == result.agent
    best = ttt._score("ppo", held, {"model_path": str(out / "best_model.zip")})
    assert best == result.best[1]
    assert best.mean_mm == min(f.mean_mm for f in result.evaluations.values())
    card = json.loads((out / "model_card.json").read_text())
    assert card["algorithm"] == "PPO" and card["seed"] == 0
    assert card["time_to_target"]["line"] == result.line


def test_pismc_figures_are_those_of_the_held_out_references_and_reproducible(first):
    result, _ = first
    kwargs = dict(TINY["env_kwargs"])
    held = ttt.held_out(kwargs, 2)
    assert held.seeds == (10000, 10001)
    env = gym.make("PAM-Track-v0", **kwargs)
    for s, rig in zip(held.seeds, held.rigs, strict=True):
        env.reset(seed=s)  # pam-train's held-out env draws the same reference
        ref = env.unwrapped.reference
        assert np.array_equal(ref.coefs, rig.experiment.reference_id.coefs)
        assert rig.seed == s
    again = ttt.pismc_figures(held)
    assert again == ttt.pismc_figures(ttt.held_out(kwargs, 2)) == result.pismc
    assert again.failed == 0 and 0 < again.mean_mm <= again.worst_mm < 5.0


def test_a_step_reference_is_scored_on_its_overshoot_after_the_jump(first):
    """The jump itself is no controller's error: a steps reference's max error is far
    below its raw max |x - x_D|, which is the jump."""
    held = ttt.held_out({"reference": "random"}, 16)  # the default family's references
    steps = [i for i, kind in enumerate(held.kinds) if kind == "random_steps"]
    assert steps, held.kinds
    sub = ttt.HeldOut(tuple(held.seeds[i] for i in steps), tuple(held.rigs[i] for i in steps),
                      tuple(held.jumps[i] for i in steps), tuple(held.rests[i] for i in steps))
    figures = ttt.pismc_figures(sub)
    assert all(j for j in sub.jumps)
    assert all(f < r for f, r in zip(figures.per_reference, figures.raw_per_reference,
                                      strict=True))


def test_force_replaces_only_an_earlier_run_of_this_command(tiny_config, tmp_path):
    out = tmp_path / "run"
    kwargs = dict(config=tiny_config, eval_freq=256, eval_episodes=1, max_steps=256,
                  target_mm=1e-3)
    ttt.run(out, **kwargs)
    with pytest.raises(ConfigError, match="not empty"):
        ttt.run(out, **kwargs)
    ttt.run(out, force=True, **kwargs)  # its own run: replaced
    (out / "notes.txt").write_text("mine")
    with pytest.raises(ConfigError, match="notes.txt"):
        ttt.run(out, force=True, **kwargs)
    assert (out / "notes.txt").read_text() == "mine"
    foreign = tmp_path / "pam_train_run"  # a folder without this command's marker
    foreign.mkdir()
    (foreign / "model.zip").write_bytes(b"not mine")
    with pytest.raises(ConfigError, match="marker|time-to-target-run.json"):
        ttt.run(foreign, force=True, **kwargs)
    assert (foreign / "model.zip").read_bytes() == b"not mine"


@pytest.mark.parametrize(("flags", "named"), [
    (["--max-wall-s", "-5"], "-5"),
    (["--max-wall-s", "0"], "0"),
    (["--max-steps", "-1"], "-1"),
    (["--eval-freq", "0"], "0"),
    (["--eval-episodes", "1001"], "1001"),
    (["--target-mm", "-0.3"], "-0.3"),
    (["--criterion", "median"], "median"),
    (["--seed", "-2"], "-2"),
    (["--config", "no_such_config.yml"], "no_such_config.yml"),
])
def test_bad_input_exits_2_naming_the_value_and_writes_nothing(flags, named, tmp_path,
                                                                capsys):
    out = tmp_path / "never"
    with pytest.raises(SystemExit) as exc:
        ttt.main(["--out", str(out), *flags])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert named in err and "error" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_a_config_of_another_algorithm_is_refused_before_anything_is_written(tmp_path,
                                                                             capsys):
    out = tmp_path / "never"
    with pytest.raises(SystemExit) as exc:
        ttt.main(["--out", str(out), "--config", str(ttt.HYPERPARAMS_DIR / "sac.yml")])
    assert exc.value.code == 2
    assert "not PPO hyperparameters" in capsys.readouterr().err
    assert not out.exists()


@pytest.mark.parametrize(("kwargs", "named"), [
    ({"max_wall_s": -1.0}, "max_wall_s = -1.0"),
    ({"max_wall_s": float("nan")}, "max_wall_s = nan"),
    ({"max_steps": 0}, "max_steps = 0"),
    ({"eval_freq": -3}, "eval_freq = -3"),
    ({"eval_episodes": 0}, "eval_episodes = 0"),
    ({"criterion": "best"}, "criterion = 'best'"),
    ({"target_mm": 0.0}, "target_mm = 0.0"),
])
def test_bad_arguments_in_python_raise_value_error_naming_them(kwargs, named, tiny_config,
                                                               tmp_path):
    with pytest.raises(ValueError, match=named.replace("(", r"\(")):
        ttt.run(tmp_path / "never", config=tiny_config, **kwargs)
    assert not (tmp_path / "never").exists()


def test_the_fast_config_is_ppo_on_many_native_envs():
    cfg = load_config("ppo", ttt.DEFAULT_CONFIG)
    assert cfg.n_envs == 64 and cfg.normalize is not None
    assert cfg.env_kwargs["reference"] == "random"
    assert ttt._load(None).path == cfg.path
