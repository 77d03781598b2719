"""The verdict command: its rows and tiers, the gains each row runs with, its refusals,
and its agent rows: every shipped seed of a family, shown as IQM [95 % interval]."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from pam_gym import controllers
from pam_gym.eval import verdict
from pam_gym.eval.aggregate import format_interval, iqm_interval
from pam_gym.eval.gains import read_gains
from pam_gym.eval.runner import run_episode

CLASSICAL = list(verdict.CLASSICAL_ROWS)


def test_each_tier_has_the_paper_gains_the_shipped_smc_and_three_tuned_rows() -> None:
    labels = [r.label for r in verdict.CLASSICAL_ROWS]
    assert labels == ["pismc (paper gains)", "pismc (tuned)", "smc (shipped)",
                      "smc (tuned)", "pid (tuned)"]
    assert [t.label for t in verdict.TIERS] == ["lab", "rig (calibrated)"]
    assert verdict.TIERS[1].params == "rig_calibrated"
    rows = verdict.default_rows()
    assert rows[:5] == verdict.CLASSICAL_ROWS and all(r.agent for r in rows[5:])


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


def test_agent_rows_are_the_shipped_rig_families_in_the_families_order(tmp_path) -> None:
    from pam_gym.baselines.families import FAMILY_NAMES

    first, second, third = FAMILY_NAMES[:3]
    (tmp_path / third / "seed_2").mkdir(parents=True)
    (tmp_path / third / "seed_2" / "model.zip").write_bytes(b"")
    (tmp_path / first).mkdir()
    (tmp_path / first / "model.zip").write_bytes(b"")  # one agent, no seeds
    (tmp_path / second / "seed_0").mkdir(parents=True)  # a seed folder without a model
    (tmp_path / "ppo_joint" / "seed_0").mkdir(parents=True)  # a PAM-Joint-v0 family
    (tmp_path / "ppo_joint" / "seed_0" / "model.zip").write_bytes(b"")
    rows = verdict.agent_rows(tmp_path)
    assert rows == (verdict.Row(first, first, agent=True), verdict.Row(third, third, agent=True))
    assert verdict.default_rows(tmp_path) == verdict.CLASSICAL_ROWS + rows


def _runs(label, values, settling, experiment="step", status="ok"):
    from pam_gym.eval.suite import METRIC_COLUMNS

    blank = dict.fromkeys(METRIC_COLUMNS, np.nan)
    return [{**blank, "tier": "lab", "row": label.split("@")[0], "kind": "agent",
             "controller": label, "experiment": experiment, "seed": s, "status": status,
             "ss_error_mm": v, "overshoot_mm": 2 * v, "settling_time_s": t, "error": ""}
            for s, (v, t) in enumerate(zip(values, settling, strict=True))]


def test_an_agent_row_is_the_iqm_and_interval_of_all_its_seeds_runs() -> None:
    rows = (_runs("ppo@0", [1.0, 2.0], [0.2, 0.3]) + _runs("ppo@1", [3.0, 40.0], [0.4, 0.5])
            + _runs("sac", [0.5, 0.7], [np.nan, 0.1]))
    from pam_gym.eval.suite import METRIC_COLUMNS

    pid = {**dict.fromkeys(METRIC_COLUMNS, np.nan), "tier": "lab", "row": "pid (tuned)",
           "kind": "classical", "controller": "pid (tuned)",
           "experiment": "step", "status": "ok", "max_error_mm": np.nan,
           "overshoot_mm": 0.0, "settling_time_s": 0.2, "error": ""}
    rows += [dict(pid, seed=0, ss_error_mm=1.0), dict(pid, seed=1, ss_error_mm=3.0)]
    text = verdict.verdict_markdown(pd.DataFrame(rows), "cmd")
    # ppo: entries 1, 2, 3, 40 -> the middle half 2, 3: IQM 2.5, whatever the outlier
    ss = format_interval(*iqm_interval([[1.0, 2.0], [3.0, 40.0]]))
    over = format_interval(*iqm_interval([[2.0, 4.0], [6.0, 80.0]]))
    assert ss.startswith("2.500 [")
    assert f"| ppo (2 seeds) | {ss} | {over} |" in text
    settle = format_interval(*iqm_interval([[0.2, 0.3], [0.4, 0.5]]))
    assert f"| ppo (2 seeds) | {over} | {settle} | {ss} |" in text  # the step table
    assert "| sac (1 agent) | " in text and "| never in 1 of 2 runs |" in text
    assert "| pid (tuned) | 2.000±1.414 | 0.000±0.000 |" in text  # mean ± std as before
    assert "interquartile mean [95 % stratified bootstrap interval]" in text


def test_failed_runs_of_an_agent_are_counted_beside_its_interval() -> None:
    rows = (_runs("ppo@0", [1.0, 2.0], [0.2, 0.3]) + _runs("ppo@1", [3.0], [0.4])
            + _runs("ppo@1", [np.nan], [np.nan], status="failed"))
    rows[-1]["seed"], rows[-1]["error"] = 1, "boom"
    text = verdict.verdict_markdown(pd.DataFrame(rows), "cmd")
    assert " [1 failed] |" in text and "- ppo@1 failed on step seed 1: boom" in text


# --- on tiny trained seeds --------------------------------------------------------------
@pytest.fixture()
def tiny_policies(tiny_ppo_policies):
    return tiny_ppo_policies  # tests/conftest.py: seeds 0 and 1 shipped as ppo/seed_<s>


def test_the_verdict_scores_every_shipped_seed_of_an_agent_family(
        tiny_policies, monkeypatch) -> None:
    import pam_gym.baselines as baselines

    monkeypatch.setattr(baselines, "POLICIES_DIR", tiny_policies)
    assert verdict.agent_rows() == (verdict.Row("ppo", "ppo", agent=True),)
    frame = verdict.run_verdict(2, rows=[CLASSICAL[0], *verdict.agent_rows()],
                                tiers=verdict.TIERS[:1], experiments=["step"])
    assert (frame["status"] == "ok").all()
    agent = frame[frame["kind"] == "agent"]
    assert sorted(set(agent["controller"])) == ["ppo@0", "ppo@1"]
    assert set(agent["row"]) == {"ppo"}
    # each seed's runs are that seed's policy, bit for bit
    one = controllers.make("ppo", model_path=str(tiny_policies / "ppo" / "seed_1"))
    from pam_gym.eval.suite import score
    from pam_gym.params import preset

    scored = score(run_episode(one, "step", 0), "step", preset())
    row = agent[(agent["controller"] == "ppo@1") & (agent["seed"] == 0)].iloc[0]
    assert row["ss_error_mm"] == scored["ss_error_mm"]
    scores = agent.pivot_table(index="controller", columns="seed",
                               values="ss_error_mm").to_numpy()
    text = verdict.verdict_markdown(frame, "cmd")
    cell = format_interval(*iqm_interval(scores))
    assert f"| ppo (2 seeds) | {cell} |" in text
