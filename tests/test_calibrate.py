"""pam-calibrate: its targets and objective, the candidate it builds, a resumable study,
its outputs and its refusals."""

from __future__ import annotations

import json
import math

import pytest

from pam_gym.eval import calibrate as cal
from pam_gym.eval.paper import TABLE4

optuna = pytest.importorskip("optuna")


def test_the_targets_are_table_4s_six_figures_and_the_steps_two_bounds() -> None:
    labels = [t.label for t in cal.TARGETS]
    assert labels == ["sine_0.5hz max_error_mm", "sine_1hz max_error_mm",
                      "poly7 max_error_mm", "poly7_rest max_error_mm",
                      "poly7_rest ss_error_mm", "step ss_error_mm",
                      "step overshoot_mm", "step settling_time_s"]
    assert cal.TARGETS[1].value == TABLE4["sine_1hz"].max_error_mm == 1.9
    assert [t.kind for t in cal.TARGETS[-2:]] == ["at_most", "at_most"]


def test_a_match_target_costs_its_squared_log_ratio_and_a_bound_only_beyond_it() -> None:
    match = cal.Target("poly7", "max_error_mm", 0.37, "match")
    assert match.cost(0.37) == 0.0
    assert match.cost(0.37 * 1.25) == pytest.approx(math.log(1.25) ** 2)
    assert match.cost(0.37 / 1.25) == pytest.approx(math.log(1.25) ** 2)
    bound = cal.Target("step", "overshoot_mm", 0.1, "at_most")
    assert bound.cost(0.0) == bound.cost(0.1) == 0.0
    assert bound.cost(0.93) == pytest.approx(math.log(9.3) ** 2)  # 4.98
    never = cal.Target("step", "settling_time_s", 0.5, "at_most")
    assert never.cost(math.nan) == pytest.approx(math.log(100.0) ** 2)


def test_the_objective_is_the_mean_of_the_eight_costs() -> None:
    measured = {t.label: t.value for t in cal.TARGETS}
    assert cal.objective(measured) == 0.0
    measured["step overshoot_mm"] = 0.93
    assert cal.objective(measured) == pytest.approx(math.log(9.3) ** 2 / 8)


def test_a_candidate_sets_the_plant_the_noise_and_pismcs_g_in_si_units() -> None:
    plant, lab, gains = cal.candidate_setup(
        {"c": 0.5, "k": 12.0, "mu": 2.0, "Cf": 0.6, "G": 2e-3, "position_noise": 4.0},
        "lab", None)
    assert (plant.c, plant.k, plant.mu, plant.Cf) == (500.0, 12000.0, 2e-3, 0.6)
    assert lab.position_noise_m == pytest.approx(4e-6)
    assert gains == {"gain_v_per_m_s3": 2e-3}
    assert cal.shipped_values("lab", None) == pytest.approx(
        {"c": 1.31, "k": 9.5, "mu": 1.51, "Cf": 0.5898, "G": 1e-3, "position_noise": 3.5})
    with pytest.raises(ValueError, match="'damping'"):
        cal.candidate_setup({"damping": 1.0}, "lab", None)


@pytest.fixture(scope="module")
def small_study(tmp_path_factory):
    db = tmp_path_factory.mktemp("cal") / "cal.db"
    storage = f"sqlite:///{db}"
    free = [q.name for q in cal.SPACE]
    first = cal.calibrate("lab", trials=2, seeds=1, storage=storage, free=free)
    resumed = cal.calibrate("lab", trials=3, seeds=1, storage=storage, free=free)
    return first, resumed


def test_the_first_trial_is_the_shipped_plant_and_a_study_resumes(small_study) -> None:
    first, resumed = small_study
    assert len(first.trials) == 2 and len(resumed.trials) == 3
    row0 = resumed.trials.iloc[0]
    assert row0["params_c"] == 1.31 and row0["params_G"] == 1e-3
    assert row0["value"] == pytest.approx(first.shipped_j)
    assert resumed.best_j <= first.best_j <= first.shipped_j
    assert list(resumed.residuals["target"]) == [t.label for t in cal.TARGETS]
    # every trial keeps its eight figures
    assert resumed.trials["user_attrs_step overshoot_mm"].iloc[0] == pytest.approx(
        resumed.residuals.set_index("target").loc["step overshoot_mm", "shipped"])


def test_the_residuals_give_each_ratios_range_over_the_trials_near_the_best() -> None:
    labels = [t.label for t in cal.TARGETS]
    fig = {t.label: t.value for t in cal.TARGETS}
    trials = {"value": [0.01, 0.015, 0.5]}
    for label in labels:
        trials[f"user_attrs_{label}"] = [fig[label], 1.5 * fig[label], 9.0 * fig[label]]
    import pandas as pd

    table = cal.residuals(fig, fig, pd.DataFrame(trials)).set_index("target")
    assert list(table["near_best_ratio_min"]) == [1.0] * 8  # the J = 0.5 trial is left out
    assert list(table["near_best_ratio_max"]) == pytest.approx([1.5] * 8, rel=1e-12)
    assert "near_best_ratio_min" not in cal.residuals(fig, fig).columns


def test_summarize_prints_each_quantitys_range_over_the_near_best_trials(tmp_path, capsys
                                                                         ) -> None:
    import pandas as pd

    pd.DataFrame({"value": [0.01, 0.02, 0.5], "params_c": [0.4, 0.6, 2.0],
                  "params_k": [9.0, 8.0, 5.0]}).to_csv(tmp_path / "trials.csv", index=False)
    table = cal.near_best_ranges(pd.read_csv(tmp_path / "trials.csv")).set_index("quantity")
    assert table.loc["c", ["near_best_min", "near_best_max"]].tolist() == [0.4, 0.6]
    assert table.loc["k", "unit"] == "N/mm" and table.loc["k", "trials"] == 2
    assert cal.main(["--summarize", str(tmp_path)]) == 0
    assert "near_best_max" in capsys.readouterr().out
    with pytest.raises(SystemExit) as stop:
        cal.main(["--summarize", str(tmp_path / "nowhere")])
    assert stop.value.code == 2


def test_by_default_only_the_plants_mechanics_and_valve_are_searched() -> None:
    assert cal.DEFAULT_FREE == ("c", "k", "mu", "Cf")


def test_the_command_writes_its_files_and_refuses_another_kinds_folder(tmp_path, capsys
                                                                         ) -> None:
    out = tmp_path / "cal"
    code = cal.main(["--fidelity", "ideal", "--trials", "1", "--seeds", "1",
                     "--out", str(out)])
    assert code == 0
    doc = json.loads((out / "calibration.json").read_text())
    assert doc["trials"] == 1 and set(doc["calibrated"]) == {q.name for q in cal.SPACE}
    assert doc["free"] == list(cal.DEFAULT_FREE)
    assert doc["command"].startswith("pam-calibrate --fidelity ideal")
    for name in ("residuals.csv", "residuals.md", "trials.csv"):
        assert (out / name).is_file()
    results = tmp_path / "eval"
    results.mkdir()
    (results / "results.csv").write_text("controller\n")
    capsys.readouterr()
    with pytest.raises(SystemExit) as stop:
        cal.main(["--fidelity", "ideal", "--trials", "1", "--seeds", "1",
                  "--out", str(results)])
    assert stop.value.code == 2 and "evaluation" in capsys.readouterr().err


def test_only_the_free_quantities_move(tmp_path) -> None:
    result = cal.calibrate("ideal", trials=2, seeds=1, free=["c", "k"])
    assert set(result.trials.filter(like="params_").columns) == {"params_c", "params_k"}
    for name in ("mu", "Cf", "G", "position_noise"):
        assert result.best[name] == result.shipped[name]
    with pytest.raises(ValueError, match="free"):
        cal.calibrate("ideal", trials=1, seeds=1, free=["c", "c"])


@pytest.mark.parametrize("argv", [["--trials", "0"], ["--seeds", "0"], ["--free", "c,damping"],
                                  ["--fidelity", "hardware"], ["--params", "nope"]])
def test_bad_flags_exit_2_with_one_line(argv, capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        cal.main(argv)
    assert stop.value.code == 2
    assert capsys.readouterr().err.count("\n") == 1


def test_the_rig_calibrated_preset_is_the_committed_calibrations_result() -> None:
    from pathlib import Path

    from pam_gym.params import preset

    doc = json.loads((Path(__file__).parents[1] / "docs" / "calibration" / "rig"
                      / "calibration.json").read_text())
    assert doc["command"] == "pam-calibrate --out docs/calibration/rig"
    plant, lab, gains = cal.candidate_setup(doc["calibrated"], "rig", None)
    shipped = preset("rig_calibrated")
    for name in ("c", "k", "mu", "Cf"):
        assert getattr(shipped, name) == getattr(plant, name), name
    assert shipped.replace(c=1.31e3, k=9.5e3, mu=1.51e-3, Cf=0.5898) == preset()
    assert gains == {"gain_v_per_m_s3": 1e-3} and lab.position_noise_m == 3.5e-6
