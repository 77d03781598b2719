"""A study and its output folder under careless and hostile use (the study side of issue
9): sizes capped and cases made lazily, model content in the fingerprint, failed cases
retried, one writer per folder, an unreachable Ray address, and a folder's files that
are not what this code wrote, each reported in one line instead of a traceback."""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
import tracemalloc
import zipfile
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from pam_gym import controllers
from pam_gym.eval import executors, studies
from pam_gym.eval import robustness as rb
from pam_gym.eval import robustness_cli as rc
from pam_gym.eval.executors import Executor, LostCase
from pam_gym.eval.folder_owner import (
    LOCK_FILE,
    MARKER_FILE,
    OWNER_FILE,
    FolderBusyError,
    own_folder,
)
from pam_gym.eval.studies import MAX_POINTS, SweepGrid, monte_carlo
from pam_gym.eval.study_folder import CASES_FILE

REPO = Path(__file__).resolve().parents[1]


def _small(n: int = 1, **kw) -> studies.MonteCarloStudy:
    """pid on the step, ideal rig: n samples + the nominal plant, ~0.2 s a case."""
    kw.setdefault("experiments", ["step"])
    kw.setdefault("fidelity", "ideal")
    return monte_carlo(kw.pop("controllers", ["pid"]), n, **kw)


def _frame(result: rb.StudyResult) -> pd.DataFrame:
    return result.frame.drop(columns=["wall_s"])  # the only column that varies


def _parser() -> argparse.ArgumentParser:
    from pam_gym.eval.cli import _parser as pam_eval_parser

    return pam_eval_parser()


def _pam_eval(argv: list[str]) -> int:
    """pam-eval's exit status, whether it returns it or exits with it."""
    from pam_gym.eval.cli import main

    try:
        return main(argv)
    except SystemExit as stop:
        return stop.code


class _Recorder(Executor):
    """Takes the cases run_study hands out and computes none (a set-up measurement)."""

    def __init__(self) -> None:
        self.taken: list = []

    def map_unordered(self, fn, items):
        for i, item in enumerate(items):
            self.taken.append(item)
            yield i, LostCase("not run: the test measures the set-up")


# --- 2: size ---------------------------------------------------------------------------
def _setup(n: int, out: Path, measure_memory: bool) -> tuple[float, int, _Recorder]:
    if measure_memory:
        tracemalloc.start()
    start = time.process_time()
    study = studies.sweep(["pid"], f"payload_kg=0.5:1.0:{n}", experiments=["step"])
    ex = _Recorder()
    result = rb.run_study(study, out, executor=ex, max_cases=1)
    cpu = time.process_time() - start
    peak = tracemalloc.get_traced_memory()[1] if measure_memory else 0
    if measure_memory:
        tracemalloc.stop()
    assert result.n_total == n and len(ex.taken) == 1 and len(result.lost) == 1
    return cpu, peak, ex


def test_a_sweep_of_the_capped_size_sets_up_in_little_cpu_and_memory(tmp_path) -> None:
    """It grew to 24 GB at 10^9 points, and set-up time grew as N^2 (2.7 s at N = 4000):
    every case, with its plant, was listed first, and each plant rebuilt the grid."""
    cpu, _, ex = _setup(MAX_POINTS, tmp_path / "cpu", measure_memory=False)
    _, peak, _ = _setup(MAX_POINTS, tmp_path / "mem", measure_memory=True)
    assert cpu < 0.5, f"{cpu:.2f} s of CPU to set up a {MAX_POINTS}-point sweep"
    assert peak < 2e6, f"{peak / 1e6:.1f} MB to set up a {MAX_POINTS}-point sweep"
    batch = ex.taken[0]  # the executor is handed batches of cases
    assert len(batch) == 1 and batch[0].point == 0 and batch[0].params.M == 0.5
    meta = json.loads((tmp_path / "cpu" / "study.json").read_text())
    assert meta["settings"]["sweep"] == {"name": "payload_kg", "low": 0.5, "high": 1.0,
                                         "n": MAX_POINTS}  # not 10^5 values


def test_one_point_more_than_the_cap_is_refused_naming_the_cap(tmp_path, capsys) -> None:
    text = f"payload_kg=0.5:1.0:{MAX_POINTS + 1}"
    with pytest.raises(ValueError, match=f"above the cap of {MAX_POINTS} points"):
        studies.parse_sweep(text)
    with pytest.raises(ValueError, match=f"above the cap of {MAX_POINTS} points"):
        studies.sweep(["pid"], SweepGrid("payload_kg", 0.5, 1.0, MAX_POINTS + 1))
    with pytest.raises(ValueError, match=f"above the cap of {MAX_POINTS}"):
        monte_carlo(["pid"], MAX_POINTS + 1)
    argv = ["--controller", "pid", "--experiments", "step", "--workers", "1", "--sweep",
            "payload_kg=0.5:1.0:1000000000", "--max-cases", "1", "--out", str(tmp_path)]
    assert _pam_eval(argv) == 2
    err = capsys.readouterr().err
    assert f"cap of {MAX_POINTS} points" in err and err.count("\n") == 1, err
    assert not (tmp_path / "study.json").exists()


@pytest.mark.parametrize(("low", "high", "n"), [(0.45, 3.0, 12), (0.655, 2.62, 8),
                                                (1e-3, 7.0, 997), (0.1, 0.3, 3)])
def test_a_grid_value_is_numpys_linspace_bit_for_bit(low, high, n) -> None:
    grid = SweepGrid("payload_kg", low, high, n)
    expected = np.linspace(low, high, n)
    assert [grid.value(i) for i in range(n)] == expected.tolist()
    with pytest.raises(IndexError):
        grid.value(n)


def test_a_resumed_study_does_not_remake_the_plants_of_finished_points() -> None:
    study = _small(n=3)
    done = {c.key for c in study.cases() if c.point < 1}
    made = []
    original = type(study).plant

    def counting(self, point):
        made.append(point)
        return original(self, point)

    type(study).plant = counting
    try:
        rest = list(study.cases(skip=done))
    finally:
        type(study).plant = original
    assert [c.point for c in rest] == [1, 2] and made == [1, 2]


# --- 6: duplicates ----------------------------------------------------------------------
@pytest.mark.parametrize(("make", "what"), [
    (lambda: monte_carlo(["pid"], 1, experiments=["step", "step"]), "experiment 'step'"),
    (lambda: monte_carlo(["pid", "pid"], 1, experiments=["step"]), "controller 'pid'"),
    (lambda: studies.sweep(["pid"], "payload_kg=0.5:1:3", experiments=["step", "step"]),
     "experiment 'step'"),
])
def test_a_study_refuses_a_controller_or_experiment_given_twice(make, what) -> None:
    """`--experiments step step` double-counted: a 1-sample study said n = 2, INCOMPLETE."""
    with pytest.raises(ValueError, match=f"{what} given twice"):
        make()


# --- 3: model content --------------------------------------------------------------------
class _FileGain:
    """A controller whose action comes from a file (a stand-in for a trained model)."""

    name = "file_gain_test"

    def __init__(self, model_path: str) -> None:
        self.gain = float(Path(model_path).read_text())

    def reset(self, **kw) -> None:
        pass

    def act(self, obs):
        return np.full(1, self.gain, np.float32)


class _Flaky:
    """Raises while ``broken`` is set: an `error` whose cause can be fixed."""

    name = "flaky_test"
    broken = True

    def reset(self, **kw) -> None:
        if _Flaky.broken:
            raise RuntimeError("controller bug (fixed later)")

    def act(self, obs):
        return np.zeros(1, np.float32)


@pytest.fixture()
def test_controllers():
    controllers.register("file_gain_test", override=True)(_FileGain)
    controllers.register("flaky_test", override=True)(_Flaky)
    _Flaky.broken = True
    yield
    controllers.unregister("file_gain_test")
    controllers.unregister("flaky_test")


def test_a_model_replaced_at_the_same_path_is_a_different_study(test_controllers,
                                                                tmp_path) -> None:
    """The fingerprint held the model's path only: a replaced model reused the old
    model's numbers ("computed 0 cases (2 reused)", 0.063 mm instead of 0.549)."""
    model = tmp_path / "model.txt"
    model.write_text("0.2")
    ov = {"file_gain_test": {"model_path": str(model)}}
    first = rb.run_study(_small(controllers=["file_gain_test"], controller_overrides=ov),
                         tmp_path / "out", workers=1)
    assert first.complete and first.n_computed == 2
    again = rb.run_study(_small(controllers=["file_gain_test"], controller_overrides=ov),
                         tmp_path / "out", workers=1)
    assert (again.n_computed, again.n_reused) == (0, 2)  # the same content: the same study
    model.write_text("0.6")
    with pytest.raises(ValueError, match=r"holds a different study .* they differ in: "
                       r"models\.file_gain_test\.model \(.* -> .*\); pass another --out"):
        rb.run_study(_small(controllers=["file_gain_test"], controller_overrides=ov),
                     tmp_path / "out", workers=1)
    fresh = rb.run_study(_small(controllers=["file_gain_test"], controller_overrides=ov),
                         tmp_path / "new", workers=1)
    assert not np.allclose(fresh.frame["mean_abs_voltage_v"],
                           first.frame["mean_abs_voltage_v"])


def test_a_policy_study_hashes_the_zip_and_statistics_it_loads(tmp_path) -> None:
    from pam_gym.baselines import POLICIES_DIR

    run = tmp_path / "ppo_run"
    run.mkdir()
    for f in ("model.zip", "model_card.json", "vecnormalize.pkl"):
        (run / f).write_bytes((POLICIES_DIR / "ppo" / f).read_bytes())

    def study():
        return _small(controllers=["ppo"], controller_overrides={"ppo": {
            "model_path": str(run)}})

    base = study()
    digests = base.models["ppo"]
    assert set(digests) == {"model", "vecnormalize", "policy_hz"}
    assert base.settings()["models"]["ppo"] == digests
    shipped = _small(controllers=["ppo"]).models["ppo"]  # no model_path: the shipped one
    assert shipped == digests  # same bytes, same digests
    with zipfile.ZipFile(run / "model.zip", "a") as z:  # still a valid PPO zip
        z.writestr("retrained.txt", "new weights")
    assert study().models["ppo"]["model"] != digests["model"]
    assert study().fingerprint() != base.fingerprint()
    changed = study()
    (run / "vecnormalize.pkl").write_bytes((run / "vecnormalize.pkl").read_bytes() + b"\0")
    assert study().models["ppo"]["vecnormalize"] != changed.models["ppo"]["vecnormalize"]
    assert _small().settings().get("models") is None  # no model, nothing added


# --- 4: failed cases ---------------------------------------------------------------------
def test_failed_cases_are_recomputed_on_rerun_and_the_output_says_so(
        test_controllers, tmp_path, capsys) -> None:
    argv = ["--controller", "flaky_test", "--robustness", "1", "--experiments", "step",
            "--fidelity", "ideal", "--workers", "1", "--out", str(tmp_path), "--no-plots"]
    assert rc.run(_parser().parse_args(argv), argv) == 1  # error cases: exit 1
    out = capsys.readouterr().out
    assert "failed cases: 2 error" in out
    _Flaky.broken = False  # the cause is fixed
    assert rc.run(_parser().parse_args(argv), argv) == 0
    out = capsys.readouterr().out
    assert "recomputing 2 failed cases (status error" in out
    assert "RuntimeError: controller bug (fixed later)" in out
    assert "computed 2 cases (0 reused, 2 failed before)" in out
    frame = pd.read_csv(tmp_path / "cases.csv")
    assert (frame["status"] == "ok").all() and len(frame) == 2
    assert rc.run(_parser().parse_args(argv), argv) == 0
    assert "computed 0 cases (2 reused)" in capsys.readouterr().out


def test_plant_failures_are_results_and_are_not_recomputed(tmp_path) -> None:
    first = rb.run_study(_small(), tmp_path, workers=1)
    lines = (tmp_path / CASES_FILE).read_text().splitlines()
    rows = [json.loads(x) for x in lines]
    rows[0]["status"], rows[0]["error"] = "terminated", "left its physical range"
    (tmp_path / CASES_FILE).write_text("".join(json.dumps(r) + "\n" for r in rows))
    again = rb.run_study(_small(), tmp_path, workers=1)
    assert (again.n_computed, again.n_retried) == (0, 0)
    assert sorted(again.frame["status"]) == ["ok", "terminated"] and first.complete


# --- 11 and 10: what the folder holds -----------------------------------------------------
@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> rb.StudyResult:
    """A complete 2-sample study, computed without interruption."""
    return rb.run_study(_small(n=2), tmp_path_factory.mktemp("reference"), workers=1)


@pytest.mark.parametrize(("bad", "problem"), [
    ("garbage", r"line 2: not JSON \(Expecting value: line 1 column 1 \(char 0\)\)"),
    ("{}", "line 2: missing columns controller, experiment, point, ..."),
    ("[1,2,3]", "line 2: a JSON list, not an object"),
    ("NaN", "line 2: a JSON float, not an object"),
    ("weird", "line 2: status 'weird' is not one of ok, terminated, diverged, error"),
    ("point", "line 2: column point = 1.5 is not an integer"),
    ("missing", "line 2: missing column ss_error_mm"),
    (b"\xff\xfe", "line 2: not UTF-8 text"),
])
def test_a_line_that_is_not_a_case_is_reported_with_its_number_and_recomputed(
        reference, tmp_path, bad, problem) -> None:
    """A garbage line gave only "Expecting value: line 1 column 1 (char 0)" (no file, no
    line) and the study could not resume; {} and [1,2,3] gave tracebacks; a status
    "weird" was counted as a failure in no category."""
    rb.run_study(_small(n=2), tmp_path, workers=1)
    path = tmp_path / CASES_FILE
    lines = path.read_bytes().splitlines(keepends=True)
    row = json.loads(lines[1])
    edit = {"weird": {**row, "status": "weird"}, "point": {**row, "point": 1.5},
            "missing": {k: v for k, v in row.items() if k != "ss_error_mm"}}
    if isinstance(bad, bytes):
        lines[1] = bad + b"\n"
    else:
        lines[1] = (json.dumps(edit[bad]) if bad in edit else bad).encode() + b"\n"
    path.write_bytes(b"".join(lines))
    warned: list[str] = []
    result = rb.run_study(_small(n=2), tmp_path, workers=1, on_warning=warned.append)
    assert len(warned) == 1 and "\n" not in warned[0]
    assert warned[0].startswith(f"{path}: skipped 1 line that is not a case (")
    assert re.search(problem, warned[0]), warned[0]
    assert "computed again" in warned[0]
    assert (result.n_computed, result.n_reused, result.complete) == (1, 2, True)
    pd.testing.assert_frame_equal(_frame(result), _frame(reference))


def test_many_bad_lines_are_summarised_in_one_warning(reference, tmp_path) -> None:
    rb.run_study(_small(n=2), tmp_path, workers=1)
    path = tmp_path / CASES_FILE
    path.write_text(path.read_text() + "x\n" * 7)
    warned: list[str] = []
    result = rb.run_study(_small(n=2), tmp_path, workers=1, on_warning=warned.append)
    assert len(warned) == 1 and "skipped 7 lines that are not cases" in warned[0]
    assert "line 4:" in warned[0] and "line 8:" in warned[0] and "line 9:" not in warned[0]
    assert "and 2 more" in warned[0]
    assert result.n_computed == 0 and result.complete


def test_a_later_bad_line_for_a_case_has_it_recomputed(reference, tmp_path) -> None:
    rb.run_study(_small(n=2), tmp_path, workers=1)
    path = tmp_path / CASES_FILE
    row = json.loads(path.read_text().splitlines()[0])
    with open(path, "a") as fh:  # hand-appended: the last line of a case wins
        fh.write(json.dumps({**row, "status": "weird"}) + "\n")
    result = rb.run_study(_small(n=2), tmp_path, workers=1, on_warning=lambda m: None)
    assert result.n_computed == 1 and result.complete
    pd.testing.assert_frame_equal(_frame(result), _frame(reference))


@pytest.mark.parametrize("content", ["[1, 2]", "not json", '{"fingerprint": 3}'])
def test_a_study_json_that_is_not_a_study_is_one_line(tmp_path, content, capsys) -> None:
    (tmp_path / "study.json").write_text(content)
    argv = ["--controller", "pid", "--robustness", "1", "--experiments", "step",
            "--workers", "1", "--out", str(tmp_path), "--no-plots"]
    assert rc.run(_parser().parse_args(argv), argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("pam-eval: error: --out") and err.count("\n") == 1, err


def _as_nobody():
    """Run as the unprivileged user `nobody` (uid 65534) while the block runs, when this
    process is root (root writes into read-only folders)."""
    from contextlib import contextmanager

    @contextmanager
    def block():
        if os.geteuid() != 0:
            yield
            return
        os.seteuid(65534)
        try:
            yield
        finally:
            os.seteuid(0)

    return block()


def test_a_read_only_out_folder_is_one_line_not_a_traceback(capsys) -> None:
    """An existing read-only --out gave a PermissionError traceback."""
    base = Path(tempfile.mkdtemp(prefix="pam-gym-ro-"))
    try:
        base.chmod(0o755)
        out = base / "study"
        out.mkdir()
        out.chmod(0o555)
        argv = ["--controller", "pid", "--robustness", "1", "--experiments", "step",
                "--workers", "1", "--out", str(out), "--no-plots"]
        with _as_nobody():
            code = rc.run(_parser().parse_args(argv), argv)
            with pytest.raises(ValueError, match="cannot write to --out .*Permission "
                               "denied"):
                rb.run_study(_small(), out, workers=1)
        err = capsys.readouterr().err
        assert code == 2 and "cannot write to --out" in err and "Permission denied" in err
        assert err.count("\n") == 1, err
        assert list(out.iterdir()) == []
    finally:
        (base / "study").chmod(0o755)
        for f in (base / "study").iterdir():
            f.unlink()
        (base / "study").rmdir()
        base.rmdir()


# --- 5: one writer per folder --------------------------------------------------------------
_HOLDER = """
import sys, time
from pam_gym.eval.folder_owner import own_folder
with own_folder(sys.argv[1], "study", command="pam-eval --the-holder"):
    print("held", flush=True)
    time.sleep(120)
"""


def test_a_second_writer_is_refused_naming_the_holder_until_it_is_killed(tmp_path) -> None:
    """Two pam-eval runs with one --out mixed their files; two identical studies
    computed every case twice into one cases.jsonl."""
    holder = subprocess.Popen([sys.executable, "-c", _HOLDER, str(tmp_path)],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline() == "held\n"
        with pytest.raises(FolderBusyError) as info:
            rb.run_study(_small(), tmp_path, workers=1)
        msg = str(info.value)
        assert f"pid {holder.pid} on {socket.gethostname()}" in msg
        assert "pam-eval --the-holder" in msg and "started 20" in msg
        assert "pass another --out" in msg and "\n" not in msg
        assert not (tmp_path / "study.json").exists()  # refused before anything
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    assert (tmp_path / OWNER_FILE).exists()  # the killed holder's note stays behind...
    result = rb.run_study(_small(), tmp_path, workers=1)  # ...and does not block
    assert result.complete
    assert not (tmp_path / OWNER_FILE).exists()  # released: its own note removed
    assert (tmp_path / LOCK_FILE).exists()


def test_the_folder_is_released_after_an_error_and_after_ctrl_c(tmp_path) -> None:
    def boom(row):
        raise RuntimeError("a callback bug")

    with pytest.raises(RuntimeError, match="a callback bug"):
        rb.run_study(_small(), tmp_path, workers=1, on_case=boom)

    def ctrl_c(row):
        raise KeyboardInterrupt

    result = rb.run_study(_small(), tmp_path, workers=1, on_case=ctrl_c)
    assert result.interrupted
    import filelock

    lock = filelock.FileLock(tmp_path / LOCK_FILE, timeout=0)
    lock.acquire()  # free: nobody holds it
    lock.release()
    with own_folder(tmp_path, "study"), own_folder(tmp_path, "study"):
        pass  # reentrant within one process
    with own_folder(tmp_path, "study"):
        result = rb.run_study(_small(), tmp_path, workers=1)  # run_study takes it again
    assert result.complete


def test_an_evaluation_refuses_a_study_folder_and_a_study_an_evaluation_folder(
        tmp_path, capsys) -> None:
    """A plain evaluation and a study overwrote each other's report.md in one folder."""
    evaluation, study = tmp_path / "evaluation", tmp_path / "study"
    assert _pam_eval(["--controller", "pid", "--experiments", "step", "--fidelity", "ideal",
                 "--out", str(evaluation), "--no-plots"]) == 0
    assert json.loads((evaluation / MARKER_FILE).read_text())["kind"] == "evaluation"
    report = (evaluation / "report.md").read_text()
    capsys.readouterr()
    argv = ["--controller", "pid", "--robustness", "1", "--experiments", "step",
            "--fidelity", "ideal", "--workers", "1", "--no-plots"]
    assert _pam_eval(argv + ["--out", str(evaluation)]) == 2
    err = capsys.readouterr().err
    assert "holds an evaluation" in err and "pass another --out" in err, err
    assert err.count("\n") == 1 and (evaluation / "report.md").read_text() == report
    assert not (evaluation / "study.json").exists()

    assert _pam_eval(argv + ["--out", str(study)]) == 0
    assert json.loads((study / MARKER_FILE).read_text())["kind"] == "study"
    capsys.readouterr()
    assert _pam_eval(["--controller", "pid", "--experiments", "step", "--out", str(study)]) == 2
    err = capsys.readouterr().err
    assert "holds a robustness study" in err and err.count("\n") == 1, err
    assert not (study / "results.csv").exists()


def test_a_folder_from_before_the_marker_is_told_by_its_files(tmp_path) -> None:
    (tmp_path / "study.json").write_text("{}")
    with pytest.raises(ValueError, match="holds a robustness study"):
        with own_folder(tmp_path, "evaluation"):
            pass
    with own_folder(tmp_path, "study"):
        pass
    assert json.loads((tmp_path / MARKER_FILE).read_text())["kind"] == "study"


@pytest.mark.parametrize("kind", ["study", "evaluation"])
@pytest.mark.parametrize("marker", ["pam-train-run.json", "model_card.json"])
def test_a_pam_train_folder_is_refused_and_left_untouched(tmp_path, kind, marker) -> None:
    (tmp_path / marker).write_text("{}")
    with pytest.raises(ValueError, match="holds a pam-train run .* pass another --out"):
        with own_folder(tmp_path, kind):
            pass
    assert [p.name for p in tmp_path.iterdir()] == [marker]  # no lock file left behind


# --- kills: the study resumes to the same numbers -----------------------------------------
# Long enough that the study is still running when it is killed after its first batch
# (the compiled loop runs a batch of 61 of these cases in about half a second).
_KILL_N = 120
_KILL_EXPERIMENT = "poly7_rest"
_STUDY = f"""
import sys
from pam_gym.eval.robustness import run_study
from pam_gym.eval.studies import monte_carlo
run_study(monte_carlo(["pid"], {_KILL_N}, experiments=["{_KILL_EXPERIMENT}"],
                      fidelity="ideal"), sys.argv[1], workers=int(sys.argv[2]))
print("finished", flush=True)
"""


@pytest.mark.parametrize(("sig", "workers"), [(signal.SIGKILL, 1), (signal.SIGTERM, 2)])
def test_a_study_killed_while_it_runs_resumes_to_the_same_numbers(tmp_path, sig,
                                                                  workers) -> None:
    cases = tmp_path / CASES_FILE
    proc = subprocess.Popen([sys.executable, "-c", _STUDY, str(tmp_path), str(workers)],
                            stdout=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            if cases.exists() and cases.read_bytes().count(b"\n") >= 1:
                break
            time.sleep(0.02)
        with pytest.raises(FolderBusyError, match=f"pid {proc.pid} "):
            rb.run_study(_small(n=_KILL_N, experiments=[_KILL_EXPERIMENT]), tmp_path,
                         workers=1)  # the running one owns it
        proc.send_signal(sig)
        assert proc.wait(30) == -sig
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    n_before = cases.read_bytes().count(b"\n")
    assert 1 <= n_before < _KILL_N + 1, n_before
    study = _small(n=_KILL_N, experiments=[_KILL_EXPERIMENT])
    resumed = rb.run_study(study, tmp_path, workers=1)
    assert resumed.n_reused == n_before and resumed.complete
    whole = rb.run_study(study, tmp_path / "whole", workers=1)
    pd.testing.assert_frame_equal(_frame(resumed), _frame(whole))


# --- 8: Ray ----------------------------------------------------------------------------------
def test_an_unreachable_ray_address_is_an_error_within_seconds(tmp_path, capsys) -> None:
    """--executor ray --address 127.0.0.1:1 gave no error in 100 s."""
    pytest.importorskip("ray")
    start = time.monotonic()
    with pytest.raises(ValueError, match=r"cannot connect to 127\.0\.0\.1:1 \(Connection "
                       r"refused\); start the cluster there"):
        executors.make_executor("ray", 1, "127.0.0.1:1")
    argv = ["--controller", "pid", "--robustness", "1", "--experiments", "step",
            "--executor", "ray", "--address", "127.0.0.1:1", "--out", str(tmp_path)]
    assert _pam_eval(argv) == 2
    assert time.monotonic() - start < 10
    err = capsys.readouterr().err
    assert "--address 127.0.0.1:1: cannot connect" in err and err.count("\n") == 1, err
    assert not (tmp_path / "study.json").exists()


def _listener(reply: bytes | None) -> tuple[socket.socket, int]:
    """A TCP server on localhost that answers every connection with ``reply`` (None:
    never answers)."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(4)
    held = []

    def serve():
        while True:
            try:
                conn, _ = srv.accept()
            except OSError:
                return
            held.append(conn)
            if reply is not None:
                conn.sendall(reply)

    threading.Thread(target=serve, daemon=True).start()
    return srv, srv.getsockname()[1]


@pytest.mark.parametrize(("reply", "what"), [
    (b"SSH-2.0-OpenSSH_9.6\r\n", "it answered, but not as HTTP/2"),
    (None, "it did not answer within 0.3 s"),
])
def test_a_ray_address_that_is_another_kind_of_server_is_refused(reply, what) -> None:
    """ray.init retries such an address for many minutes."""
    srv, port = _listener(reply)
    try:
        start = time.monotonic()
        with pytest.raises(ValueError, match=rf"127\.0\.0\.1:{port} accepts connections but "
                           rf"is not a Ray cluster \({what}"):
            executors.probe_ray_address(f"127.0.0.1:{port}", timeout_s=0.3)
        assert time.monotonic() - start < 5
    finally:
        srv.close()


def test_a_server_that_speaks_http2_passes_the_probe() -> None:
    srv, port = _listener(b"\x00\x00\x00\x04\x00\x00\x00\x00\x00")  # a SETTINGS frame
    try:
        executors.probe_ray_address(f"ray://localhost:{port}", timeout_s=2)
        executors.probe_ray_address("auto")  # Ray's to resolve: not probed
    finally:
        srv.close()
    with pytest.raises(ValueError, match="port 70000 is not in 1 .. 65535"):
        executors.probe_ray_address("127.0.0.1:70000")

