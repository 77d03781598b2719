"""python -m pam_gym.joint_render writes one frame of PAM-Joint-v0 as a PNG, and refuses bad
input with exit 2 without touching an existing file."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib import image

from pam_gym import joint_render


def test_the_command_writes_the_env_frame_at_the_asked_time_as_a_png(tmp_path, capsys):
    out = tmp_path / "frame.png"
    assert joint_render.main(["--out", str(out), "--t", "0.05", "--fidelity", "ideal"]) == 0
    assert "wrote" in capsys.readouterr().out
    png = image.imread(out)
    assert png.shape[:2] == joint_render.FRAME_SHAPE[:2]
    expected = joint_render.joint_frame("sine_0.5hz", "pismc_joint", 0.05, "ideal", 0)
    np.testing.assert_array_equal(np.round(png[:, :, :3] * 255).astype(np.uint8), expected)


def test_an_existing_file_is_refused_and_left_as_it_was(tmp_path, capsys):
    out = tmp_path / "frame.png"
    out.write_bytes(b"mine")
    assert joint_render.main(["--out", str(out), "--t", "0.05"]) == 2
    assert "exists" in capsys.readouterr().err
    assert out.read_bytes() == b"mine"


@pytest.mark.parametrize(("args", "message"), [
    (["--t", "0"], "t = 0.0 s must be in (0, 10] s"),
    (["--t", "11"], "t = 11.0 s must be in (0, 10] s"),
    (["--controller", "nope"], "unknown controller 'nope'"),
])
def test_bad_values_exit_2_naming_the_value(tmp_path, capsys, args, message):
    out = tmp_path / "frame.png"
    assert joint_render.main(["--out", str(out), *args]) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_an_out_path_that_is_not_a_png_is_refused(tmp_path, capsys):
    assert joint_render.main(["--out", str(tmp_path / "frame.jpg")]) == 2
    assert "must end in .png" in capsys.readouterr().err
