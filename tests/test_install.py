"""The wheel installs ONE import namespace, ``pam_gym``, and nothing at top level.

The wheel is built from the tracked files, installed with ``--no-deps`` into a fresh venv
whose dependencies come from this interpreter's site-packages (a ``.pth`` line, so no
download and no editable finder), and run from a working directory that holds a user's
own ``controllers/``, ``baselines/`` and ``eval/`` packages, each of which raises if it
is ever imported.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SHADOWS = ("controllers", "baselines", "eval")


def _tracked_copy(dest: Path) -> Path:
    """Copy the repository's tracked files (or all of it outside git) into ``dest``."""
    listed = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True)
    if listed.returncode != 0:
        pytest.skip("not a git checkout: cannot tell the tracked files")
    for name in listed.stdout.decode().split("\0"):
        if name and (ROOT / name).is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / name, dest / name)
    return dest


@pytest.fixture(scope="module")
def wheel(tmp_path_factory: pytest.TempPathFactory) -> Path:
    src = _tracked_copy(tmp_path_factory.mktemp("src"))
    out = tmp_path_factory.mktemp("wheel")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps",
                    "--no-build-isolation", "-w", str(out), str(src)],
                   check=True, capture_output=True)
    (found,) = out.glob("pam_gym-*.whl")
    return found


@pytest.fixture(scope="module")
def venv(wheel: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    root = tmp_path_factory.mktemp("venv")
    subprocess.run([sys.executable, "-m", "venv", str(root)], check=True)
    py = root / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--no-index",
                    str(wheel)], check=True, capture_output=True)
    purelib = subprocess.run([str(py), "-c", "import sysconfig; print(sysconfig.get_path("
                              "'purelib'))"], check=True, capture_output=True, text=True)
    (Path(purelib.stdout.strip()) / "_pam_gym_test_deps.pth").write_text(
        sysconfig.get_path("purelib") + "\n")
    return root


@pytest.fixture()
def shadowed_cwd(tmp_path: Path) -> Path:
    for name in SHADOWS:
        (tmp_path / name).mkdir()
        (tmp_path / name / "__init__.py").write_text(
            f"raise ImportError('the user\\'s own {name} package was imported')\n")
    return tmp_path


def test_wheel_holds_only_the_pam_gym_namespace(wheel: Path) -> None:
    with zipfile.ZipFile(wheel) as whl:
        tops = {name.split("/")[0] for name in whl.namelist()}
    assert {t for t in tops if not t.endswith(".dist-info")} == {"pam_gym"}, tops
    assert len(tops) == 2, tops  # pam_gym and one dist-info
    with zipfile.ZipFile(wheel) as whl:
        names = set(whl.namelist())
    for sub in ("controllers", "baselines", "eval"):
        assert f"pam_gym/{sub}/__init__.py" in names
    assert "pam_gym/baselines/policies/ppo/model.zip" in names
    assert "pam_gym/baselines/policies/ppo/vecnormalize.pkl" in names
    assert "pam_gym/baselines/hyperparams/sac.yml" in names


#: The data folders the wheel must carry whole: tracked folder -> its path in the wheel.
DATA_FOLDERS = {"baselines/policies": "pam_gym/baselines/policies",
                "baselines/hyperparams": "pam_gym/baselines/hyperparams",
                "eval/tuned": "pam_gym/eval/tuned"}


def test_wheel_ships_every_shipped_agent_hyperparameter_and_gains_file(wheel: Path) -> None:
    """Every tracked file of the shipped agents (each family's agent and training seeds),
    the hyperparameter files and the tuned gains is in the wheel: a non-editable install
    scores ``ppo`` with its five seeds as the repository does."""
    with zipfile.ZipFile(wheel) as whl:
        names = set(whl.namelist())
    for folder, packaged in DATA_FOLDERS.items():
        listed = subprocess.run(["git", "ls-files", "-z", folder], cwd=ROOT,
                                capture_output=True, check=True)
        tracked = [n for n in listed.stdout.decode().split("\0") if n]
        assert tracked, folder
        missing = [n for n in tracked if packaged + n[len(folder):] not in names]
        assert not missing, missing


@pytest.mark.parametrize("name", SHADOWS)
def test_old_top_level_names_do_not_import_from_the_wheel(venv: Path, tmp_path: Path,
                                                          name: str) -> None:
    proc = subprocess.run([str(venv / "bin" / "python"), "-c", f"import {name}"],
                          cwd=tmp_path, capture_output=True, text=True)
    assert proc.returncode == 1
    assert f"No module named '{name}'" in proc.stderr


def test_python_api_ignores_packages_in_the_working_directory(venv: Path,
                                                             shadowed_cwd: Path) -> None:
    code = (
        "import gymnasium as gym, pam_gym\n"
        "from pam_gym import controllers, eval as harness\n"
        "assert 'site-packages' in controllers.__file__, controllers.__file__\n"
        "ctrl = controllers.make('ppo')\n"
        "trace = harness.run_episode('pismc', 'step', seed=0)\n"
        "print(type(ctrl).__name__, len(trace.t))\n"
    )
    proc = subprocess.run([str(venv / "bin" / "python"), "-c", code], cwd=shadowed_cwd,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split()[0] == "PolicyController"


def test_pam_eval_from_the_wheel_ignores_packages_in_the_working_directory(
        venv: Path, shadowed_cwd: Path) -> None:
    proc = subprocess.run([str(venv / "bin" / "pam-eval"), "--controller", "pismc", "ppo",
                           "--experiments", "step"], cwd=shadowed_cwd,
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "pismc" in proc.stdout and "ppo" in proc.stdout
    assert "failed" not in proc.stdout
