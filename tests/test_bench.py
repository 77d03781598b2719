"""pam-bench prints every target of issue 10 as a finite ratio with its target (tiny sizes;
no timing is asserted), and starts and stops its busy process."""

from __future__ import annotations

import contextlib
import io
import math
import re

import numpy as np
import pytest

from pam_gym import bench, step_cost

TINY = ["--steps", "200", "--vec-steps", "2", "--num-envs", "64", "--rounds", "1",
        "--study-samples", "1", "--study-experiment", "step", "--eval-experiments", "step",
        "--eval-seeds", "1"]

RATIO = re.compile(r"ratio\s+(\S+) \(target ([<>]=) ([0-9.]+)")


@pytest.fixture(scope="module")
def output():
    buffer = io.StringIO()
    with contextlib.redirect_stdout(buffer):
        status = bench.main(TINY)
    return status, buffer.getvalue()


def test_every_target_is_printed_as_a_finite_ratio_with_its_target(output):
    status, text = output
    assert status == 0
    targets = []
    for line in text.splitlines():
        match = RATIO.search(line)
        if match:
            value = float(match.group(1))
            assert math.isfinite(value) and value > 0, line
            targets.append((" ".join(line.split()[:2]), match.group(2), float(match.group(3))))
    assert targets == [
        ("single env", "<=", 1.0),
        ("vector env", ">=", 0.5),  # against CartPole-v1
        ("vector env", ">=", 0.9),  # under load, 64 envs (= --num-envs here: one line)
        ("joint vector", ">=", 0.9),  # under load, PAM-Joint-v0 at --num-envs
        ("study throughput", ">=", 0.25),
        ("pam-eval speed-up", ">=", 10.0),
    ]
    assert "(target >= 0.5, idle machine)" in text


def test_the_load_during_each_measurement_is_printed(output):
    _, text = output
    assert "under load: one busy-loop process running" in text
    loads = re.findall(r"other processes used (unknown|[0-9.]+ cores) meanwhile", text)
    # single env, vector env, joint against rig, under load (rig, joint), study, evaluation
    assert len(loads) == 7
    assert "thread(s) chosen" in text
    lanes = re.search(r"batched with its lanes on (\d+) thread\(s\); on 1 thread +([0-9.]+) s "
                      r"\(ratio +([0-9.]+)\)", text)
    assert lanes and int(lanes.group(1)) >= 1 and float(lanes.group(2)) > 0.0


def test_the_joint_vector_env_is_timed_against_the_rigs_in_the_same_run(output):
    _, text = output
    line = re.search(r"^joint vector env x64  PAM-Joint-v0 +([0-9.]+) M env-steps/s   "
                     r"PAM-Track-v0 +([0-9.]+) M env-steps/s   ratio +([0-9.]+) \(no target",
                     text, re.MULTILINE)
    assert line, text
    joint, track, ratio = (float(g) for g in line.groups())
    assert joint > 0.0 and track > 0.0 and math.isfinite(ratio) and ratio > 0.0
    assert re.search(r"^joint vector env \(PAM-Joint-v0\) x64  chosen threads", text,
                     re.MULTILINE)


def test_the_joint_is_timed_under_load_with_its_thread_count_chosen():
    auto, one, _, threads = bench.vector_under_load(8, 2, 1, settle_s=0.05,
                                                   env_id="PAM-Joint-v0")
    assert auto > 0.0 and one > 0.0 and threads >= 1


def test_the_busy_process_runs_during_the_block_and_is_gone_after():
    with bench.busy_process() as proc:
        assert proc.poll() is None
    assert proc.poll() is not None


@pytest.mark.parametrize("flag", ["--steps", "--vec-steps", "--num-envs", "--rounds",
                                  "--study-samples", "--eval-seeds"])
def test_counts_below_one_are_refused_with_exit_2(flag, capsys):
    assert bench.main([flag, "0"]) == 2
    assert f"--{flag[2:]} = 0 must be >= 1" in capsys.readouterr().err


# --- python -m pam_gym.step_cost: the cost of each part of an env-step -----------------
def test_the_step_cost_command_prints_every_part_in_ns_per_env_step(capsys):
    assert step_cost.main(["--num-envs", "8", "--rounds", "1"]) == 0
    text = capsys.readouterr().out
    assert re.search(r"ns per env-step at 8 envs, one thread .* other processes used "
                     r"(unknown|[0-9.]+ cores) meanwhile", text)
    for part in step_cost.PARTS:
        line = re.search(rf"^  {re.escape(part)} +(-?[0-9.]+)$", text, re.MULTILINE)
        assert line and math.isfinite(float(line.group(1))), part


def test_the_compiled_parts_run_on_copies_and_leave_the_env_alone():
    timers, env = step_cost.part_timers(8, warmup=5)
    arrays = (env._sims, env._params, env._noise, env._breaks, env._coefs)
    before = [a.copy() for a in arrays]
    for name, timer in timers.items():
        if name != "env.step":
            timer()
    for a, b in zip(arrays, before, strict=True):
        np.testing.assert_array_equal(a, b)
    timers["env.step"]()  # the one part that steps the env itself
    assert not np.array_equal(env._sims, before[0])


def test_callgrind_dumps_are_read_as_label_and_instruction_count(tmp_path):
    prefix = tmp_path / "callgrind.out"
    for i, (label, count) in enumerate([("kernel", 4096000), ("restore", 8192)], start=1):
        (tmp_path / f"callgrind.out.{i}").write_text(
            f"version: 1\ndesc: Trigger: Client Request: {label}\nevents: Ir\n"
            f"fn=(1) ???\n0 5\nsummary: {count}\ntotals: {count}\n")
    (tmp_path / "callgrind.out.log").write_text("==1== valgrind's log")
    assert list(step_cost._read_dumps(str(prefix))) == [("kernel", 4096000), ("restore", 8192)]


@pytest.mark.parametrize("flag", ["--num-envs", "--rounds", "--reps"])
def test_step_cost_counts_below_one_are_refused_with_exit_2(flag, capsys):
    assert step_cost.main([flag, "0"]) == 2
    assert f"{flag} = 0 must be >= 1" in capsys.readouterr().err
