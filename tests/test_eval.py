"""The evaluation harness (eval.runner, eval.report, eval.plots): one loop for every
controller, bit-for-bit seeds, failure isolation, and PISMC against Table 4."""

import math

import numpy as np
import pandas as pd
import pytest

from pam_gym import eval as ev
from pam_gym.eval.experiments import EXPERIMENTS
from pam_gym.eval.paper import TABLE4
from pam_gym.eval.report import comparison_table, step_table, write_outputs
from pam_gym.eval.runner import Trace
from pam_gym.eval.suite import COLUMNS, run_suite, score, summarize
from pam_gym.observation import decode
from pam_gym.params import preset
from pam_gym.references import PAPER_HIGH_M, PAPER_OFFSET_M


class HoldController:
    """A protocol-only controller (no base class): a P-law on the observation."""

    name = "hold"

    def reset(self, *, dt_s, observation_space, action_space, u_max_v=2.5):
        self.dt_s = dt_s
        self.calls = 0

    def act(self, obs):
        self.calls += 1
        m = decode(obs)
        return np.array([np.clip(-200.0 * m.error_meas, -1.0, 1.0)], dtype=np.float32)


class ExplodingController(HoldController):
    """Raises on its 100th act."""

    name = "boom"

    def act(self, obs):
        if self.calls == 99:
            raise RuntimeError("valve driver caught fire")
        return super().act(obs)


def test_run_episode_records_the_true_state_at_every_sample() -> None:
    tr = ev.run_episode(("hold", HoldController), "step", seed=0, fidelity="ideal")
    assert isinstance(tr, Trace)
    assert tr.t.shape == tr.x.shape == tr.x_ref.shape == tr.voltage.shape == (6001,)
    assert tr.t[0] == 0.0 and tr.t[-1] == pytest.approx(6.0)
    assert np.allclose(np.diff(tr.t), 1e-3)
    assert tr.voltage[0] == 0.0 and tr.x_dot[0] == 0.0
    assert tr.x_ref[0] == pytest.approx(PAPER_OFFSET_M)
    assert tr.x_ref[-1] == pytest.approx(PAPER_HIGH_M)
    # ideal fidelity: the controller saw the true position (float32 observation)
    assert np.allclose(tr.x_meas, tr.x, atol=1e-8)
    assert np.array_equal(tr.error, tr.x - tr.x_ref)
    assert np.all(np.abs(tr.voltage) <= 2.5)
    assert list(tr.to_frame().columns) == ["t", "x", "x_ref", "x_meas", "voltage",
                                           "pressure", "x_dot", "spool_voltage"]
    # ideal fidelity has no valve lag: the spool is the command held over each period
    assert np.array_equal(tr.spool_voltage, tr.voltage)


def test_the_lab_valves_spool_follows_the_command_with_its_first_order_lag() -> None:
    tr = ev.run_episode("pismc", "sine_0.5hz", seed=0, fidelity="lab")
    u, s = tr.voltage, tr.spool_voltage
    assert s[0] == 0.0 and not np.array_equal(s, u)
    # over a period with the command u_k held the spool moves from s_{k-1} towards u_k
    # by the factor 1 - exp(-dt / tau), tau = 1 / (2 pi 109 Hz) (pam_gym.valve)
    decay = math.exp(-1e-3 * 2.0 * math.pi * 109.0)
    np.testing.assert_allclose(s[1:], u[1:] + (s[:-1] - u[1:]) * decay, rtol=0, atol=1e-9)
    # a chattering command opens the valve only part of the way
    assert np.abs(s).mean() < 0.8 * np.abs(u).mean()


def test_lab_sensor_noise_is_what_the_controller_saw() -> None:
    tr = ev.run_episode("pismc", "step", seed=0, fidelity="lab")
    d = tr.x_meas - tr.x
    assert 0.0 < np.abs(d).max() < 50e-6  # quantum 9.7 um + 2 um noise


def test_same_seed_gives_an_identical_frame() -> None:
    kw = {"experiments": ["step"], "seeds": 2, "fidelity": "lab", "progress": False}
    a = ev.evaluate(["pismc"], **kw)
    b = ev.evaluate(["pismc"], **kw)
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    assert list(a.columns) == list(COLUMNS)
    assert a["seed"].tolist() == [0, 1]
    # the seeds differ (sensor noise) but only slightly
    assert a["ss_error_mm"].iloc[0] != a["ss_error_mm"].iloc[1]


def test_seed_start_shifts_the_seeds() -> None:
    a = ev.evaluate(["pismc"], ["step"], seeds=2, progress=False)
    b = ev.evaluate(["pismc"], ["step"], seeds=1, seed_start=1, progress=False)
    pd.testing.assert_series_equal(a.iloc[1], b.iloc[0], check_names=False)


def test_a_failing_controller_is_reported_and_loses_nothing(tmp_path) -> None:
    warnings_seen = []

    def broken_factory():
        raise ValueError("no such gain")

    res = run_suite(
        [("boom", ExplodingController), "pismc", ("broken", broken_factory)],
        ["step", "sine_1hz"], fidelity="ideal", progress=False,
        on_failure=warnings_seen.append,
    )
    f = res.frame
    assert len(f) == 6
    boom = f[f["controller"] == "boom"]
    assert (boom["status"] == "failed").all()
    assert boom["error"].str.contains("RuntimeError: valve driver caught fire").all()
    assert boom["max_error_mm"].isna().all()
    assert f[f["controller"] == "broken"]["error"].str.contains("no such gain").all()
    ok = f[f["controller"] == "pismc"]
    assert (ok["status"] == "ok").all() and ok["ss_error_mm"].notna().any()
    assert len(warnings_seen) == 4 and all("\n" not in w for w in warnings_seen)
    assert "boom on step (seed 0) failed" in warnings_seen[0]
    # written: the CSV keeps every row, the tables say "failed"
    write_outputs(res, tmp_path, plots=True)
    csv = pd.read_csv(tmp_path / "results.csv", keep_default_na=False)
    assert sorted(csv["status"]) == ["failed"] * 4 + ["ok"] * 2
    assert "failed" in comparison_table(f)
    report = (tmp_path / "report.md").read_text()
    assert "## Failures" in report and "valve driver caught fire" in report
    assert (tmp_path / "step.png").exists()


def test_a_failure_warns_by_default() -> None:
    with pytest.warns(RuntimeWarning, match="caught fire"):
        f = ev.evaluate([("boom", ExplodingController)], ["step"], fidelity="ideal",
                        progress=False)
    assert f["status"].tolist() == ["failed"]


def test_bad_arguments_fail_before_anything_runs() -> None:
    with pytest.raises(ValueError, match="unknown controller 'nope'"):
        ev.evaluate(["pismc", "nope"])
    with pytest.raises(ValueError, match="unknown experiment 'sine_2hz'"):
        ev.evaluate(["pismc"], ["sine_2hz"])
    with pytest.raises(ValueError, match="seeds"):
        ev.evaluate(["pismc"], seeds=0)
    with pytest.raises(ValueError, match="fidelity"):
        ev.evaluate(["pismc"], fidelity="perfect")
    with pytest.raises(ValueError, match="b = 22.5 mm must exceed"):
        ev.evaluate(["pismc"], params="paper_as_printed")


def _synthetic_step_trace(overshoot_m: float) -> Trace:
    t = np.arange(6001) * 1e-3
    x_ref = np.where(t >= 0.5, PAPER_HIGH_M, PAPER_OFFSET_M)
    x = x_ref.copy()
    x[(t >= 0.5) & (t < 0.7)] = PAPER_OFFSET_M  # lags 0.2 s
    x[700] = PAPER_HIGH_M + overshoot_m
    u = np.zeros_like(t)
    u[1:] = np.where(np.arange(6000) % 2 == 0, 1.0, -1.0)  # chatter at 1 kHz
    return Trace("synthetic", "step", 0, 1e-3, t, x, x_ref, x, u, np.full_like(t, 2e5),
                 np.zeros_like(t), u)


def test_score_of_a_synthetic_step() -> None:
    s = score(_synthetic_step_trace(0.3e-3), "step", preset("reconstructed"))
    assert math.isnan(s["max_error_mm"])
    assert s["ss_error_mm"] == 0.0
    assert s["overshoot_mm"] == pytest.approx(0.3)
    assert s["settling_time_s"] == pytest.approx(0.701 - 0.5)
    step_mm = (PAPER_HIGH_M - PAPER_OFFSET_M) * 1e3  # 12.7 mm lag for 0.2 s
    assert s["rmse_mm"] == pytest.approx(step_mm * math.sqrt(200 / 6001), rel=1e-3)
    assert s["mean_abs_voltage_v"] == 1.0
    assert s["valve_reversals_per_s"] == pytest.approx(5999 / 6.0)
    assert s["air_used_g"] > 0.0


def test_summarize_gives_mean_and_sample_std_over_seeds() -> None:
    f = pd.DataFrame({"controller": ["a"] * 3, "experiment": ["step"] * 3,
                      "seed": [0, 1, 2], "status": ["ok", "ok", "failed"],
                      "error": ["", "", "boom"]})
    for m in ev.METRIC_COLUMNS:
        f[m] = [1.0, 3.0, np.nan]
    s = summarize(f).iloc[0]
    assert s["n_ok"] == 2 and s["n_failed"] == 1 and s["error"] == "boom"
    assert s["max_error_mm_mean"] == 2.0
    assert s["max_error_mm_std"] == pytest.approx(math.sqrt(2.0))
    assert "2.000+-1.414 [1 failed]" in comparison_table(f)


def test_tables_show_the_paper_figure_and_the_ratio() -> None:
    f = ev.evaluate(["pismc"], ["step"], fidelity="ideal", progress=False)
    table = comparison_table(f)
    ss = f["ss_error_mm"].iloc[0]
    assert f"{ss:.3f} ({ss / 0.05:.2f}x)" in table
    assert "0.05" in table
    assert "overshoot" in step_table(f)


def test_calibration_regression_pismc_stays_within_25_percent_of_table_4_at_lab() -> None:
    """A calibration regression, not a validation: PISMC's G = 1e-3 and the lab's 3.5 um
    position noise were chosen so that these figures match Table 4 (docs/model.md,
    ``python -m pam_gym.eval.calibration``). The test fails when a change moves the
    calibrated bench away from the figures it was fitted to; it cannot tell whether the
    model is right. The independent checks are the hand-computed figures
    (tests/test_physics.py) and the LSODA agreement (tests/test_integrator.py)."""
    f = ev.evaluate(["pismc"], seeds=1, fidelity="lab", progress=False).set_index("experiment")
    assert (f["status"] == "ok").all(), f["error"].tolist()
    measured, paper = {}, {}
    for exp_id, fig in TABLE4.items():
        for col, value in (("max_error_mm", fig.max_error_mm), ("ss_error_mm", fig.ss_error_mm)):
            if value is not None:
                measured[(exp_id, col)] = round(float(f.loc[exp_id, col]), 4)
                paper[(exp_id, col)] = value
    off = {k: (measured[k], paper[k]) for k in paper
           if not 0.75 * paper[k] <= measured[k] <= 1.25 * paper[k]}
    assert not off, f"outside +-25 % of Table 4 (measured, paper): {off}"
    assert set(f.index) == set(EXPERIMENTS)


def test_headline_table_has_one_row_per_controller_beside_the_paper() -> None:
    from pam_gym.eval.report import headline_table

    frame = pd.DataFrame(
        [
            {"controller": c, "experiment": "step", "seed": 0, "status": "ok", "error": "",
             "max_error_mm": math.nan, "ss_error_mm": ss, "rmse_mm": 1.0,
             "overshoot_mm": ov, "settling_time_s": 0.3, "mean_abs_voltage_v": 0.1,
             "valve_reversals_per_s": 1.0, "air_used_g": 0.1}
            for c, ss, ov in (("a", 0.04, 0.9), ("b", 0.2, 0.0))
        ]
    )
    lines = headline_table(frame, markdown=True).splitlines()
    assert lines[0] == "| controller | step S.S. | step overshoot |"
    assert lines[2] == "| paper (Table 4) | 0.05 | 0.00 |"
    assert lines[3] == "| a | 0.040 | 0.900 |" and lines[4] == "| b | 0.200 | 0.000 |"
