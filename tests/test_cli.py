"""``pam-eval`` (eval.cli): listing, argument errors (exit 2, one line, nothing run),
the files of --out, and failure reporting."""

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from cli_run import exit_code

from pam_gym import controllers
from pam_gym.baselines import POLICIES_DIR
from pam_gym.eval.cli import main
from pam_gym.eval.experiments import EXPERIMENT_IDS
from pam_gym.eval.suite import COLUMNS

ROOT = Path(__file__).resolve().parent.parent


def _exit_code(argv, capsys) -> tuple[int, str, str]:
    return exit_code(main, argv, capsys)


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
        (["--controller", "pismc", "--seeds", "1.5"], "'1.5' is not an integer"),
        (["--controller", "ppo", "--policy-hz", "100"], "needs exactly one --model"),
        (["--controller", "ppo", "--no-vecnormalize"], "--no-vecnormalize needs --model"),
        (["--controller", "pid", "--model", str(POLICIES_DIR / "sac")], "takes no model"),
        (["--controller", "sac", "--model", str(POLICIES_DIR / "ppo")],
         "holds a PPO model, not SAC"),
        (["--controller", "sac", "--model", str(POLICIES_DIR / "sac"), "--policy-hz", "-1"],
         "--policy-hz -1: must be a positive number"),
        (["--controller", "ppo", "sac", "--model", f"ppo={POLICIES_DIR / 'ppo'}",
          "--policy-hz", "sac=100"], "--policy-hz sac=100: controller 'sac' has no --model"),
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
    bad = subprocess.run([sys.executable, "-m", "pam_gym.eval", "--controller", "nope"],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    listed = subprocess.run([sys.executable, "-m", "pam_gym.eval", "--list"], capture_output=True,
                            text=True, timeout=120)
    assert listed.returncode == 0 and "poly7_rest" in listed.stdout


def test_a_bare_zip_scores_once_its_rate_and_normalisation_are_given(tmp_path, capsys) -> None:
    bare = tmp_path / "agent.zip"
    shutil.copy(POLICIES_DIR / "sac" / "model.zip", bare)
    code, _, err = _exit_code(["--controller", "sac", "--model", str(bare), "--experiments",
                               "step"], capsys)
    assert code == 2 and "--policy-hz" in err
    code, out, err = _exit_code(["--controller", "sac", "--model", str(bare), "--policy-hz",
                                 "100", "--no-vecnormalize", "--experiments", "step",
                                 "--fidelity", "ideal", "--out", str(tmp_path / "r"),
                                 "--no-plots"], capsys)
    assert code == 0, err
    report = (tmp_path / "r" / "report.md").read_text()
    assert f"model_path={bare}" in report and "policy_hz=100.0" in report


def test_several_models_are_given_by_controller_name(capsys) -> None:
    code, out, err = _exit_code(
        ["--controller", "ppo", "sac", "--model", f"ppo={POLICIES_DIR / 'ppo'}",
         f"sac={POLICIES_DIR / 'sac'}", "--experiments", "step", "--fidelity", "ideal"],
        capsys)
    assert code == 0, err
    assert "ppo" in out and "sac" in out


def _imports(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module:
            found.add(node.module)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
    return found


def test_the_command_lines_share_one_arguments_module_and_do_not_import_each_other() -> None:
    cli, study, train = (ROOT / "eval" / "cli.py", ROOT / "eval" / "robustness_cli.py",
                         ROOT / "baselines" / "train.py")
    assert "pam_gym.eval.cli" not in _imports(study)  # the cycle is gone
    for path in (cli, train):
        assert "pam_gym.cli_args" in _imports(path), path
    for path in (cli, study, train):  # no private copy of the exit-2 parser
        tree = ast.parse(path.read_text())
        bases = [ast.unparse(b) for n in ast.walk(tree) if isinstance(n, ast.ClassDef)
                 for b in n.bases]
        assert "argparse.ArgumentParser" not in bases, path
