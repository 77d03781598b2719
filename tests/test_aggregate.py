"""Training seeds aggregated: the IQM and the stratified bootstrap interval on numbers
one can count by hand, and pam-eval scoring every shipped seed of an algorithm."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from pam_gym.eval.aggregate import (
    aggregate_frame,
    aggregate_table,
    family,
    format_interval,
    iqm,
    iqm_interval,
)


def test_the_iqm_is_the_mean_of_the_middle_half():
    assert iqm(np.arange(1.0, 9.0)) == 4.5  # 1..8: the middle half 3, 4, 5, 6
    assert iqm([[1.0, 100.0], [2.0, 3.0]]) == 2.5  # all entries: 1, 2, 3, 100 -> 2, 3


def test_the_interval_of_two_runs_is_every_resample_of_them():
    # resamples of (0, 1): (0, 0), (0, 1), (1, 0), (1, 1): IQMs 0, 0.5, 0.5, 1 with
    # probabilities 1/4, 1/2, 1/4: the 2.5 and 97.5 percentiles are 0 and 1
    assert iqm_interval([0.0, 1.0]) == (0.5, 0.0, 1.0)


def test_the_bootstrap_is_stratified_by_evaluation_seed():
    # each evaluation seed's column is the same for every training seed: resampling the
    # runs within a column changes nothing, so the interval is the IQM itself (pooling
    # all entries would resample 1s and 5s together and widen it)
    scores = np.array([[1.0, 5.0]] * 4)
    assert iqm_interval(scores) == (3.0, 3.0, 3.0)


def test_the_interval_holds_the_iqm_and_is_the_same_bit_for_bit():
    rng = np.random.default_rng(1)
    scores = rng.lognormal(size=(5, 3))
    m, lo, hi = iqm_interval(scores)
    assert lo < m < hi
    assert iqm_interval(scores) == (m, lo, hi)
    assert iqm_interval(scores, confidence=0.5)[1] > lo  # a narrower coverage


@pytest.mark.parametrize(("scores", "match"), [
    (np.zeros((0, 3)), "non-empty"), ([1.0, np.nan], "NaN or inf")])
def test_bad_scores_are_refused(scores, match):
    with pytest.raises(ValueError, match=match):
        iqm_interval(scores)


def test_the_frame_aggregates_by_family_next_to_a_classical_controller():
    rows = []
    for label, base in (("ppo@0", 1.0), ("ppo@1", 2.0), ("ppo@2", 3.0), ("pismc", 10.0)):
        for seed in (0, 1):
            rows.append({"controller": label, "experiment": "poly7", "seed": seed,
                         "status": "ok", "max_error_mm": base + seed, "ss_error_mm": np.nan})
    rows.append({"controller": "ppo@2", "experiment": "poly7", "seed": 2, "status": "failed",
                 "max_error_mm": np.nan, "ss_error_mm": np.nan})
    agg = aggregate_frame(pd.DataFrame(rows))
    ppo = agg[agg["family"] == "ppo"].iloc[0]
    # entries 1, 2, 2, 3, 3, 4: the middle half 2, 2, 3, 3
    assert ppo["iqm"] == 2.5 and ppo["n_training_seeds"] == 3 and ppo["n_eval_seeds"] == 2
    assert ppo["labels"] == "ppo@0 ppo@1 ppo@2"
    pismc = agg[agg["family"] == "pismc"].iloc[0]
    assert pismc["iqm"] == 10.5 and pismc["n_training_seeds"] == 1
    assert list(agg["figure"]) == ["max_error_mm", "max_error_mm"]  # no S.S. on poly7
    table = aggregate_table(agg)
    assert "| ppo | 3 | 2.500 [" in table and "| pismc | 1 | 10.500 [10.000, 11.000] |" in table
    assert family("ppo@3") == "ppo" and family("pismc") == "pismc"
    assert format_interval(0.1524, 0.14, 0.171) == "0.152 [0.140, 0.171]"


# --- pam-eval on tiny trained seeds ---------------------------------------------------
@pytest.fixture()
def tiny_seeds(tiny_ppo_policies):
    return tiny_ppo_policies  # tests/conftest.py: seeds 0 and 1 shipped as ppo/seed_<s>


def _pam_eval(monkeypatch, root, argv):
    import pam_gym.baselines as baselines
    from pam_gym.eval import cli

    monkeypatch.setattr(baselines, "POLICIES_DIR", root)
    return cli.main(argv)


def test_shipped_seeds_are_listed_by_folder(tiny_seeds):
    from pam_gym.baselines.files import shipped_seed_folder, shipped_seeds

    assert shipped_seeds("ppo", tiny_seeds) == [0, 1]
    assert shipped_seeds("sac", tiny_seeds) == []
    card = json.loads((shipped_seed_folder("ppo", 1, tiny_seeds) / "model_card.json").read_text())
    assert card["seed"] == 1 and "command" in card and "wall_clock_s" in card
    with pytest.raises(ValueError, match="no shipped seed 7 of ppo; the shipped seeds are 0, 1"):
        shipped_seed_folder("ppo", 7, tiny_seeds)


def test_pam_eval_scores_every_shipped_seed_and_reports_the_aggregate(
        tiny_seeds, tmp_path, monkeypatch, capsys):
    out = tmp_path / "out"
    code = _pam_eval(monkeypatch, tiny_seeds, ["--controller", "ppo", "pid", "--experiments",
                                               "step", "--seeds", "2", "--out", str(out),
                                               "--no-plots"])
    assert code == 0
    printed = capsys.readouterr().out
    assert "interquartile mean [95 % stratified bootstrap interval]" in printed
    frame = pd.read_csv(out / "results.csv")
    assert sorted(set(frame["controller"])) == ["pid", "ppo@0", "ppo@1"]
    agg = pd.read_csv(out / "aggregate.csv")
    ppo = agg[(agg["family"] == "ppo") & (agg["figure"] == "ss_error_mm")].iloc[0]
    scores = frame[frame["controller"].str.startswith("ppo")].pivot_table(
        index="controller", columns="seed", values="ss_error_mm").to_numpy()
    assert (ppo["iqm"], ppo["low"], ppo["high"]) == pytest.approx(iqm_interval(scores),
                                                                  rel=1e-12)
    assert ppo["n_training_seeds"] == 2 and ppo["n_eval_seeds"] == 2
    assert "| ppo | 2 |" in (out / "aggregate.md").read_text()


def test_pam_eval_at_picks_one_seed(tiny_seeds, tmp_path, monkeypatch, capsys):
    out = tmp_path / "one"
    code = _pam_eval(monkeypatch, tiny_seeds, ["--controller", "ppo@1", "--experiments",
                                               "step", "--out", str(out), "--no-plots"])
    assert code == 0
    assert set(pd.read_csv(out / "results.csv")["controller"]) == {"ppo@1"}


def test_a_seed_that_is_not_shipped_exits_2_naming_the_shipped_ones(
        tiny_seeds, monkeypatch, capsys):
    with pytest.raises(SystemExit) as exc:
        _pam_eval(monkeypatch, tiny_seeds, ["--controller", "ppo@7"])
    assert exc.value.code == 2
    assert "no shipped seed 7 of ppo; the shipped seeds are 0, 1" in capsys.readouterr().err
