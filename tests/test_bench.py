"""pam-bench prints every target of issue 10 as a finite ratio with its target (tiny sizes;
no timing is asserted), and starts and stops its busy process."""

from __future__ import annotations

import contextlib
import io
import math
import re

import pytest

from pam_gym import bench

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
        ("study throughput", ">=", 0.25),
        ("pam-eval speed-up", ">=", 10.0),
    ]
    assert "(target >= 0.5, idle machine)" in text


def test_the_load_during_each_measurement_is_printed(output):
    _, text = output
    assert "under load: one busy-loop process running" in text
    loads = re.findall(r"other processes used (unknown|[0-9.]+ cores) meanwhile", text)
    assert len(loads) == 5  # single env, vector env, under load, study, evaluation
    assert "thread(s) chosen" in text
    lanes = re.search(r"batched with its lanes on (\d+) thread\(s\); on 1 thread +([0-9.]+) s "
                      r"\(ratio +([0-9.]+)\)", text)
    assert lanes and int(lanes.group(1)) >= 1 and float(lanes.group(2)) > 0.0


def test_the_busy_process_runs_during_the_block_and_is_gone_after():
    with bench.busy_process() as proc:
        assert proc.poll() is None
    assert proc.poll() is not None


@pytest.mark.parametrize("flag", ["--steps", "--vec-steps", "--num-envs", "--rounds",
                                  "--study-samples", "--eval-seeds"])
def test_counts_below_one_are_refused_with_exit_2(flag, capsys):
    assert bench.main([flag, "0"]) == 2
    assert f"--{flag[2:]} = 0 must be >= 1" in capsys.readouterr().err
