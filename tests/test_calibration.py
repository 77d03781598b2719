"""The position-noise calibration command: its objective, its choice, its refusals."""

from __future__ import annotations

import math

import pytest

from pam_gym.eval.calibration import calibrate_position_noise, main


@pytest.fixture(scope="module")
def two_levels():
    return calibrate_position_noise([0.0, 8.0], seeds=1)


def test_more_position_noise_means_larger_steady_state_errors(two_levels) -> None:
    t = two_levels.table.set_index("position_noise_um")
    for col in ("poly7_rest_ss_mm", "step_ss_mm"):
        assert t.loc[8.0, col] > t.loc[0.0, col]


def test_the_objective_is_the_mean_squared_log_ratio_and_the_minimum_is_chosen(
        two_levels) -> None:
    t = two_levels.table
    for _, row in t.iterrows():
        expected = 0.5 * (math.log(row["poly7_rest_ss_mm"] / 0.05) ** 2
                          + math.log(row["step_ss_mm"] / 0.05) ** 2)
        assert row["objective"] == pytest.approx(expected, rel=1e-12)
    assert two_levels.best_um == t.loc[t["objective"].idxmin(), "position_noise_um"]
    assert two_levels.targets_mm == {"poly7_rest": 0.05, "step": 0.05}


@pytest.mark.parametrize(("grid", "seeds"), [([], 1), ([-1.0], 1), ([math.nan], 1),
                                             ([1.0], 0), ([1.0], True)])
def test_a_bad_grid_or_seed_count_is_refused(grid, seeds) -> None:
    with pytest.raises(ValueError):
        calibrate_position_noise(grid, seeds=seeds)


@pytest.mark.parametrize("argv", [["--step-um", "0"], ["--max-um", "-1"], ["--seeds", "0"],
                                  ["--step-um", "nan"]])
def test_the_command_refuses_bad_flags_with_exit_2(argv, capsys) -> None:
    with pytest.raises(SystemExit) as stop:
        main(argv)
    assert stop.value.code == 2
    assert capsys.readouterr().err.count("\n") == 1
