"""The hard tier's agents: PPO, SAC and TD3 trained on the rig tier with domain
randomisation (``baselines/hyperparams/ppo_rig.yml``, ``sac_rig.yml``, ``td3_rig.yml``:
the ``ppo_rig``, ``sac_rig`` and ``td3_rig`` families), and a robustness study
that runs a family's training seeds as controllers of their own (``ppo_rig@0`` ...)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import yaml

pytest.importorskip("stable_baselines3")

import pam_gym  # noqa: E402, F401
from pam_gym.baselines.families import get_family  # noqa: E402

HYPERPARAMS = Path(__file__).resolve().parents[1] / "baselines" / "hyperparams"
RIG = {"fidelity": "rig", "params": "rig_calibrated", "randomize": True}


def _section(name: str) -> dict:
    return yaml.safe_load((HYPERPARAMS / name).read_text())["PAM-Track-v0"]


@pytest.mark.parametrize(("family", "lab_file"), [
    ("ppo_rig", "ppo_integral.yml"), ("sac_rig", "sac_integral.yml"),
    ("td3_rig", "td3_integral.yml")])
def test_a_rig_config_is_its_lab_seeds_config_on_randomised_rig_plants(family, lab_file):
    fam = get_family(family)
    assert fam.config == f"{family}.yml" and fam.algo == family.split("_")[0]
    rig, lab = _section(fam.config), _section(lab_file)
    rig_env, lab_env = rig.pop("env_kwargs"), lab.pop("env_kwargs")
    budget, lab_budget = rig.pop("n_timesteps"), lab.pop("n_timesteps")
    assert budget <= lab_budget  # the same budget, or less where the rig's env dominates
    if family == "ppo_rig":
        assert budget < lab_budget  # PPO's cost is the env: the rig steps slower
    assert rig == lab  # every other hyperparameter
    assert {k: rig_env[k] for k in RIG} == RIG and lab_env["fidelity"] == "lab"
    assert {k: v for k, v in rig_env.items() if k not in RIG} == {
        k: v for k, v in lab_env.items() if k != "fidelity"}


@pytest.mark.parametrize("family", ["sac_rig", "td3_rig"])
def test_a_tiny_off_policy_rig_training_learns_on_randomised_rig_plants(family, tmp_path):
    from stable_baselines3 import SAC, TD3

    from pam_gym.baselines.train import train

    classes = {"sac": SAC, "td3": TD3}
    fam = get_family(family)
    doc = yaml.safe_load((HYPERPARAMS / fam.config).read_text())
    doc["PAM-Track-v0"].update({"n_envs": 2, "learning_starts": 32, "batch_size": 32,
                                "buffer_size": 1000, "train_freq": 1, "gradient_steps": 1})
    doc["PAM-Track-v0"]["env_kwargs"]["random_duration_s"] = 1.0
    cfg = tmp_path / "tiny.yml"
    cfg.write_text(yaml.safe_dump(doc))
    train(fam.algo, tmp_path / "run", seed=0, timesteps=96, config=cfg, eval_freq=96,
          eval_episodes=1, checkpoint_freq=96)
    card = json.loads((tmp_path / "run" / "model_card.json").read_text())
    assert card["status"] == "done" and card["algorithm"] == fam.algo.upper()
    model = classes[fam.algo].load(tmp_path / "run" / "model.zip", device="cpu")
    assert model._n_updates > 0  # past learning_starts: it took gradient steps
    assert {k: card["env_kwargs"][k] for k in RIG} == RIG


def _tiny_config(folder: Path) -> Path:
    doc = yaml.safe_load((HYPERPARAMS / "ppo_rig.yml").read_text())
    doc["PAM-Track-v0"].update({"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1})
    doc["PAM-Track-v0"]["env_kwargs"]["random_duration_s"] = 1.0
    cfg = folder / "tiny_rig.yml"
    cfg.write_text(yaml.safe_dump(doc))
    return cfg


@pytest.fixture(scope="module")
def rig_runs(tmp_path_factory):
    """Two tiny rig trainings of seed 0 and one of seed 1 (256 env steps each)."""
    from pam_gym.baselines.train import train, train_seeds

    folder = tmp_path_factory.mktemp("rig_agents")
    cfg = _tiny_config(folder)
    kw = {"timesteps": 256, "config": cfg, "eval_freq": 128, "eval_episodes": 1,
          "checkpoint_freq": 128}
    train_seeds("ppo", folder / "runs", [0, 1], **kw)
    train("ppo", folder / "again", seed=0, **kw)
    return folder


def _weights(run: Path) -> dict[str, np.ndarray]:
    from stable_baselines3 import PPO

    model = PPO.load(run / "model.zip", device="cpu")
    return {k: v.cpu().numpy() for k, v in model.policy.state_dict().items()}


def test_a_tiny_rig_training_runs_and_records_the_tier_in_its_card(rig_runs):
    card = json.loads((rig_runs / "runs" / "seed_0" / "model_card.json").read_text())
    assert card["status"] == "done" and card["seed"] == 0
    assert {k: card["env_kwargs"][k] for k in RIG} == RIG
    assert card["env_kwargs"]["error_integral"] is True


def test_the_same_seed_trains_the_same_weights_on_the_randomised_rig(rig_runs):
    a, b = _weights(rig_runs / "runs" / "seed_0"), _weights(rig_runs / "again")
    c = _weights(rig_runs / "runs" / "seed_1")
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    assert any(not np.array_equal(a[k], c[k]) for k in a)  # another seed, other weights
    evals = [(r / "evaluations.csv").read_text().splitlines()
             for r in (rig_runs / "runs" / "seed_0", rig_runs / "again")]
    # the held-out figures, bit for bit (the wall time, column 2, differs)
    assert [[f for i, f in enumerate(line.split(",")) if i != 1] for line in evals[0]] == \
        [[f for i, f in enumerate(line.split(",")) if i != 1] for line in evals[1]]


def test_every_training_env_meets_its_own_drawn_rig_plant():
    from pam_gym.baselines.config import load_config
    from pam_gym.baselines.vec_env import make_native_vec_env

    cfg = load_config("ppo", HYPERPARAMS / "ppo_rig.yml")
    venv = make_native_vec_env(3, seed=0, env_kwargs=cfg.env_kwargs)
    try:
        venv.reset()
        plants = venv.get_attr("params")
        labs = venv.get_attr("lab")
    finally:
        venv.close()
    assert len({p.M for p in plants}) == 3  # a payload drawn per env
    assert len({lab.io_latency_samples for lab in labs} | {lab.line_length_m for lab in labs}) > 1


# --- a robustness study of a family's seeds ---------------------------------------------
@pytest.fixture()
def shipped_rig_seeds(rig_runs, tmp_path, monkeypatch):
    """The two tiny seeds shipped as ``ppo_rig`` into a temporary policies folder."""
    import pam_gym.baselines as baselines
    from pam_gym.baselines.ship import copy_run

    root = tmp_path / "policies"
    for s in (0, 1):
        copy_run(rig_runs / "runs" / f"seed_{s}", "best", root, seed_folder=True,
                 family="ppo_rig")
    monkeypatch.setattr(baselines, "POLICIES_DIR", root)
    return root


STUDY = ["--robustness", "2", "--experiments", "step", "--fidelity", "rig", "--params",
         "rig_calibrated", "--workers", "1", "--no-plots"]


def test_a_study_runs_a_family_as_its_shipped_seeds_and_pools_them(shipped_rig_seeds,
                                                                     tmp_path, capsys):
    from pam_gym.eval import cli

    out = tmp_path / "study"
    assert cli.main(["--controller", "ppo_rig", "pismc", *STUDY, "--out", str(out)]) == 0
    printed = capsys.readouterr().out
    cases = pd.read_csv(out / "cases.csv")
    assert sorted(set(cases["controller"])) == ["pismc", "ppo_rig@0", "ppo_rig@1"]
    assert (cases["status"] == "ok").all() and len(cases) == 3 * 3  # 2 samples + nominal
    settings = json.loads((out / "study.json").read_text())["settings"]
    assert set(settings["models"]) == {"ppo_rig@0", "ppo_rig@1"}  # each seed's content
    assert settings["controller_overrides"] == {}  # no paths: the fingerprint is portable
    fams = pd.read_csv(out / "summary_families.csv")
    assert list(fams["controller"]) == ["ppo_rig"]
    assert int(fams["n_seeds"].iloc[0]) == 2 and int(fams["n"].iloc[0]) == 4
    seeds = cases[(cases["controller"] != "pismc") & (cases["point"] >= 0)]
    assert fams["ss_error_mm_median"].iloc[0] == pytest.approx(seeds["ss_error_mm"].median())
    assert "ppo_rig (2 seeds)" in printed
    assert "## Over training seeds" in (out / "report.md").read_text()
    # the same command again: every case reused, the same study
    assert cli.main(["--controller", "ppo_rig", "pismc", *STUDY, "--out", str(out)]) == 0
    assert "computed 0 cases (9 reused" in capsys.readouterr().out


def test_a_seed_in_a_batch_gets_the_row_it_gets_alone(shipped_rig_seeds):
    from pam_gym.eval.cases import run_case, run_cases
    from pam_gym.eval.studies import monte_carlo

    study = monte_carlo(["ppo_rig@1"], 3, experiments=["step"], fidelity="rig",
                        params="rig_calibrated")
    cases = list(study.cases())
    batch = run_cases(cases)
    for case, row in zip(cases, batch, strict=True):
        alone = run_case(case)
        for k in ("max_error_mm", "ss_error_mm", "status"):
            assert row[k] == alone[k] or (row[k] != row[k] and alone[k] != alone[k])


def test_a_seed_that_is_not_shipped_is_refused_with_the_shipped_ones(shipped_rig_seeds,
                                                                       tmp_path, capsys):
    from pam_gym.eval import cli

    with pytest.raises(SystemExit) as exit_:
        cli.main(["--controller", "ppo_rig@7", *STUDY, "--out", str(tmp_path / "s")])
    assert exit_.value.code == 2
    assert "the shipped seeds are 0, 1" in capsys.readouterr().err


def test_a_seed_label_given_a_model_is_refused(shipped_rig_seeds, rig_runs):
    from pam_gym.eval.studies import monte_carlo

    with pytest.raises(ValueError, match="names a shipped seed, which loads its own folder"):
        monte_carlo(["ppo_rig@0"], 1, controller_overrides={
            "ppo_rig@0": {"model_path": str(rig_runs / "again")}})


def test_a_family_given_a_model_is_one_controller(shipped_rig_seeds, rig_runs):
    from pam_gym.eval.studies import expand_seeds

    labels, overrides = expand_seeds(["ppo_rig", "pismc"])
    assert labels == ["ppo_rig@0", "ppo_rig@1", "pismc"] and overrides == {}
    mine = {"ppo_rig": {"model_path": str(rig_runs / "again")}}
    assert expand_seeds(["ppo_rig"], mine) == (["ppo_rig"], mine)
