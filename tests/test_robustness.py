"""The robustness study (pam_gym.eval: studies, cases, executors, study_folder,
robustness, study_summary, robustness_cli): paired, reproducible samples, the same
numbers on every executor, resumable folders, failures recorded, statistics, and bad
arguments refused in one line."""

from __future__ import annotations

import argparse
import json
import math
import re

import numpy as np
import pandas as pd
import pytest

from pam_gym import controllers
from pam_gym.errors import SimulationError
from pam_gym.eval import executors, studies, study_folder
from pam_gym.eval import robustness as rb
from pam_gym.eval import robustness_cli as rc
from pam_gym.eval.cases import CASE_COLUMNS, NOMINAL_POINT, Case, _status, run_case
from pam_gym.eval.robustness_report import write_outputs
from pam_gym.eval.runner import EpisodeTerminatedError
from pam_gym.eval.studies import STUDY_RANDOMIZATION, MonteCarloStudy, monte_carlo
from pam_gym.eval.study_summary import summarize
from pam_gym.lab import LabConfig
from pam_gym.params import preset
from pam_gym.quantities import QUANTITIES, quantity_values
from pam_gym.randomization import DomainRandomization, Relative


def _frame(result: rb.StudyResult) -> pd.DataFrame:
    return result.frame.drop(columns=["wall_s"])  # the only column that varies


def _small(**kw) -> MonteCarloStudy:
    kw.setdefault("experiments", ["step"])
    return monte_carlo(kw.pop("controllers", ["pid", "pismc"]), kw.pop("n", 2), **kw)


# --- samples --------------------------------------------------------------------------
def test_sample_i_is_reproducible_from_the_study_seed_and_its_index() -> None:
    study = _small(seed=7)
    params, lab, noise = study.plant(3)
    assert _small(seed=7, n=9).plant(3) == (params, lab, noise)
    rng = np.random.default_rng(np.random.SeedSequence([7, 3]))
    assert (params, lab) == STUDY_RANDOMIZATION.sample(rng, preset(), LabConfig.lab())
    assert noise == int(np.random.SeedSequence([7, 3, 1]).generate_state(1)[0])
    assert study.plant(4)[0] != params and _small(seed=8).plant(3)[0] != params
    assert study.plant(NOMINAL_POINT)[:2] == (preset(), LabConfig.lab())
    with pytest.raises(ValueError, match="sample index -2 must be >= 0"):
        study.plant(-2)


def test_every_controller_and_experiment_sees_the_same_sample_whatever_the_study_size() -> None:
    small = _small(n=4, experiments=["step", "sine_1hz"])
    big = _small(n=9, experiments=["step", "sine_1hz"])
    plants = {(c.params, c.lab, c.noise_seed) for c in small.cases() if c.point == 3}
    assert len(plants) == 1  # paired: 2 controllers x 2 experiments, one plant
    assert plants == {(c.params, c.lab, c.noise_seed) for c in big.cases() if c.point == 3}
    assert small.fingerprint() == big.fingerprint()  # so a study can grow


def test_study_fields_are_drawn_after_the_training_fields() -> None:
    train_p, train_lab = DomainRandomization().sample(np.random.default_rng(11))
    study_p, study_lab = STUDY_RANDOMIZATION.sample(np.random.default_rng(11))
    for f in ("M", "k", "Ps", "Cf", "T"):
        assert getattr(study_p, f) == getattr(train_p, f)
    assert study_lab.position_noise_m == train_lab.position_noise_m
    assert study_lab.pressure_noise_pa == train_lab.pressure_noise_pa
    # and the new fields do vary: c, mu, bandwidth, quanta
    assert study_p.c != preset().c and study_p.mu != preset().mu
    assert study_lab.valve_bandwidth_hz != 109.0
    assert study_lab.position_quantum_m != LabConfig.lab().position_quantum_m


def test_an_ideal_rig_stays_ideal_under_the_study_distribution() -> None:
    study = _small(fidelity="ideal", n=3)
    for c in study.cases():
        assert c.lab == LabConfig.ideal()


def test_the_documented_table_is_the_distribution_in_the_code() -> None:
    nominal = quantity_values(preset(), LabConfig.lab())
    for name, bounds in STUDY_RANDOMIZATION.ranges().items():
        row = next(line for line in studies.__doc__.splitlines()
                   if re.match(rf"``{name}``\s{{2,}}", line))
        cells = re.split(r"\s{2,}", row.strip())
        numbers = [float(v) for v in re.findall(r"\d+(?:\.\d+)?", cells[2])]
        if isinstance(bounds, Relative):
            assert cells[2].startswith("x"), (name, cells[2])
            assert numbers == [bounds.low, bounds.high], (name, cells[2])
        else:
            assert numbers == list(bounds), (name, cells[2])
        assert float(re.findall(r"\d+(?:\.\d+)?", cells[1])[0]) == pytest.approx(
            nominal[name], rel=2e-3), name


# --- executors: the same numbers ------------------------------------------------------
@pytest.fixture(scope="module")
def inline_result(tmp_path_factory) -> rb.StudyResult:
    return rb.run_study(_small(), tmp_path_factory.mktemp("inline"), workers=1)


def test_a_small_study_has_every_case_ok(inline_result) -> None:
    f = inline_result.frame
    assert len(f) == 2 * 3 and inline_result.complete and inline_result.n_computed == 6
    assert (f["status"] == "ok").all()
    assert f["ss_error_mm"].notna().all()
    assert list(f.columns) == list(CASE_COLUMNS)


def test_two_local_worker_processes_give_the_same_numbers(inline_result, tmp_path) -> None:
    two = rb.run_study(_small(), tmp_path, workers=2)
    assert two.executor.startswith("local, 2 worker processes (spawn)")
    pd.testing.assert_frame_equal(_frame(two), _frame(inline_result))


def test_a_local_ray_gives_the_same_numbers(inline_result, tmp_path) -> None:
    pytest.importorskip("ray", reason="ray is not installed (pip install 'ray[default]')")
    on_ray = rb.run_study(_small(), tmp_path, executor="ray", workers=2)
    assert on_ray.executor.startswith("ray")
    pd.testing.assert_frame_equal(_frame(on_ray), _frame(inline_result))


# --- resuming -------------------------------------------------------------------------
def test_an_interrupted_study_resumes_without_recomputing(inline_result, tmp_path) -> None:
    first = rb.run_study(_small(), tmp_path, workers=1, max_cases=4)
    assert (first.n_computed, first.complete) == (4, False)
    with open(tmp_path / "cases.jsonl", "a", encoding="utf-8") as fh:
        fh.write('{"controller": "pid", "experi')  # killed in the middle of a line
    seen = []
    second = rb.run_study(_small(), tmp_path, workers=1, on_case=seen.append)
    assert (second.n_computed, second.n_reused, second.complete) == (2, 4, True)
    assert {(r["controller"], r["point"]) for r in seen}.isdisjoint(
        {(r["controller"], r["point"]) for _, r in first.frame.iterrows()})
    pd.testing.assert_frame_equal(_frame(second), _frame(inline_result))
    lines = (tmp_path / "cases.jsonl").read_text().splitlines()
    assert len(lines) == 6 and all(json.loads(line) for line in lines)
    third = rb.run_study(_small(), tmp_path, workers=1)
    assert third.n_computed == 0 and third.complete


def test_a_different_study_in_the_same_folder_is_refused(inline_result) -> None:
    with pytest.raises(ValueError, match="holds a different study.*differ in: seed"):
        rb.run_study(_small(seed=1), inline_result.out, workers=1)
    with pytest.raises(ValueError, match="differ in: distribution"):
        rb.run_study(_small(distribution=STUDY_RANDOMIZATION.replace(payload_kg=(1, 2))),
                     inline_result.out, workers=1)


# --- failures -------------------------------------------------------------------------
class _Raises:
    name = "raises_test"

    def reset(self, **kw):
        self.k = 0

    def act(self, obs):
        self.k += 1
        if self.k == 50:
            raise RuntimeError("controller bug at step 50")
        return np.zeros(1, np.float32)


class _FullFill(_Raises):
    name = "fill_test"

    def act(self, obs):
        return np.ones(1, np.float32)


@pytest.fixture()
def test_controllers():
    controllers.register("raises_test", override=True)(_Raises)
    controllers.register("fill_test", override=True)(_FullFill)
    yield
    controllers.unregister("raises_test")
    controllers.unregister("fill_test")


def test_a_case_that_raises_is_recorded_and_the_others_complete(test_controllers,
                                                                tmp_path) -> None:
    study = _small(controllers=["raises_test", "pid"], fidelity="ideal")
    result = rb.run_study(study, tmp_path, workers=1)
    f = result.frame
    bad, good = f[f["controller"] == "raises_test"], f[f["controller"] == "pid"]
    assert (bad["status"] == "error").all() and len(bad) == 3
    assert bad["error"].str.contains("RuntimeError: controller bug at step 50").all()
    assert bad["ss_error_mm"].isna().all()
    assert (good["status"] == "ok").all() and len(good) == 3
    s = summarize(f).set_index("controller")
    assert s.loc["raises_test", "failure_rate"] == 1.0 and s.loc["pid", "failure_rate"] == 0


def test_a_plant_driven_out_of_its_range_is_terminated(test_controllers) -> None:
    soft = preset().replace(k=2000.0, Ps=600e3)  # its workspace reaches past 60 mm
    row = run_case(Case("fill_test", "step", 0, soft, LabConfig.ideal(), 0))
    assert row["status"] == "terminated", row["error"]
    assert "left its physical range" in row["error"]
    assert row["stiffness_n_per_mm"] == 2.0
    assert row["supply_kpa_gauge"] == pytest.approx(498.7)


def test_failures_are_classified() -> None:
    assert _status(SimulationError("non-finite")) == "diverged"
    assert _status(EpisodeTerminatedError("left the range at t = 1 s")) == "terminated"
    assert _status(RuntimeError("the env terminated the episode at t = 1 s")) == "error"
    assert _status(ValueError("bad gain")) == "error"


# --- statistics -----------------------------------------------------------------------
def test_summary_statistics_on_a_hand_made_frame() -> None:
    rows = [("a", "step", -1, "ok", 0.5, 9.0)]
    rows += [("a", "step", i, "ok", v, math.nan) for i, v in enumerate([1.0, 2.0, 3.0, 4.0])]
    rows += [("a", "step", 4, "terminated", math.nan, math.nan),
             ("b", "step", 0, "diverged", math.nan, math.nan),
             ("b", "step", 1, "error", math.nan, math.nan)]
    frame = pd.DataFrame(rows, columns=["controller", "experiment", "point", "status",
                                        "ss_error_mm", "max_error_mm"])
    s = summarize(frame).set_index("controller")
    a = s.loc["a"]
    assert (a["n"], a["n_ok"], a["n_terminated"], a["failure_rate"]) == (5, 4, 1, 0.2)
    assert a["ss_error_mm_nominal"] == 0.5  # the nominal plant is not a sample
    assert a["ss_error_mm_median"] == 2.5
    assert a["ss_error_mm_p95"] == pytest.approx(3.85)  # linear: 3 + 0.85 * (4 - 3)
    assert (a["ss_error_mm_worst"], a["ss_error_mm_worst_point"]) == (4.0, 3)
    assert math.isnan(a["max_error_mm_median"]) and a["max_error_mm_worst_point"] == -2
    b = s.loc["b"]
    assert (b["n_ok"], b["n_diverged"], b["n_error"], b["failure_rate"]) == (0, 1, 1, 1.0)
    assert math.isnan(b["ss_error_mm_median"])


# --- sweeps ---------------------------------------------------------------------------
def test_a_sweep_varies_one_parameter_and_keeps_the_rest_nominal(tmp_path) -> None:
    study = studies.sweep(["pid"], "payload_kg=0.45:1.35:3", experiments=["step"],
                         fidelity="ideal")
    result = rb.run_study(study, tmp_path, workers=1)
    f = result.frame
    assert f["payload_kg"].tolist() == pytest.approx([0.45, 0.9, 1.35])
    assert (f["stiffness_n_per_mm"] == 9.5).all() and (f["status"] == "ok").all()
    assert f["noise_seed"].nunique() == 1  # one noise realisation along the sweep
    paths = write_outputs(result)
    assert {p.name for p in paths} >= {"cases.csv", "summary.csv", "report.md",
                                       "sweep_payload_kg.png", "worst_step.png"}
    assert "Sweep of payload_kg" in (tmp_path / "report.md").read_text()


@pytest.mark.parametrize("name", list(QUANTITIES))
def test_every_sweep_quantity_sets_the_value_its_column_reads(name) -> None:
    study = studies.sweep(["pid"], f"{name}=1:5:3", experiments=["step"])
    for point, value in zip(study.points, [1.0, 3.0, 5.0], strict=True):
        params, lab, _ = study.plant(point)
        assert quantity_values(params, lab)[name] == pytest.approx(value, rel=1e-12)
        others = {k: v for k, v in quantity_values(params, lab).items() if k != name}
        nominal = quantity_values(preset(), LabConfig.lab())
        assert others == {k: v for k, v in nominal.items() if k != name}
    assert (study.point_name, study.point_label(1)) == (name, "3")


def test_a_supply_sweep_is_in_kpa_above_atmosphere() -> None:
    study = studies.sweep(["pid"], "supply_kpa_gauge=200:400:3", experiments=["step"])
    assert study.plant(0)[0].Ps == 200e3 + preset().Patm


def test_study_json_names_the_kind_and_the_relative_ranges(inline_result) -> None:
    meta = json.loads((inline_result.out / "study.json").read_text())
    settings = meta["settings"]
    assert settings["kind"] == "monte_carlo"
    assert settings["distribution"]["payload_kg"] == [0.45, 1.35]
    assert settings["distribution"]["stiffness_n_per_mm"] == {"relative": [0.8, 1.2]}
    assert meta["fingerprint"] == inline_result.study.fingerprint()


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("payload_kg", "must read NAME=LO:HI:N"),
        ("payload_kg=1:2", "must read NAME=LO:HI:N"),
        ("mass=1:2:3", "unknown sweep quantity 'mass'; valid: payload_kg, stiffness"),
        ("payload_kg=a:2:3", "must be numbers"),
        ("payload_kg=1:2:1", "must be >= 2"),
        ("payload_kg=2:1:3", "must be below HI"),
        ("payload_kg=0:1:3", "payload_kg = 0 is not possible"),
    ],
)
def test_a_bad_sweep_is_refused_in_one_line(text, match) -> None:
    with pytest.raises(ValueError, match=match) as info:
        studies.sweep(["pid"], text)
    assert "\n" not in str(info.value)


# --- the command line -----------------------------------------------------------------
def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser()
    p.add_argument("--controller", nargs="+")
    p.add_argument("--experiments", nargs="+")
    p.add_argument("--fidelity", default="lab")
    p.add_argument("--out")
    p.add_argument("--plots", action=argparse.BooleanOptionalAction, default=True)
    rc.add_arguments(p)
    return p


def test_pam_eval_parses_the_study_flags() -> None:
    from pam_gym.eval.cli import _parser as pam_eval_parser

    p = pam_eval_parser()  # pam-eval's parser carries rc.add_arguments' flags
    args = p.parse_args(["-c", "pid", "--robustness", "3", "--workers", "2"])
    assert rc.is_study(args) and args.robustness == "3" and args.workers == "2"  # text: rc.check
    assert not rc.is_study(p.parse_args(["-c", "pid"]))


def test_the_cli_runs_a_study_and_resumes_it(tmp_path, capsys) -> None:
    argv = ["--controller", "pid", "--robustness", "2", "--experiments", "step",
            "--fidelity", "ideal", "--workers", "1", "--out", str(tmp_path), "--no-plots"]
    assert rc.run(_parser().parse_args(argv), argv) == 0
    out = capsys.readouterr().out
    assert "computed 3 cases (0 reused)" in out and "cases/s" in out and "real-time" in out
    assert {p.name for p in tmp_path.iterdir()} >= {"study.json", "cases.jsonl", "cases.csv",
                                                    "summary.csv", "report.md"}
    assert rc.run(_parser().parse_args(argv), argv) == 0
    assert "computed 0 cases (3 reused)" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("extra", "match"),
    [
        (["--robustness", "0"], "number of samples .* must be an integer >= 1"),
        (["--sweep", "payload_kg:1:2"], "must read NAME=LO:HI:N"),
        (["--sweep", "volume=1:2:3"], "unknown sweep quantity 'volume'; valid: payload_kg"),
        (["--robustness", "2", "--workers", "0"], "--workers 0: must be >= 1"),
        (["--robustness", "2", "--executor", "spark"], "unknown executor 'spark'"),
        (["--robustness", "2", "--address", "auto"], "is for --executor ray"),
        (["--robustness", "2", "--sweep", "discharge_coefficient=0.5:0.6:2"], "two studies"),
        (["--robustness", "2", "--max-cases", "0"], "--max-cases 0: must be >= 1"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(extra, match, tmp_path, capsys) -> None:
    argv = ["--controller", "pid", "--out", str(tmp_path)] + extra
    assert rc.run(_parser().parse_args(argv)) == 2
    err = capsys.readouterr().err
    assert re.search(match, err) and err.count("\n") == 1, err
    assert not (tmp_path / "study.json").exists()  # nothing ran


def test_a_study_needs_an_out_folder(capsys) -> None:
    assert rc.run(_parser().parse_args(["--controller", "pid", "--robustness", "2"])) == 2
    assert "needs --out DIR" in capsys.readouterr().err


def test_ray_missing_is_a_clean_error(monkeypatch, tmp_path, capsys) -> None:
    monkeypatch.setattr(executors, "ray_available", lambda: False)
    with pytest.raises(ImportError, match='needs ray, which is not installed: pip install '
                       '"pam-gym\\[ray\\]"'):
        executors.make_executor("ray", 2)
    argv = ["--controller", "pid", "--robustness", "2", "--executor", "ray",
            "--out", str(tmp_path)]
    assert rc.run(_parser().parse_args(argv)) == 2
    assert 'pip install "pam-gym[ray]"' in capsys.readouterr().err


def test_resuming_after_the_code_changed_warns(inline_result, tmp_path) -> None:
    rb.run_study(_small(), tmp_path, workers=1, max_cases=1)
    meta = json.loads((tmp_path / "study.json").read_text())
    meta["code"] = "0" * 16  # as if the simulator had changed since
    (tmp_path / "study.json").write_text(json.dumps(meta))
    warned = []
    result = rb.run_study(_small(), tmp_path, workers=1, on_warning=warned.append)
    assert result.complete and len(warned) == 1
    assert "code changed since the study" in warned[0]
    assert study_folder.code_fingerprint() in warned[0]


def test_an_unwritable_out_folder_exits_2(tmp_path, capsys) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    argv = ["--controller", "pid", "--robustness", "2", "--out", str(blocker / "study")]
    assert rc.run(_parser().parse_args(argv)) == 2
    assert "cannot write to --out" in capsys.readouterr().err


def test_pam_eval_main_runs_a_study_and_writes_its_summary(tmp_path) -> None:
    from pam_gym.eval.cli import main

    argv = ["--controller", "pid", "--robustness", "1", "--experiments", "step",
            "--fidelity", "ideal", "--workers", "1", "--out", str(tmp_path), "--no-plots"]
    assert main(argv) == 0
    assert (tmp_path / "summary.csv").exists() and (tmp_path / "cases.csv").exists()
