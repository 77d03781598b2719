"""pam-tune: the search space from the gain declarations, the objective, the training set,
the Optuna study (determinism, resumption, Ctrl-C, parallel), the gains files and
``pam-eval --gains``. Budgets are tiny: 2 short references, a few trials."""

from __future__ import annotations

import json
import math
import sqlite3
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

optuna = pytest.importorskip("optuna")

from cli_run import exit_code  # noqa: E402

from pam_gym import controllers  # noqa: E402
from pam_gym.controllers.base import BaseController, gain  # noqa: E402
from pam_gym.eval import gains as gains_files  # noqa: E402
from pam_gym.eval import tune as tuning  # noqa: E402
from pam_gym.eval import tune_objective as obj  # noqa: E402
from pam_gym.eval.cli import main as pam_eval  # noqa: E402
from pam_gym.eval.suite import run_suite  # noqa: E402
from pam_gym.eval.tune_cli import main as pam_tune  # noqa: E402
from pam_gym.references import step  # noqa: E402

#: the tiny training set of these tests: 2 references (a sine, moves) of 2 s
SMALL = ["--references", "2", "--duration", "2"]


@pytest.fixture(scope="module")
def small_set() -> obj.TrainingSet:
    return obj.training_set("lab", references=2, duration_s=2.0)


_run = exit_code


def _completed(storage: str, name: str) -> int:
    study = optuna.load_study(study_name=name, storage=storage)
    return len(study.get_trials(states=(optuna.trial.TrialState.COMPLETE,)))


# --- the declarations -----------------------------------------------------------------
@pytest.mark.parametrize(("kwargs", "needle"), [
    ({"tune": (0.0, 1.0)}, "log-uniform range needs low > 0"),
    ({"tune": (5.0, 2.0)}, "low < high"),
    ({"tune": (2.0, 3.0)}, "must hold the default"),
    ({"tune": (1.0, math.inf)}, "finite"),
    ({"tune": (-1.0, 2.0), "log": False}, "constraint 'positive'"),
    ({"tune": "wide"}, "pair (low, high)"),
])
def test_a_bad_tuning_range_is_refused_where_it_is_declared(kwargs, needle) -> None:
    with pytest.raises(ValueError, match=None) as err:
        gain(1.0, "V/m", **kwargs)
    assert needle in str(err.value)


def test_a_switch_is_tuned_only_as_false_and_true() -> None:
    with pytest.raises(ValueError, match=r"\(False, True\)"):
        gain(True, "", "bool", tune=(0.0, 1.0))
    field = gain(True, "", "bool", tune=(False, True))
    assert field.metadata["tune"] == (False, True) and field.metadata["log"] is False


def test_the_search_space_is_the_declared_ranges_and_nothing_else() -> None:
    pid = tuning.search_space("pid")
    assert list(pid) == ["kp", "ki", "kd", "kv", "derivative_cutoff_hz"]
    assert (pid["kp"].low, pid["kp"].high, pid["kp"].log) == (100.0, 3e4, True)
    assert pid["kp"].default == 2400.0
    pismc = tuning.search_space("pismc")
    # G only scales kp and ki (eq 25), the switch square_lambda is structural
    assert "gain_v_per_m_s3" not in pismc and "square_lambda" not in pismc
    smc = tuning.search_space("smc")
    assert "reinit_on_jump" not in smc and "observer_position_std_m" not in smc
    for space in (pid, pismc, smc):
        for r in space.values():
            assert r.low <= r.default <= r.high


@dataclass(frozen=True)
class _UntunedGains:
    k: float = gain(1.0, "V/m", doc="a gain without a tuning range")


class _Untuned(BaseController):
    name = "untuned_p"
    Gains = _UntunedGains

    def _reset_state(self) -> None:
        pass

    def _control(self, m) -> float:
        return self.gains.k * -m.error_meas


@pytest.fixture
def untuned():
    controllers.register("untuned_p", override=True)(_Untuned)
    yield "untuned_p"
    controllers.unregister("untuned_p")


def test_a_controller_without_ranges_cannot_be_tuned_and_is_told_the_fix(untuned,
                                                                         capsys) -> None:
    with pytest.raises(ValueError, match=r"declares no tuning range.*tune=\(low, high\)"):
        tuning.search_space(untuned)
    code, _, err = _run(pam_tune, ["--controller", untuned, "--trials", "2", *SMALL], capsys)
    assert code == 2 and "tune=(low, high)" in err and len(err.strip().splitlines()) == 1


# --- the objective --------------------------------------------------------------------
def test_jumps_and_rests_of_a_step_reference() -> None:
    jumps, rests = obj.jumps_and_rests(step(0.010, 0.020, 1.0, 2.0))
    assert jumps == ((1.0, 1.0),)
    assert rests == ((0.5, 1.0), (1.5, 2.0))
    down, _ = obj.jumps_and_rests(step(0.020, 0.010, 1.0, 2.0))
    assert down == ((1.0, -1.0),)


def test_the_objective_of_a_hand_checked_trace() -> None:
    """A step from 10 to 20 mm at t = 1 s, sampled every 0.1 s: the max |e| after the
    0.5 s warm-up is 0.3 mm outside the 0.5 s after the jump and 0.5 mm of overshoot
    inside it (the approach from -10 mm does not count), so tracking = 0.5 mm; the
    steady state is the second half of each hold, [0.5, 1.0) and [1.5, 2.0): 0.3 mm
    (the 1 mm before the warm-up and the 0.4 mm at t = 2.0 s, the end, are outside it);
    three reversals in 2 s."""
    t = np.round(np.arange(21) * 0.1, 10)
    x_ref = np.where(t < 1.0 - 1e-9, 0.010, 0.020)
    e_mm = np.zeros(21)
    e_mm[2] = 1.0  # t = 0.2, before the warm-up
    e_mm[7] = -0.2  # t = 0.7, first hold
    e_mm[10:15] = [-10.0, -5.0, -1.0, 0.5, 0.1]  # after the jump: overshoot 0.5 at t = 1.3
    e_mm[18] = -0.3  # t = 1.8, second hold
    e_mm[20] = 0.4  # t = 2.0, the last sample: tracking only
    voltage = np.array([0.0, 1.0, -1.0, 1.0, 0.01, -1.0] + [-1.0] * 15)
    jumps, rests = obj.jumps_and_rests(step(0.010, 0.020, 1.0, 2.0))
    cost = obj.trace_cost(t, x_ref + e_mm * 1e-3, x_ref, voltage, jumps, rests)
    assert cost.tracking_mm == pytest.approx(0.5, abs=1e-12)
    assert cost.ss_mm == pytest.approx(0.3, abs=1e-12)
    assert cost.reversals_per_s == pytest.approx(1.5)  # 1 -> -1 -> 1 -> (0.01 dropped) -> -1
    assert cost.cost_mm == pytest.approx(0.5 + 0.3 + obj.REVERSAL_WEIGHT_MM_S * 1.5)


def test_a_failed_rig_costs_the_penalty_and_the_study_goes_on(small_set) -> None:
    # a derivative cut-off above the 500 Hz Nyquist rate: every reset fails
    cost = tuning.evaluate_gains("pid", {"derivative_cutoff_hz": 600.0}, small_set)
    assert cost.failed == cost.rigs == 2
    assert cost.objective_mm == obj.FAILED_RIG_MM
    assert math.isnan(cost.tracking_mm)
    assert obj.rig_cost(RuntimeError("terminated"), small_set.cases[0]).cost_mm == (
        obj.FAILED_RIG_MM)


# --- the training set -----------------------------------------------------------------
def test_the_training_set_is_fixed_by_its_seed_and_takes_the_kinds_in_turn() -> None:
    a = obj.training_set("lab", references=8, duration_s=3.0)
    b = obj.training_set("lab", references=8, duration_s=3.0)
    assert [c.experiment.title for c in a.cases] == [f"random_{k}" for k in obj.KINDS] * 2
    for ca, cb in zip(a.cases, b.cases, strict=True):
        ref_a, ref_b = ca.experiment.reference_id, cb.experiment.reference_id
        assert np.array_equal(ref_a.coefs, ref_b.coefs) and ca.seed == cb.seed
    other = obj.training_set("lab", references=8, duration_s=3.0, data_seed=1)
    assert not np.array_equal(other.cases[0].experiment.reference_id.sines,
                              a.cases[0].experiment.reference_id.sines)
    assert all(2**62 <= c.seed < 2**63 for c in a.cases)
    assert len({c.seed for c in a.cases}) == len(a.cases)


def test_randomized_plants_are_the_same_in_every_draw_and_differ_from_each_other() -> None:
    a = obj.training_set("lab", randomize=True, references=2, duration_s=2.0, plants=3)
    b = obj.training_set("lab", randomize=True, references=2, duration_s=2.0, plants=3)
    assert len(a.cases) == 6
    assert [c.params for c in a.cases] == [c.params for c in b.cases]
    assert len({c.params.M for c in a.cases[:3]}) == 3  # three payloads
    assert a.cases[0].params == a.cases[3].params  # plant j is the same for every reference
    with pytest.raises(ValueError, match="randomize"):
        obj.training_set("lab", plants=3)


# --- the study ------------------------------------------------------------------------
def test_same_seed_same_trials_and_best_gains(small_set) -> None:
    a = tuning.tune("pid", small_set, 4, sampler_seed=3)
    b = tuning.tune("pid", small_set, 4, sampler_seed=3)
    assert a.gains == b.gains and a.best.objective_mm == b.best.objective_mm
    assert a.completed == 4 and a.default is not None
    assert a.best.objective_mm <= a.default.objective_mm  # the defaults are trial 0
    c = tuning.tune("pid", small_set, 4, sampler_seed=4)
    assert c.gains != a.gains or c.best_trial == 0


def test_the_first_trial_is_the_registered_defaults(small_set) -> None:
    result = tuning.tune("pismc", small_set, 1)
    assert result.best_trial == 0
    assert result.gains == {k: r.default for k, r in result.space.items()}
    direct = tuning.evaluate_gains("pismc", {}, small_set)
    assert result.best.objective_mm == direct.objective_mm


def test_a_rerun_resumes_the_study_up_to_the_budget(tmp_path, capsys) -> None:
    storage = f"sqlite:///{tmp_path / 'tune.db'}"
    argv = ["--controller", "pid", *SMALL, "--storage", storage]
    code, out, _ = _run(pam_tune, [*argv, "--trials", "3"], capsys)
    assert code == 0 and "3 completed trials" in out
    assert _completed(storage, "pid-lab") == 3
    code, out, _ = _run(pam_tune, [*argv, "--trials", "5"], capsys)
    assert code == 0 and "5 completed trials" in out and "for 2 trials" in out
    assert _completed(storage, "pid-lab") == 5
    code, out, _ = _run(pam_tune, [*argv, "--trials", "5"], capsys)  # nothing left to run
    assert code == 0 and _completed(storage, "pid-lab") == 5


def test_a_study_of_other_settings_is_refused(tmp_path, capsys) -> None:
    storage = f"sqlite:///{tmp_path / 'tune.db'}"
    base = ["--trials", "1", *SMALL, "--storage", storage, "--study-name", "s"]
    assert _run(pam_tune, ["--controller", "pid", *base], capsys)[0] == 0
    code, _, err = _run(pam_tune, ["--controller", "smc", *base], capsys)
    assert code == 2 and "controller 'pid' there, 'smc' here" in err
    code, _, err = _run(pam_tune, ["--controller", "pid", *base, "--data-seed", "7"], capsys)
    assert code == 2 and "data_seed 0 there, 7 here" in err


def test_ctrl_c_keeps_the_completed_trials_and_a_rerun_goes_on(tmp_path, small_set,
                                                              monkeypatch) -> None:
    storage = f"sqlite:///{tmp_path / 'tune.db'}"
    real = tuning.evaluate_gains
    calls = []

    def interrupted_at_the_third(*args, **kwargs):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    monkeypatch.setattr(tuning, "evaluate_gains", interrupted_at_the_third)
    with pytest.raises(KeyboardInterrupt):
        tuning.tune("pid", small_set, 5, storage=storage)
    assert _completed(storage, "pid-lab") == 2
    monkeypatch.setattr(tuning, "evaluate_gains", real)
    result = tuning.tune("pid", small_set, 5, storage=storage)
    assert result.completed == 5 and result.ran == 3


def test_parallel_jobs_share_one_storage_and_the_budget(tmp_path, capsys) -> None:
    storage = f"sqlite:///{tmp_path / 'tune.db'}"
    code, out, err = _run(pam_tune, ["--controller", "pid", "--trials", "4", *SMALL,
                                     "--storage", storage, "--jobs", "2"], capsys)
    assert code == 0, err
    assert "4 completed trials" in out
    assert _completed(storage, "pid-lab") == 4


# --- bad input ------------------------------------------------------------------------
@pytest.mark.parametrize(("argv", "needle"), [
    (["--controller", "nope", "--trials", "2"], "unknown controller 'nope'"),
    (["--controller", "pid", "--trials", "0"], "--trials: must be >= 1"),
    (["--controller", "pid", "--trials", "2", "--plants", "3"], "--plants 3 needs --randomize"),
    (["--controller", "pid", "--trials", "2", "--jobs", "2"], "--jobs 2 needs --storage"),
    (["--controller", "pid", "--trials", "2", "--study-name", "x"], "--study-name needs"),
    (["--controller", "pid", "--trials", "2", "--duration", "0.5"], "must be >= 1 s"),
    (["--controller", "pid", "--trials", "2", "--fidelity", "moon"], "invalid choice"),
    (["--controller", "pid", "--trials", "2", "--params", "nope"], "--params nope"),
    (["--controller", "pid", "--trials", "2", "--storage", "tune.db"], "not a storage URL"),
    (["--controller", "pid", "--trials", "2", "--out", "x.txt"], "ends in .json"),
])
def test_bad_arguments_exit_2_with_one_line(argv, needle, capsys) -> None:
    code, out, err = _run(pam_tune, argv, capsys)
    assert code == 2 and out == ""
    assert needle in err and len(err.strip().splitlines()) == 1


def test_a_sqlite_file_of_something_else_is_left_alone(tmp_path, capsys) -> None:
    db = tmp_path / "mine.db"
    con = sqlite3.connect(db)
    con.execute("CREATE TABLE notes (text)")
    con.commit()
    con.close()
    before = db.read_bytes()
    code, _, err = _run(pam_tune, ["--controller", "pid", "--trials", "1", *SMALL,
                                   "--storage", f"sqlite:///{db}"], capsys)
    assert code == 2 and "no Optuna tables" in err
    assert db.read_bytes() == before
    text = tmp_path / "text.db"
    text.write_text("not a database")
    code, _, err = _run(pam_tune, ["--controller", "pid", "--trials", "1", *SMALL,
                                   "--storage", f"sqlite:///{text}"], capsys)
    assert code == 2 and "not a SQLite database" in err
    assert text.read_text() == "not a database"


def test_out_never_replaces_a_file_pam_tune_did_not_write(tmp_path, capsys) -> None:
    other = tmp_path / "notes.json"
    other.write_text('{"mine": 1}\n')
    code, _, err = _run(pam_tune, ["--controller", "pid", "--trials", "1", *SMALL,
                                   "--out", str(other)], capsys)
    assert code == 2 and "not a gains file" in err
    assert other.read_text() == '{"mine": 1}\n'
    pid = tmp_path / "pid.json"
    assert _run(pam_tune, ["--controller", "pid", "--trials", "1", *SMALL, "--out",
                           str(pid)], capsys)[0] == 0
    code, _, err = _run(pam_tune, ["--controller", "smc", "--trials", "1", *SMALL,
                                   "--out", str(pid)], capsys)
    assert code == 2 and "holds the gains of 'pid'" in err
    assert json.loads(pid.read_text())["controller"] == "pid"


# --- gains files and pam-eval --gains ---------------------------------------------------
@pytest.fixture(scope="module")
def pid_gains_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("gains") / "pid.json"
    code = pam_tune(["--controller", "pid", "--trials", "3", *SMALL, "--seed", "1",
                     "--out", str(path)])
    assert code == 0
    return path


def test_a_gains_file_records_how_it_was_made(pid_gains_file) -> None:
    record = json.loads(pid_gains_file.read_text())
    assert record["format"] == gains_files.FORMAT and record["controller"] == "pid"
    assert record["trials"] == record["budget"]["trials"] == 3
    assert record["fidelity"] == "lab" and record["randomize"] is False
    assert record["seeds"] == {"sampler": 1, "data": 0}
    assert record["command"].startswith("pam-tune --controller pid --trials 3")
    assert record["pam_gym_version"] and record["objective"]["version"] == 1
    assert set(record["gains"]) == set(tuning.search_space("pid"))


def test_pam_eval_with_a_gains_file_equals_the_gains_in_python(pid_gains_file, tmp_path,
                                                               capsys) -> None:
    record = json.loads(pid_gains_file.read_text())
    record["gains"] = {**record["gains"], "kp": 3000.0, "kd": 30.0}  # not the defaults
    path = gains_files.write_gains(tmp_path / "pid.json", record)
    gains = gains_files.read_gains(str(path), "pid").gains
    out = tmp_path / "eval"
    code, _, err = _run(pam_eval, ["--controller", "pid", "--gains", str(path),
                                   "--experiments", "step", "sine_1hz", "--no-plots",
                                   "--out", str(out)], capsys)
    assert code == 0, err
    from_cli = pd.read_csv(out / "results.csv")
    in_python = run_suite(["pid"], ["step", "sine_1hz"], 1,
                          controller_overrides={"pid": gains}, keep_traces=False).frame
    default = run_suite(["pid"], ["step", "sine_1hz"], 1, keep_traces=False).frame
    for col in ("max_error_mm", "ss_error_mm", "rmse_mm", "valve_reversals_per_s"):
        np.testing.assert_array_equal(from_cli[col].to_numpy(), in_python[col].to_numpy())
    assert not np.array_equal(from_cli["rmse_mm"].to_numpy(), default["rmse_mm"].to_numpy())


def test_pam_eval_refuses_a_gains_file_of_another_controller(pid_gains_file, capsys) -> None:
    code, _, err = _run(pam_eval, ["--controller", "smc", "--gains", str(pid_gains_file),
                                   "--experiments", "step"], capsys)
    assert code == 2 and "is for controller 'pid', not among --controller smc" in err
    with pytest.raises(ValueError, match="for controller 'pid', not 'smc'"):
        gains_files.read_gains(str(pid_gains_file), "smc")


@pytest.mark.parametrize(("gains", "needle"), [
    ("lab/nope", "no shipped gains file"),
    ("missing.json", "no such gains file"),
])
def test_pam_eval_refuses_a_missing_gains_file(gains, needle, capsys) -> None:
    code, _, err = _run(pam_eval, ["--controller", "pid", "--gains", gains], capsys)
    assert code == 2 and needle in err


#: How closely a shipped file's objective is reproduced on another machine. On one machine
#: it is the same bit for bit; across CPUs the SMC's observer gain (scipy's
#: solve_discrete_are, i.e. LAPACK, whose kernels are chosen per CPU) differs in its last
#: bits, and the sliding law carries that into the objective: lab/smc, written on the
#: machine that tuned it, came out 6.7e-9 relative away on an AMD EPYC (2026-12-21).
REPRODUCED_REL = 1e-6


def test_the_shipped_gains_load_by_name_and_reproduce_their_objective() -> None:
    names = gains_files.shipped_names()
    assert names, "no shipped gains files in pam_gym/eval/tuned/"
    for name in names:
        g = gains_files.read_gains(name)
        fidelity = name.split("/")[0].removesuffix("-randomized")
        assert g.controller == name.split("/")[1]
        assert g.record["fidelity"] == fidelity
        assert g.record["randomize"] == name.split("/")[0].endswith("-randomized")
        assert g.record["command"].startswith(f"pam-tune --controller {g.controller} ")
        controllers.make(g.controller, **g.gains)
        ts = obj.training_set(**g.record["training_set"])
        again = tuning.evaluate_gains(g.controller, g.gains, ts)
        assert again.objective_mm == pytest.approx(g.record["objective_mm"],
                                                 rel=REPRODUCED_REL), name


def test_the_tuning_page_shows_the_shipped_files() -> None:
    page = (Path(__file__).resolve().parent.parent / "docs" / "tuning.md").read_text()
    assert gains_files.summary_table() in page
    for name in gains_files.shipped_names():
        assert gains_files.read_gains(name).record["command"] in page, name


def test_the_objective_per_kind_adds_up_to_the_objective() -> None:
    g = gains_files.read_gains("lab/pid")
    ts = obj.training_set(**g.record["training_set"])
    kinds = tuning.costs_by_kind("pid", g.gains, ts)
    assert list(kinds) == [f"random_{k}" for k in obj.KINDS]
    assert all(c.rigs == 4 for c in kinds.values())  # 16 references, 4 of each kind
    mean = sum(c.objective_mm for c in kinds.values()) / 4
    assert mean == pytest.approx(g.record["objective_mm"], rel=1e-12)
    table = gains_files.kind_table("lab/pid")
    assert table.count("\n") == 5 and "random_steps" in table


def test_a_robustness_study_runs_and_records_the_gains_of_a_gains_file(tmp_path) -> None:
    import json as _json

    from pam_gym.eval.cli import main as pam_eval
    from pam_gym.eval.gains import read_gains

    out = tmp_path / "study"
    code = pam_eval(["--controller", "pid", "--gains", "lab/pid", "--robustness", "2",
                     "--experiments", "step", "--out", str(out), "--no-progress"])
    assert code == 0
    spec = _json.dumps(_json.loads((out / "study.json").read_text()))
    for value in read_gains("lab/pid", "pid").gains.values():
        assert repr(value) in spec or str(value) in spec
