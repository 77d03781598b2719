"""pam-eval on PAM-Joint-v0 (issue 13): the controller names map onto the joint's, the
suite scores mm of cable at the pulley and degrees from the true angle, the same seed
gives the same numbers, the rig's options and impossible sweeps are refused with exit 2,
and a Monte Carlo study and a sweep of the joint write their folders and resume."""

from __future__ import annotations

import json
import math

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
from cli_run import exit_code

from pam_gym import controllers
from pam_gym.eval.cli import main
from pam_gym.eval.envs import JOINT_CONTROLLERS, resolve_controllers
from pam_gym.eval.joint_quantities import JOINT_QUANTITIES
from pam_gym.eval.joint_runner import JointPlant, joint_overrides, run_joint_episode
from pam_gym.eval.suite import JOINT_METRIC_COLUMNS, columns, run_suite
from pam_gym.joint import JointParams
from pam_gym.registration import ENV_ID, JOINT_ENV_ID

JOINT = JOINT_ENV_ID


def _exit(argv, capsys) -> tuple[int, str, str]:
    return exit_code(main, argv, capsys)


def _scalar_episode(name: str, reference: str, seed: int) -> dict[str, np.ndarray]:
    """The plain gym.make loop a user would write, recording info."""
    env = gym.make(JOINT, reference=reference)
    ctrl = controllers.make(name)
    obs, info = env.reset(seed=seed)
    ctrl.reset(dt_s=env.unwrapped.dt, observation_space=env.observation_space,
               action_space=env.action_space, u_max_v=2.5)
    rec = {k: [info[k]] for k in ("t", "theta", "theta_ref")}
    while True:
        obs, _, terminated, truncated, info = env.step(ctrl.act(obs))
        for k in rec:
            rec[k].append(info[k])
        assert not terminated
        if truncated:
            break
    env.close()
    return {k: np.array(v) for k, v in rec.items()}


def test_joint_suite_max_error_is_the_true_angle_error_at_the_pulley() -> None:
    rec = _scalar_episode("pismc_joint", "sine_1hz", 3)
    window = rec["t"] >= 1.0 - 1e-9  # sine_1hz's max-error window, t >= 1 s
    worst_rad = np.max(np.abs(rec["theta"] - rec["theta_ref"])[window])
    frame = run_suite(["pismc_joint"], ["sine_1hz"], 1, seed_start=3, env=JOINT,
                      progress=False).frame
    row = frame.iloc[0]
    assert row["status"] == "ok"
    r = JointParams().r
    assert row["max_error_mm"] == pytest.approx(worst_rad * r * 1e3, rel=1e-12)
    assert row["max_error_deg"] == pytest.approx(math.degrees(worst_rad), rel=1e-12)
    assert list(frame.columns) == list(columns(JOINT))


def test_joint_trace_is_the_scalar_gym_make_loop_bit_for_bit() -> None:
    rec = _scalar_episode("pid_joint", "step", 0)
    trace = run_joint_episode("pid_joint", "step", 0)
    np.testing.assert_array_equal(trace.theta, rec["theta"])
    np.testing.assert_array_equal(trace.theta_ref, rec["theta_ref"])
    np.testing.assert_array_equal(trace.t, rec["t"])


def test_same_seed_same_numbers_and_another_seed_other_numbers() -> None:
    def frame(seed_start: int) -> pd.DataFrame:
        return run_suite(["pismc_joint", "pid_joint"], ["step"], 2, seed_start=seed_start,
                         env=JOINT, progress=False, keep_traces=False).frame

    a, b = frame(0), frame(0)
    pd.testing.assert_frame_equal(a, b)
    c = frame(5)
    assert not np.array_equal(a["ss_error_mm"].to_numpy(), c["ss_error_mm"].to_numpy())


def test_both_valves_count_in_effort_reversals_and_air() -> None:
    trace = run_joint_episode("pismc_joint", "step", 0)
    from pam_gym.eval import metrics
    from pam_gym.eval.suite import score

    s = score(trace, "step", JointPlant())
    u1, u2 = trace.voltage1[1:], trace.voltage2[1:]
    assert s["mean_abs_voltage_v"] == pytest.approx(
        0.5 * (np.abs(u1).mean() + np.abs(u2).mean()), rel=1e-12)
    assert s["valve_reversals_per_s"] == pytest.approx(
        metrics.valve_reversals_per_s(u1, 6.0) + metrics.valve_reversals_per_s(u2, 6.0))
    muscle = JointParams().muscle
    one = metrics.air_used_g(trace.spool_voltage1, trace.pressure1, trace.dt_s, muscle)
    two = metrics.air_used_g(trace.spool_voltage2, trace.pressure2, trace.dt_s, muscle)
    assert one > 0 and two > 0
    assert s["air_used_g"] == pytest.approx(one + two, rel=1e-12)


def test_pam_eval_names_map_onto_the_joint_controllers() -> None:
    known = ["pismc_joint", "pid_joint", "ppo_joint", "pismc", "pid"]
    assert resolve_controllers(["pismc", "pid", "ppo@3", "pid_joint"], JOINT, known) == [
        "pismc_joint", "pid_joint", "ppo_joint@3", "pid_joint"]
    assert resolve_controllers(["pismc", "pid"], ENV_ID, known) == ["pismc", "pid"]
    with pytest.raises(ValueError, match="'smc_joint', which this install does not"):
        resolve_controllers(["smc"], JOINT, known)
    with pytest.raises(ValueError, match="is a PAM-Joint-v0 controller"):
        resolve_controllers(["pid_joint"], ENV_ID, known)
    assert set(JOINT_CONTROLLERS) == {"pismc", "smc", "pid", "ppo", "sac"}


@pytest.mark.parametrize(("argv", "needle"), [
    (["--controller", "pismc_joint", "--experiments", "step"],
     "pass --env PAM-Joint-v0"),
    (["--env", JOINT, "--controller", "td3"], "has no PAM-Joint-v0 counterpart"),
    (["--env", JOINT, "--controller", "pid", "--fidelity", "rig"],
     "--fidelity rig is the linear rig's tier"),
    (["--env", JOINT, "--controller", "pid", "--gains", "lab/pid"],
     "the file is for the linear rig's 'pid'"),
    (["--env", JOINT, "--controller", "pid", "pid_joint"], "both run 'pid_joint'"),
    (["--env", JOINT, "--controller", "pid", "--sweep", "r=0.01:0.03:3", "--out", "x"],
     "r = 0.03 is not possible: the joint's contraction range"),
    (["--env", JOINT, "--controller", "pid", "--sweep", "payload_kg=0.1:0.3:3", "--out",
      "x"], "unknown sweep quantity 'payload_kg' on PAM-Joint-v0"),
    (["--env", JOINT, "--controller", "pid", "--sweep", "co_contraction_pa=2e3:3e5:3",
      "--out", "x"], "co_contraction_pa = 2000 is not possible"),
])
def test_rig_options_and_impossible_joints_exit_2_naming_the_value(argv, needle, capsys,
                                                                    tmp_path,
                                                                    monkeypatch) -> None:
    monkeypatch.chdir(tmp_path)
    code, out, err = _exit(argv, capsys)
    assert code == 2, err
    assert needle in err
    assert out == ""


def test_a_joint_controller_that_is_not_registered_exits_2(capsys, monkeypatch) -> None:
    monkeypatch.setattr(controllers, "available",
                        lambda: [n for n in ("pismc", "pid", "pismc_joint", "pid_joint")])
    code, _, err = _exit(["--env", JOINT, "--controller", "smc"], capsys)
    assert code == 2
    assert "'smc_joint', which this install does not provide yet" in err


def test_pam_eval_on_the_joint_writes_mm_and_degree_results(tmp_path, capsys) -> None:
    out = tmp_path / "joint"
    code, text, err = _exit(["--env", JOINT, "--controller", "pismc", "pid", "--experiments",
                             "step", "--out", str(out)], capsys)
    assert code == 0, err
    assert "PAM-Joint-v0, lab fidelity" in text and "as angles, deg" in text
    frame = pd.read_csv(out / "results.csv")
    assert list(frame["controller"]) == ["pismc_joint", "pid_joint"]
    assert set(JOINT_METRIC_COLUMNS) <= set(frame.columns)
    report = (out / "report.md").read_text()
    assert "| env | PAM-Joint-v0 |" in report and "as angles (deg)" in report
    assert (out / "step.png").exists() and (out / "step_phase_plane.png").exists()


def test_the_co_contraction_is_the_start_and_the_drive_set_point() -> None:
    plant = JointPlant(co_contraction_pa=300e3)
    assert joint_overrides("pid_joint", None, plant) == {"sum_setpoint_pa": 300e3}
    assert joint_overrides("pid_joint", {"sum_setpoint_pa": 1e5}, plant) == {
        "sum_setpoint_pa": 1e5}
    trace = run_joint_episode("pid_joint", "step", 0, params=plant)
    patm = JointParams().muscle.Patm
    total = trace.pressure1 + trace.pressure2 - 2 * patm
    assert total[0] == pytest.approx(300e3, rel=1e-9)  # at rest at reset
    assert np.mean(total[-1000:]) == pytest.approx(300e3, rel=0.02)  # held


def test_a_joint_study_and_sweep_write_their_folders_and_resume(tmp_path, capsys) -> None:
    mc = tmp_path / "mc"
    argv = ["--env", JOINT, "--controller", "pid", "--robustness", "2", "--experiments",
            "step", "--workers", "1", "--out", str(mc)]
    code, text, err = _exit(argv, capsys)
    assert code == 0, err
    for name in ("cases.csv", "summary.csv", "report.md", "study.json",
                 "distributions.png", "worst_step.png"):
        assert (mc / name).exists(), name
    cases = pd.read_csv(mc / "cases.csv")
    assert len(cases) == 3 and set(cases["point"]) == {-1, 0, 1}
    assert set(JOINT_QUANTITIES) <= set(cases.columns)
    assert cases["m"].nunique() == 3  # the joint's randomisation drew the link mass
    assert json.loads((mc / "study.json").read_text())["settings"]["env"] == JOINT
    code, text, _ = _exit(argv, capsys)
    assert code == 0 and "computed 0 cases (3 reused)" in text

    sw = tmp_path / "sweep"
    code, text, err = _exit(["--env", JOINT, "--controller", "pid", "--sweep",
                             "m=0.1:0.6:2", "--experiments", "step", "--workers", "1",
                             "--out", str(sw)], capsys)
    assert code == 0, err
    cases = pd.read_csv(sw / "cases.csv")
    assert list(cases["m"]) == [0.1, 0.6]
    assert cases["r"].tolist() == [JointParams().r] * 2
    assert (sw / "sweep_m.png").exists()
    assert "Sweep of m" in (sw / "report.md").read_text()


def test_a_joint_study_on_a_local_ray_gives_the_local_numbers(tmp_path, capsys) -> None:
    pytest.importorskip("ray", reason="ray is not installed (pip install 'ray[default]')")
    common = ["--env", JOINT, "--controller", "pid", "--robustness", "2", "--experiments",
              "step", "--workers", "1"]
    frames = []
    for executor in ("local", "ray"):
        out = tmp_path / executor
        code, _, err = _exit([*common, "--executor", executor, "--out", str(out)], capsys)
        assert code == 0, err
        frames.append(pd.read_csv(out / "cases.csv").drop(columns="wall_s"))
    assert len(frames[0]) == 3
    pd.testing.assert_frame_equal(frames[0], frames[1])
