"""The one table of policy families: every family is a controller, ships into its own
folder, expands to its shipped seeds in pam-eval, and one with nothing shipped says how
to train and ship it."""

from __future__ import annotations

import json

import pandas as pd
import pytest

from pam_gym import controllers
from pam_gym.baselines.families import FAMILIES, FAMILY_NAMES, get_family


def test_every_family_is_a_registered_controller_with_its_algorithm():
    names = controllers.available()
    for fam in FAMILIES.values():
        assert fam.name in names
        assert fam.algo in ("ppo", "sac", "td3")
    assert {"ppo", "sac", "td3", "ppo_rig", "pismc+ppo"} <= set(FAMILY_NAMES)
    assert get_family("ppo_rig").algo == "ppo" and not get_family("ppo_rig").is_residual
    assert get_family("pismc+ppo").residual_on == "pismc"


def test_an_unknown_family_is_refused_with_the_list():
    with pytest.raises(ValueError, match="is not a policy family; the trained agents are "
                       "ppo, sac, td3, ppo_rig, pismc\\+ppo"):
        get_family("a2c")


@pytest.fixture()
def empty_policies(tmp_path, monkeypatch):
    import pam_gym.baselines as baselines

    monkeypatch.setattr(baselines, "POLICIES_DIR", tmp_path / "policies")
    return tmp_path / "policies"


@pytest.mark.parametrize("name", ["ppo_rig", "pismc+ppo"])
def test_a_family_with_nothing_shipped_names_its_folder_and_how_to_train_it(
        name, empty_policies):
    pytest.importorskip("stable_baselines3")
    fam = get_family(name)
    with pytest.raises(FileNotFoundError) as err:
        controllers.make(name)
    text = str(err.value)
    assert str(empty_policies / name) in text
    assert f"pam-train --algo ppo --config baselines/hyperparams/{fam.config}" in text
    assert f"--seed-folder --family {name}" in text


def test_pam_eval_of_a_family_with_nothing_shipped_exits_2_with_the_commands(
        empty_policies, capsys):
    pytest.importorskip("stable_baselines3")
    from pam_gym.eval import cli

    with pytest.raises(SystemExit) as exit_:
        cli.main(["--controller", "ppo_rig", "--experiments", "step"])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert "'ppo_rig' has no shipped agent" in err and "pam-train --algo ppo" in err


def test_a_seed_label_of_an_unknown_family_lists_the_families():
    from pam_gym.eval.aggregate import seed_specs

    with pytest.raises(ValueError, match="takes one of ppo, sac, td3, ppo_rig, pismc\\+ppo"):
        seed_specs(["a2c@1"], {})


# --- a tiny PPO run shipped as ppo_rig ------------------------------------------------
@pytest.fixture()
def tiny_run(tiny_ppo_runs):
    return tiny_ppo_runs  # tests/conftest.py: two tiny PPO runs, seeds 0 and 1


def test_ship_copy_family_puts_a_seed_in_the_family_folder_and_the_card(tiny_run, tmp_path):
    from pam_gym.baselines.ship import copy_run, main

    root = tmp_path / "policies"
    dest = copy_run(tiny_run / "seed_1", "best", root, seed_folder=True,
                         family="ppo_rig")
    assert dest == root / "ppo_rig" / "seed_1"
    card = json.loads((dest / "model_card.json").read_text())
    assert card["family"] == "ppo_rig" and card["algorithm"] == "PPO"
    assert not (root / "ppo").exists()
    with pytest.raises(SystemExit) as exit_:
        main(["copy", str(tiny_run / "seed_1"), "--family", "nope"])
    assert exit_.value.code == 2


@pytest.mark.parametrize(("family", "match"), [
    ("sac", "family 'sac' is SAC agents; the run holds a PPO model: pass --family with one "
            "of ppo, ppo_rig, pismc\\+ppo"),
    ("pismc+ppo", "adds a correction to 'pismc', but the run is a run that commands the "
                  "valve itself"),
])
def test_ship_copy_refuses_a_family_that_does_not_fit_the_run(tiny_run, tmp_path, family,
                                                               match):
    from pam_gym.baselines.ship import copy_run

    with pytest.raises(ValueError, match=match):
        copy_run(tiny_run / "seed_0", "best", tmp_path / "policies", seed_folder=True,
                 family=family)
    assert not (tmp_path / "policies").exists()


def test_a_new_family_scores_its_seeds_like_ppo(tiny_run, tmp_path, monkeypatch, capsys):
    import pam_gym.baselines as baselines
    from pam_gym.baselines.ship import copy_run
    from pam_gym.eval import cli

    root = tmp_path / "policies"
    for s in (0, 1):
        copy_run(tiny_run / f"seed_{s}", "best", root, seed_folder=True, family="ppo_rig")
    monkeypatch.setattr(baselines, "POLICIES_DIR", root)
    ctrl = controllers.make("ppo_rig")  # no agent of its own: its lowest seed
    assert ctrl.name == "ppo_rig" and ctrl.files.model == root / "ppo_rig" / "seed_0" / "model.zip"
    out = tmp_path / "out"
    assert cli.main(["--controller", "ppo_rig", "--experiments", "step", "--out", str(out),
                     "--no-plots"]) == 0
    frame = pd.read_csv(out / "results.csv")
    assert sorted(set(frame["controller"])) == ["ppo_rig@0", "ppo_rig@1"]
    agg = pd.read_csv(out / "aggregate.csv")
    assert set(agg["family"]) == {"ppo_rig"} and (agg["n_training_seeds"] == 2).all()
    out1 = tmp_path / "out1"
    assert cli.main(["--controller", "ppo_rig@1", "--experiments", "step", "--out", str(out1),
                     "--no-plots"]) == 0
    assert set(pd.read_csv(out1 / "results.csv")["controller"]) == {"ppo_rig@1"}
