"""Optional dependencies explain themselves: without the ``rl`` or ``ray`` extra, every
path that needs one stops before it runs anything, with one line naming the install
command (exit status 2), or an ImportError with the same text in Python; the core path
(pam-eval on a classical controller) runs without torch.

A missing package is simulated in a fresh interpreter by ``sys.modules[name] = None``,
which makes ``import name`` raise ``ModuleNotFoundError`` as if it were not installed.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from pam_gym.extras import MissingExtraError, install_command, missing_extra_error

RL = ("torch", "stable_baselines3", "rl_zoo3")
RL_HINT = 'pip install "pam-gym[rl]"'
RAY_HINT = 'pip install "pam-gym[ray]"'

_PRELUDE = """
import sys
for name in {blocked!r}:
    sys.modules[name] = None
"""


def _run(blocked: tuple[str, ...], body: str, cwd: Path) -> subprocess.CompletedProcess:
    code = _PRELUDE.format(blocked=list(blocked)) + body
    return subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True,
                          text=True, timeout=300)


def _cli(module: str, argv: list[str]) -> str:
    return f"from {module} import main\nsys.exit(main({argv!r}))\n"


def test_the_hint_names_the_extra_and_the_packages():
    assert install_command("rl") == RL_HINT
    err = missing_extra_error("rl", "controller 'sac'")
    assert isinstance(err, ImportError) and isinstance(err, MissingExtraError)
    assert str(err) == ("controller 'sac' needs stable-baselines3 and torch, which are not "
                        f"installed: {RL_HINT}")
    with pytest.raises(ValueError, match="unknown extra 'gpu'"):
        install_command("gpu")


def test_pam_eval_list_says_which_controllers_need_the_rl_extra(tmp_path):
    proc = _run(RL, _cli("pam_gym.eval.cli", ["--list"]), tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert f"  sac  (needs {RL_HINT})" in lines and "  pismc" in lines


def test_pam_eval_on_a_classical_controller_runs_without_torch(tmp_path):
    proc = _run(RL, _cli("pam_gym.eval.cli", ["--controller", "pismc", "--experiments",
                                              "step", "--fidelity", "ideal"]), tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "pismc" in proc.stdout


@pytest.mark.parametrize(("blocked", "module", "argv", "hint"), [
    (RL, "pam_gym.eval.cli", ["--controller", "pismc", "sac", "--experiments", "step"],
     RL_HINT),
    (RL, "pam_gym.eval.cli", ["--controller", "ppo", "--robustness", "2"], RL_HINT),
    (RL, "pam_gym.baselines.train", ["--algo", "ppo"], RL_HINT),
    (("ray",), "pam_gym.eval.cli", ["--controller", "pid", "--robustness", "2",
                                    "--executor", "ray"], RAY_HINT),
], ids=["pam-eval-sac", "pam-eval-study-ppo", "pam-train", "pam-eval-ray"])
def test_a_command_without_its_extra_stops_with_one_line_naming_the_install_command(
        blocked, module, argv, hint, tmp_path):
    out = tmp_path / "out"
    proc = _run(blocked, _cli(module, [*argv, "--out", str(out)]), tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and hint in proc.stderr, proc.stderr
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    assert not out.exists()  # nothing ran


def test_the_python_api_raises_import_error_with_the_same_hint(tmp_path):
    body = f"""
from pam_gym import controllers
from pam_gym.baselines.train import train
from pam_gym.eval.executors import make_executor
for call in (lambda: controllers.make("td3"), lambda: train("sac", {str(tmp_path / "r")!r})):
    try:
        call()
    except ImportError as err:
        print("ImportError:", err)
sys.modules["ray"] = None
try:
    make_executor("ray", 1)
except ImportError as err:
    print("ImportError:", err)
"""
    proc = _run(RL, body, tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines == [
        f"ImportError: controller 'td3' needs stable-baselines3 and torch, which are not "
        f"installed: {RL_HINT}",
        f"ImportError: pam-train needs stable-baselines3 and torch, which are not "
        f"installed: {RL_HINT}",
        f"ImportError: --executor ray needs ray, which is not installed: {RAY_HINT}",
    ]
    assert not (tmp_path / "r").exists()
