"""The observation layout: named once in pam_gym.observation, and every view agrees."""

from __future__ import annotations

import re

import numpy as np
import pytest

from pam_gym import observation
from pam_gym.env import PAMTrackEnv
from pam_gym.observation import (
    OBS_BOUNDS,
    OBS_FIELDS,
    OBS_INDEX,
    OBS_SCALES,
    OBS_SIZE,
    Measurement,
    decode,
    fill_observation,
    observation_fields,
)

# unit of a docstring's scale column -> SI factor
_UNITS = {"m": 1.0, "mm": 1e-3, "kPa": 1e3, "m/s": 1.0, "m/s^2": 1.0, "m/s^3": 1.0, "": 1.0}


def test_measurement_and_the_index_constants_follow_obs_fields():
    names = tuple(f[0] for f in OBS_FIELDS)
    assert Measurement._fields == names == tuple(OBS_INDEX)
    assert OBS_SIZE == len(names) == OBS_SCALES.size == OBS_BOUNDS.size
    for i, name in enumerate(names):
        assert getattr(observation, f"OBS_{name.upper()}") == i


def test_the_layout_arrays_are_read_only():
    # numba compiles them in as constants: a change at run time would not reach the env
    with pytest.raises(ValueError):
        OBS_SCALES[0] = 1.0
    with pytest.raises(ValueError):
        OBS_BOUNDS[0] = 1.0


def test_fill_observation_divides_each_quantity_by_its_scale_and_decode_inverts_it():
    si = {"x_meas": 0.0123, "p_meas": 2.1e5, "x_ref": 0.0117, "v_ref": 0.031,
          "a_ref": -0.4, "j_ref": 2.0, "v_meas": 0.05, "u_prev": -0.25}
    si["error_meas"] = si["x_meas"] - si["x_ref"]
    out = np.zeros(OBS_SIZE, np.float32)
    fill_observation(out, si["x_meas"], si["p_meas"], si["x_ref"], si["v_ref"], si["a_ref"],
                     si["j_ref"], si["v_meas"], si["u_prev"])
    expected = np.array([si[name] for name, *_ in OBS_FIELDS]) / OBS_SCALES
    np.testing.assert_array_equal(out, expected.astype(np.float32))
    m = decode(out)
    for name, value in si.items():
        assert getattr(m, name) == pytest.approx(value, rel=1e-6)


def test_fill_observation_clips_every_field_to_its_bound():
    out = np.zeros(OBS_SIZE, np.float32)
    fill_observation(out, 1.0, 1e7, -1.0, 10.0, -100.0, 1e4, -100.0, 3.0)
    np.testing.assert_array_equal(np.abs(out), OBS_BOUNDS)


def _table_rows(doc: str) -> list[tuple[int, str, float, float]]:
    """(index, name, scale in SI, bound) of each row of a documented observation table:
    the env manual's markdown table or the module's reST table."""
    rows = []
    for line in doc.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")] if "|" in line else \
            re.split(r"\s{2,}", line.strip())
        if len(cells) < 5 or not cells[0].isdigit() or not re.fullmatch(r"[a-z_]+", cells[1]):
            continue
        number, unit = (cells[3].split() + [""])[:2]
        bound = cells[-1].replace("+-", "")
        rows.append((int(cells[0]), cells[1], float(number) * _UNITS[unit], float(bound)))
    return rows


@pytest.mark.parametrize("doc", [PAMTrackEnv.__doc__, observation.__doc__],
                         ids=["env manual", "module table"])
def test_the_documented_observation_tables_match_obs_fields(doc):
    """Name, scale and bound of every row of the env manual's and the module's tables."""
    # the nine fields, then the optional error_integral (its own row in both tables)
    expected = [(i, name, pytest.approx(scale, rel=1e-12), bound)
                for i, (name, scale, _, bound) in enumerate(observation_fields(True))]
    assert _table_rows(doc) == expected
