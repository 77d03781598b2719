"""The verdict command: its rows and tiers, the gains each row runs with, its refusals."""

from __future__ import annotations

import pytest

from pam_gym import controllers
from pam_gym.eval import verdict
from pam_gym.eval.gains import read_gains
from pam_gym.eval.runner import run_episode

CLASSICAL = [r for r in verdict.ROWS if r.controller in ("pismc", "smc", "pid")]


def test_each_tier_has_the_paper_gains_the_shipped_smc_and_three_tuned_rows() -> None:
    labels = [r.label for r in verdict.ROWS]
    assert labels[:5] == ["pismc (paper gains)", "pismc (tuned)", "smc (shipped)",
                          "smc (tuned)", "pid (tuned)"]
    assert [t.label for t in verdict.TIERS] == ["lab", "rig (calibrated)"]
    assert verdict.TIERS[1].params == "rig_calibrated"


def test_a_tuned_row_runs_its_tiers_shipped_gains_bit_for_bit() -> None:
    frame = verdict.run_verdict(1, rows=CLASSICAL, tiers=verdict.TIERS[:1],
                                experiments=["step"])
    assert (frame["status"] == "ok").all()
    tuned = read_gains("lab/pid", "pid").gains
    trace = run_episode(controllers.make("pid", **tuned), "step", 0)
    from pam_gym.eval.suite import score
    from pam_gym.params import preset

    row = frame.set_index("controller").loc["pid (tuned)"]
    scored = score(trace, "step", preset())
    for metric in ("ss_error_mm", "overshoot_mm", "rmse_mm", "air_used_g"):
        assert row[metric] == scored[metric], metric
    text = verdict.verdict_markdown(frame, "cmd")
    assert "## lab (fidelity `lab`, plant `reconstructed`)" in text
    assert "| paper (Table 4) |" in text and "| pismc (tuned) |" in text


def test_a_tier_without_shipped_gains_is_refused_naming_the_file() -> None:
    tier = verdict.Tier("nowhere", "lab", "reconstructed", "no_such_tier")
    with pytest.raises(ValueError, match="no_such_tier"):
        verdict.run_verdict(1, rows=CLASSICAL, tiers=[tier], experiments=["step"])
