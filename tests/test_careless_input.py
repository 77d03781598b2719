"""Careless and hostile input: every case refused with a message naming the value, the
constraint and the fix; nothing coerced silently (the replays of issue 9)."""

from __future__ import annotations

import gymnasium as gym
import pytest

import pam_gym  # noqa: F401 - registers PAM-Track-v0
from pam_gym.params import resolve_params


@pytest.mark.parametrize("value", [True, False, None, [0.9], (0.9,), "abc", "0.9", 1j,
                                   {"kg": 0.9}])
def test_a_plant_parameter_that_is_not_a_real_number_is_refused_naming_the_key(
        value: object) -> None:
    with pytest.raises(TypeError, match=r"plant parameter M = .* must be a real number"):
        resolve_params({"M": value})


def test_the_env_refuses_a_boolean_mass_instead_of_reading_it_as_one_kilogram() -> None:
    with pytest.raises(TypeError, match="plant parameter M = True"):
        gym.make("PAM-Track-v0", params={"M": True})


def test_integer_and_numpy_parameters_are_still_real_numbers() -> None:
    import numpy as np

    assert resolve_params({"M": 1}).M == 1.0
    assert resolve_params({"M": np.float32(0.5)}).M == 0.5
