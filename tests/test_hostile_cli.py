"""Careless and hostile command lines (issue 9): pam-train and pam-eval lose nothing, accept
nothing silently, and end every refusal and every Ctrl-C with one line.

- ``--force`` replaces only a pam-train run, never ``.``, the current folder, a folder
  above it, ``/`` or the home folder (tmp folders, HOME and the cwd monkeypatched).
- Duplicates, study flags without a study, ``--out ""``, seeds outside [0, 2^63) and
  numbers like ``1e400`` are refused before anything runs: exit 2, one line.
- Ctrl-C while starting, while study workers start, while writing the report and while
  pam-train saves its final model: exit 130, one line, no traceback (subprocesses, as a
  terminal sends it: SIGINT to the process group).
- A hypothesis fuzz of pam-eval's argument stage: any argument vector exits 0, 1 or 2.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from cli_run import exit_code

from pam_gym.baselines.train import main as pam_train
from pam_gym.eval.cli import main as pam_eval

BIN = Path(sys.executable).parent
CARD = {"algorithm": "SAC", "env_id": "PAM-Track-v0", "status": "done"}


_exit = exit_code


def _snapshot(root: Path) -> dict[str, bytes | None]:
    """Every path under ``root`` with its bytes (None for a folder)."""
    return {str(p.relative_to(root)): (None if p.is_dir() else p.read_bytes())
            for p in sorted(root.rglob("*"))}


def _a_run(folder: Path) -> Path:
    """A finished pam-train run (card, model, checkpoints), as any version wrote it."""
    (folder / "checkpoints").mkdir(parents=True)
    (folder / "checkpoints" / "model_1000_steps.zip").write_bytes(b"weights")
    (folder / "model.zip").write_bytes(b"final weights")
    (folder / "model_card.json").write_text(json.dumps(CARD))
    return folder


def _refused(argv: list[str], capsys, needle: str) -> str:
    code, out, err = _exit(pam_train, argv, capsys)
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("pam-train: error:"), err
    assert needle in err, err
    return err


# --- item 1: --force deletes only what pam-train made -----------------------------------
@pytest.mark.parametrize("spelled", [".", "./", "CWD", "LINK"])
def test_force_never_replaces_the_current_folder_even_when_it_holds_a_run(
        spelled, tmp_path, monkeypatch, capsys) -> None:
    run = _a_run(tmp_path / "run")
    (tmp_path / "link").symlink_to(run)
    monkeypatch.chdir(run)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    out = {"CWD": str(run), "LINK": str(tmp_path / "link")}.get(spelled, spelled)
    before = _snapshot(tmp_path)
    _refused(["--algo", "sac", "--timesteps", "10", "--out", out, "--force"], capsys,
             "never replaces this folder: it is the current folder")
    assert _snapshot(tmp_path) == before


def test_force_never_replaces_a_folder_above_the_current_one(tmp_path, monkeypatch,
                                                             capsys) -> None:
    run = _a_run(tmp_path / "run")
    monkeypatch.chdir(run / "checkpoints")  # inside the run: --out .. is the run itself
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    before = _snapshot(tmp_path)
    _refused(["--algo", "sac", "--timesteps", "10", "--out", "..", "--force"], capsys,
             "it holds the current folder")
    assert _snapshot(tmp_path) == before


def test_force_never_replaces_the_home_folder(tmp_path, monkeypatch, capsys) -> None:
    home = _a_run(tmp_path / "home")
    monkeypatch.setenv("HOME", str(home))
    (tmp_path / "work").mkdir()
    monkeypatch.chdir(tmp_path / "work")
    before = _snapshot(tmp_path)
    _refused(["--algo", "sac", "--timesteps", "10", "--out", str(home), "--force"], capsys,
             "it is the home folder")
    assert _snapshot(tmp_path) == before


def test_root_and_the_folders_above_home_are_never_replaced(tmp_path, monkeypatch) -> None:
    from pam_gym.baselines.train import _never_replaced

    monkeypatch.setenv("HOME", str(tmp_path / "users" / "me"))
    monkeypatch.chdir(tmp_path)
    assert "root folder" in _never_replaced(Path("/"))
    assert "above the home folder" in _never_replaced(tmp_path / "users")
    assert _never_replaced(tmp_path / "runs" / "sac0") is None  # below the cwd: allowed


def test_force_refuses_a_folder_that_holds_no_pam_train_run(tmp_path, monkeypatch,
                                                            capsys) -> None:
    mine = tmp_path / "mine"  # only names a run uses, but neither marker nor card
    (mine / "checkpoints").mkdir(parents=True)
    (mine / "checkpoints" / "notes.zip").write_bytes(b"my own")
    (mine / "log.txt").write_text("my log")
    (mine / "model_card.json").write_text('{"algorithm": "my own thing"}')
    monkeypatch.chdir(tmp_path)
    before = _snapshot(tmp_path)
    _refused(["--algo", "sac", "--timesteps", "10", "--out", "mine", "--force"], capsys,
             "holds no pam-train run")
    assert _snapshot(tmp_path) == before


def test_force_accepts_a_run_below_the_current_folder(tmp_path, monkeypatch) -> None:
    from pam_gym.baselines.train import _check_out

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    _check_out(Path(_a_run(tmp_path / "runs" / "a").relative_to(tmp_path)), force=True)
    marked_only = tmp_path / "runs" / "b"  # stopped before it wrote its card
    (marked_only / "checkpoints").mkdir(parents=True)
    (marked_only / "pam-train-run.json").write_text('{"written_by": "pam-train"}')
    _check_out(marked_only, force=True)


# --- item 6: nothing accepted silently ---------------------------------------------------
STUDY = ["--robustness", "2", "--out", "study"]


@pytest.mark.parametrize(("argv", "needle"), [
    (["-e", "step", "step"], "--experiments step step: 'step' given twice"),
    (["-e", "step", "step", *STUDY], "'step' given twice"),
    (["-c", "smc", "--controller", "pid"], "argument --controller/-c: given twice"),
    (["--seeds", "2", "--seeds", "3"], "argument --seeds: given twice (2, then 3)"),
    (["--plots", "--no-plots"], "argument --plots/--no-plots: given twice"),
    (["--workers", "0"], "--workers is a study flag: it needs --robustness N or --sweep"),
    (["--executor", "nope"], "--executor is a study flag: it needs --robustness N or --sweep"),
    (["--max-cases", "-3"], "--max-cases is a study flag: it needs --robustness N or --sweep"),
    (["--study-seed", "-1"], "--study-seed is a study flag: it needs --robustness N or"),
    (["--address", "auto"], "--address is a study flag"),
    ([*STUDY, "--workers", "0"], "--workers 0: must be >= 1"),
    ([*STUDY, "--workers", "1e6"], "--workers 1e6: must be <= 1024"),
    ([*STUDY, "--executor", "nope"], "unknown executor 'nope'; valid: local"),
    ([*STUDY, "--max-cases", "-3"], "--max-cases -3: must be >= 1"),
    ([*STUDY, "--study-seed", "-1"], "--study-seed -1: must be >= 0"),
    ([*STUDY, "--study-seed", "9223372036854775808"], "must be <= 2^63 - 1"),
    ([*STUDY, "--seed-start", "3"], "--seed-start does not apply to a study"),
    ([*STUDY, "--executor", "ray", "--address", ""], "--address '': an empty address"),
    (["--out", ""], "argument --out/-o: '' is an empty folder name"),
    (["--seed-start", "9223372036854775808"],
     "argument --seed-start: must be <= 2^63 - 1, got 9223372036854775808"),
    (["--seed-start", "1e23"], "argument --seed-start: must be <= 2^63 - 1, got 1e23"),
    (["--seed-start", "9223372036854775807", "--seeds", "2"], "is above 2^63 - 1"),
    (["--seeds", "1e9"], "argument --seeds: must be <= 10000"),
])
def test_pam_eval_refuses_before_running_naming_the_flag(argv, needle, tmp_path, monkeypatch,
                                                         capsys) -> None:
    monkeypatch.chdir(tmp_path)
    code, out, err = _exit(pam_eval, ["-c", "pid", "--fidelity", "ideal", *argv], capsys)
    assert code == 2, err
    assert err.count("\n") == 1 and err.startswith("pam-eval: error:"), err
    assert needle in err, err
    assert out == "" and list(tmp_path.iterdir()) == []  # nothing ran, nothing written


def test_the_largest_seed_is_accepted(tmp_path, monkeypatch) -> None:
    from pam_gym.eval.cli import check_arguments

    monkeypatch.chdir(tmp_path)
    checked = check_arguments(["-c", "pid", "--seed-start", str(2**63 - 1)])
    assert checked.args.seed_start == 2**63 - 1 and checked.args.seeds == 1


def test_the_python_api_refuses_an_experiment_given_twice() -> None:
    from pam_gym import eval as harness

    with pytest.raises(ValueError, match="'step' given twice"):
        harness.evaluate(["pid"], ["step", "step"])


# --- item 10: messages, not tracebacks ----------------------------------------------------
@pytest.mark.parametrize(("argv", "needle"), [
    (["--timesteps", "1e400"], "argument --timesteps: must be <= 2^63 - 1, got 1e400"),
    (["--seed", "1e400"], "argument --seed: must be <= 2^63 - 1, got 1e400 (a seed is"),
    (["--seed", "9223372036854775808"], "argument --seed: must be <= 2^63 - 1"),
    (["--timesteps", "1e999999999"], "must be <= 2^63 - 1"),
    (["--eval-episodes", "1e9"], "argument --eval-episodes: must be <= 1000"),
    (["--config", ""], "argument --config: '' is not a file name"),
    (["--timesteps", "5", "--timesteps", "6"], "argument --timesteps: given twice"),
])
def test_pam_train_refuses_bad_numbers_in_one_line_before_anything_runs(
        argv, needle, tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    _refused(["--algo", "sac", "--out", "run", *argv], capsys, needle)
    assert list(tmp_path.iterdir()) == []


def test_pam_train_refuses_an_empty_out_which_would_be_the_current_folder(
        tmp_path, monkeypatch, capsys) -> None:
    (tmp_path / "keep.txt").write_text("mine")
    monkeypatch.chdir(tmp_path)
    _refused(["--algo", "sac", "--out", "", "--force"], capsys, "'' is an empty folder name")
    assert (tmp_path / "keep.txt").read_text() == "mine"


# --- Ctrl-C: one line, exit 130, no traceback ---------------------------------------------
def _as_from_a_shell() -> None:
    """In the child before it runs the command: SIGINT at its default and unblocked, as a
    shell starts a command, whatever this test process inherited or changed."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


def _interrupted(cmd: list[str], ready: Callable[[int, str], bool], cwd: Path
                 ) -> tuple[int, str, str]:
    """Start ``cmd``, wait until ``ready(pid, stdout so far)``, send SIGINT to its process
    group (a terminal's Ctrl-C) and return (exit status, stdout, stderr)."""
    proc = subprocess.Popen(cmd, cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True, preexec_fn=_as_from_a_shell,
                            env={**os.environ, "PYTHONUNBUFFERED": "1"})
    out: list[str] = []
    err: list[str] = []

    def read(stream: io.TextIOBase, into: list[str]) -> None:
        for line in stream:
            into.append(line)

    readers = [threading.Thread(target=read, args=(s, a), daemon=True)
               for s, a in ((proc.stdout, out), (proc.stderr, err))]
    for r in readers:
        r.start()
    try:
        deadline = time.monotonic() + 120
        while not ready(proc.pid, "".join(out)):
            assert proc.poll() is None, f"ended before the Ctrl-C: {''.join(err)}"
            assert time.monotonic() < deadline, "never got to the point to interrupt"
            time.sleep(0.01)
        os.killpg(proc.pid, signal.SIGINT)
        code = proc.wait(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    for r in readers:
        r.join(10)
    return code, "".join(out), "".join(err)


def _maps(pid: int, library: str) -> bool:
    try:
        return library in Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return False


def _spawned_workers(pid: int) -> int:
    """How many spawned multiprocessing workers ``pid`` has (Linux /proc)."""
    n = 0
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            ppid = int(stat.read_text().rsplit(")", 1)[1].split()[1])
            if ppid == pid and b"spawn_main" in (stat.parent / "cmdline").read_bytes():
                n += 1
        except (OSError, IndexError, ValueError):
            continue
    return n


def _one_line_130(code: int, err: str, prog: str) -> str:
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 130 and "Traceback" not in err, err
    assert len(lines) == 1 and lines[0].startswith(f"{prog}: interrupted"), err
    return lines[0]


needs_proc = pytest.mark.skipif(not Path("/proc/self/maps").exists(),
                                reason="watches the process through Linux /proc")


@needs_proc
def test_ctrl_c_while_pam_eval_loads_a_policy_is_one_line(tmp_path) -> None:
    pytest.importorskip("torch", reason="a policy controller needs the rl extra")
    code, out, err = _interrupted(
        [str(BIN / "pam-eval"), "--controller", "sac", "--experiments", "step"],
        lambda pid, _: _maps(pid, "libtorch"), tmp_path)  # torch is being imported
    assert "nothing was written" in _one_line_130(code, err, "pam-eval") and out == ""


def test_ctrl_c_while_pam_eval_writes_its_report_is_one_line(tmp_path) -> None:
    code, out, err = _interrupted(
        [str(BIN / "pam-eval"), "--controller", "pid", "--experiments", "step", "--fidelity",
         "ideal", "--out", "res"], lambda _, out: "Step response" in out, tmp_path)
    assert "rerun the command" in _one_line_130(code, err, "pam-eval")


@needs_proc
def test_ctrl_c_while_study_workers_start_is_one_line_from_all_processes(tmp_path) -> None:
    code, out, err = _interrupted(
        [str(BIN / "pam-eval"), "--controller", "pid", "--robustness", "3", "--experiments",
         "step", "--fidelity", "ideal", "--workers", "2", "--out", "study", "--no-plots"],
        lambda pid, out: "cases into" in out and _spawned_workers(pid) >= 2, tmp_path)
    assert "rerun the same command" in _one_line_130(code, err, "pam-eval")


def test_ctrl_c_while_pam_train_scores_its_final_model_keeps_a_checkpoint(tmp_path) -> None:
    pytest.importorskip("stable_baselines3", reason="pam-train needs the rl extra")
    import yaml

    from pam_gym.baselines.config import default_config_path

    doc = yaml.safe_load(default_config_path("td3").read_text())
    doc["PAM-Track-v0"].update(learning_starts=50, buffer_size=1000, batch_size=32,
                               policy_kwargs="dict(net_arch=[8])")
    (tmp_path / "tiny.yml").write_text(yaml.safe_dump(doc))
    run = tmp_path / "run"
    code, _, err = _interrupted(  # 200 held-out episodes: interrupted while scoring
        [str(BIN / "pam-train"), "--algo", "td3", "--timesteps", "100", "--eval-freq", "0",
         "--eval-episodes", "200", "--config", "tiny.yml", "--out", "run", "--no-progress"],
        lambda _, __: (run / "model.zip").is_file(), tmp_path)
    line = _one_line_130(code, err, "pam-train")
    ckpt = re.search(r"saved as (\S+) ", line).group(1)
    assert (tmp_path / ckpt).is_file() and "model_interrupted_" in ckpt
    card = json.loads((run / "model_card.json").read_text())
    assert card["status"] == "interrupted" and card["checkpoint"] == ckpt
    assert not (run / "model.zip").exists()  # possibly cut short: the checkpoint replaces it
    assert json.loads((run / "pam-train-run.json").read_text())["written_by"] == "pam-train"


# --- the argument stage, fuzzed -----------------------------------------------------------
def test_any_argument_vector_exits_0_1_or_2_without_a_traceback(tmp_path, monkeypatch) -> None:
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    from pam_gym.eval.cli import check_arguments

    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("HOME", str(tmp_path))
    (tmp_path / "a_file").write_text("not a folder")
    numbers = st.sampled_from(["0", "1", "2", "-1", "1.5", "2e5", "1e23", "1e400", "nan",
                               "inf", "", " ", "abc", "9223372036854775807",
                               "9223372036854775808", "1e999999999", "-0", "3.0", "0x10"])

    def one(values: list[str]) -> st.SearchStrategy[list[str]]:
        """Mostly one value, sometimes none (argparse: expected one argument)."""
        return st.one_of(st.sampled_from(values).map(lambda v: [v]), st.just([]))

    values = {  # flag -> its values; the bases below make most vectors reach the checks
        "--controller": st.lists(st.sampled_from(["pid", "pismc", "smc", "nope", "", "-c"]),
                                 min_size=1, max_size=3),
        "-c": st.lists(st.sampled_from(["pid", "smc"]), min_size=1, max_size=2),
        "--experiments": st.lists(st.sampled_from(["step", "poly7", "sine_1hz", "nope", ""]),
                                  min_size=1, max_size=3),
        "--seeds": numbers.map(lambda v: [v]),
        "--seed-start": numbers.map(lambda v: [v]),
        "--study-seed": numbers.map(lambda v: [v]),
        "--workers": numbers.map(lambda v: [v]),
        "--max-cases": numbers.map(lambda v: [v]),
        "--robustness": numbers.map(lambda v: [v]),
        "--sweep": one(["payload_kg=0.5:1.0:3", "payload_kg=1.0:0.5:3", "payload_kg=0.5:1.0:1",
                        "payload_kg=0.5:1.0:2.5", "nope=1:2:3", "payload_kg", "", "=::",
                        "payload_kg=nan:1:3", "payload_kg=-1e300:1e300:2"]),
        "--fidelity": one(["lab", "ideal", "perfect", ""]),
        "--params": one(["reconstructed", "geometry_fixed", "nope", ""]),
        "--out": one(["res", "", " ", "a_file", "a_file/x", "res/sub", "."]),
        "--executor": one(["local", "ray", "nope", ""]),
        "--address": one(["", " ", "auto", "x", "-"]),
        "--model": st.lists(st.sampled_from(["x", "", "pid=x", "sac=", "a_file"]),
                            min_size=1, max_size=2),
        "--policy-hz": one(["100", "-1", "nan", "", "pid=100"]),
        "--vecnormalize": one(["v.pkl", "", "pid=v.pkl"]),
        "--no-vecnormalize": st.lists(st.sampled_from(["pid", "sac"]), max_size=2),
        "--plots": st.just([]), "--no-plots": st.just([]), "--progress": st.just([]),
        "--bogus": st.just([]), "stray": st.just([]),
        "--seed": numbers.map(lambda v: [v]),  # ambiguous: --seeds or --seed-start
    }
    deep = [["-c", "pid"], ["-c", "pid", "-e", "step"],
            ["-c", "pid", "--robustness", "2", "--out", "study"],
            ["-c", "pid", "smc", "--sweep", "payload_kg=0.5:1.0:2", "--out", "sweep"]]
    bases = st.sampled_from([*deep, *deep, *deep, [], ["--list"], ["--help"]])
    rare = {"--bogus", "stray", "--seed"}
    flag = st.sampled_from(sorted(values) + sorted(set(values) - rare)).flatmap(
        lambda f: values[f].map(lambda v: [f, *v]))
    argvs = st.tuples(bases, st.lists(flag, max_size=4)).map(
        lambda bp: bp[0] + [a for p in bp[1] for a in p])

    @settings(max_examples=300, deadline=None, database=None, derandomize=True,
              suppress_health_check=list(HealthCheck))
    @given(argvs)
    def check(argv: list[str]) -> None:
        err = io.StringIO()
        with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
            try:
                check_arguments(argv)
                code = 0
            except SystemExit as stop:
                code = stop.code
        assert code in (0, 1, 2), (argv, code, err.getvalue())
        if code == 2:
            assert err.getvalue().count("\n") == 1, (argv, err.getvalue())

    check()
