"""``pam-eval`` (eval.cli): listing, argument errors (exit 2, one line, nothing run),
the files of --out, and failure reporting."""

import subprocess
import sys

import pandas as pd
import pytest

from pam_gym import controllers
from pam_gym.eval.cli import main
from pam_gym.eval.experiments import EXPERIMENT_IDS
from pam_gym.eval.suite import COLUMNS


def _exit_code(argv, capsys) -> tuple[int, str, str]:
    try:
        code = main(argv)
    except SystemExit as stop:
        code = stop.code
    out, err = capsys.readouterr()
    return code, out, err


def test_list_shows_controllers_and_experiments(capsys) -> None:
    code, out, _ = _exit_code(["--list"], capsys)
    assert code == 0
    for name in ["pismc", "pismc_unsquared", *EXPERIMENT_IDS]:
        assert name in out
    assert "paper 0.71 mm" in out


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--controller", "nope"], "unknown controller 'nope'"),
        (["--controller", "pismc", "--experiments", "step", "sine_9hz"],
         "unknown experiment 'sine_9hz'"),
        (["--controller", "pismc", "--seeds", "0"], "--seeds: must be >= 1"),
        (["--controller", "pismc", "--seeds", "two"], "--seeds"),
        ([], "no controller given"),
        (["--controller", "pismc", "--fidelity", "perfect"], "--fidelity"),
        (["--controller", "pismc", "--params", "paper_as_printed"], "must exceed"),
        (["--controller", "pismc", "--model", "does/not/exist"], "no such file"),
        (["--controller", "pismc", "pismc_unsquared", "--model", "x"], "exactly one --controller"),
        (["--controller", "pismc", "--bogus"], "unrecognized arguments"),
    ],
)
def test_bad_arguments_exit_2_with_one_line(argv, needle, capsys) -> None:
    code, out, err = _exit_code(argv, capsys)
    assert code == 2
    assert err.count("\n") == 1 and err.startswith("pam-eval: error:"), err
    assert needle in err
    assert "Traceback" not in err and out == ""


def test_unwritable_out_exits_2_before_running(tmp_path, capsys) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    code, out, err = _exit_code(["--controller", "pismc", "--out", str(blocker / "res")],
                                capsys)
    assert code == 2 and err.count("\n") == 1 and "cannot write to --out" in err
    assert out == ""  # nothing ran, no table


def test_out_writes_csv_report_and_pngs(tmp_path, capsys) -> None:
    out_dir = tmp_path / "results"
    code, out, err = _exit_code(
        ["--controller", "pismc", "--experiments", "step", "sine_1hz", "--seeds", "2",
         "--fidelity", "ideal", "--out", str(out_dir)], capsys)
    assert code == 0, err
    assert "paper max" in out and "real-time factor" in out and "+-" in out
    csv = pd.read_csv(out_dir / "results.csv")
    assert list(csv.columns) == list(COLUMNS)
    assert len(csv) == 4 and set(csv["experiment"]) == {"step", "sine_1hz"}
    assert (csv["fidelity"] == "ideal").all() and (csv["params"] == "reconstructed").all()
    report = (out_dir / "report.md").read_text()
    assert "Table 4" in report and "De Volder" in report and "Shen" in report
    assert "wall time" in report and "![step](step.png)" in report
    for png in ["step.png", "step_phase_plane.png", "sine_1hz.png"]:
        assert (out_dir / png).stat().st_size > 10_000


def test_no_plots_writes_no_pngs(tmp_path, capsys) -> None:
    code, _, _ = _exit_code(["--controller", "pismc", "--experiments", "step",
                             "--fidelity", "ideal", "--no-plots", "--out", str(tmp_path)],
                            capsys)
    assert code == 0
    assert not list(tmp_path.glob("*.png")) and (tmp_path / "results.csv").exists()


class _Boom:
    name = "boom_cli"

    def reset(self, **_):
        self.n = 0

    def act(self, obs):
        self.n += 1
        if self.n == 100:
            raise RuntimeError("act exploded")
        return obs[6:7] * 0.0


def test_a_failing_controller_is_reported_and_the_rest_written(tmp_path, capsys) -> None:
    controllers.register("boom_cli", override=True)(_Boom)
    try:
        code, out, err = _exit_code(["--controller", "boom_cli", "pismc", "--experiments",
                                     "step", "--fidelity", "ideal", "--out", str(tmp_path)],
                                    capsys)
    finally:
        controllers.unregister("boom_cli")
    assert code == 1
    assert "pam-eval: warning: boom_cli on step (seed 0) failed: RuntimeError: act " \
           "exploded" in err
    assert "failed" in out
    csv = pd.read_csv(tmp_path / "results.csv", keep_default_na=False)
    assert csv.set_index("controller")["status"].to_dict() == {"boom_cli": "failed",
                                                               "pismc": "ok"}


def test_python_dash_m_eval_runs_without_a_traceback() -> None:
    bad = subprocess.run([sys.executable, "-m", "eval", "--controller", "nope"],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    listed = subprocess.run([sys.executable, "-m", "eval", "--list"], capture_output=True,
                            text=True, timeout=120)
    assert listed.returncode == 0 and "poly7_rest" in listed.stdout
