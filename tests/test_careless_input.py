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


def test_a_stiff_spring_gets_enough_substeps_to_stay_stable() -> None:
    import numpy as np

    env = gym.make("PAM-Track-v0", params={"k": 1e7}, reference="step", fidelity="ideal")
    env.reset(seed=0)
    for _ in range(1000):  # it terminated at step 0 with x = -8.2 mm at 2 sub-steps
        _, _, terminated, _, info = env.step(np.array([0.5], np.float32))
        assert not terminated
    assert 0.0 <= info["x"] < 1e-3  # a 1e7 N/m spring barely lets it contract
    assert env.unwrapped._sim is not None


@pytest.mark.parametrize("mass", [1e-9, 1e-20])
def test_a_plant_that_needs_more_than_the_substep_cap_is_refused_at_construction(
        mass: float) -> None:
    from pam_gym.dynamics import MAX_SUBSTEPS

    with pytest.raises(ValueError, match=rf"sub-steps per control period .* cap of "
                                         rf"{MAX_SUBSTEPS}.*Raise the mass M"):
        gym.make("PAM-Track-v0", params={"M": mass})
    with pytest.raises(ValueError, match="cap of"):
        gym.make_vec("PAM-Track-v0", num_envs=2, params={"M": mass})


def test_the_substep_bound_covers_the_linearised_plants_eigenvalues() -> None:
    """fastest_rate bounds the Jacobian's eigenvalues of eq 16 (finite differences) at
    reachable states of the nominal, a stiff, a light and a heavily damped plant."""
    import numpy as np

    from pam_gym._index import PS
    from pam_gym.dynamics import derivative, equilibrium_pressure, fastest_rate

    for overrides in ({}, {"k": 1e7}, {"M": 0.01}, {"c": 2e4}, "geometry_fixed"):
        p = resolve_params(overrides).as_array()
        states = [(x, equilibrium_pressure(x, p)) for x in (0.0, 0.01588, 0.03)]
        states += [(x, p[PS]) for x in (0.0, 0.01588)]  # at supply pressure
        for x, pressure in states:
            if pressure > p[PS]:
                continue  # the valve cannot push above supply: not a reachable state
            y0 = np.array([x, 0.0, pressure])
            jac = np.empty((3, 3))
            for j in range(3):
                step = np.zeros(3)
                step[j] = 1e-7 * max(1.0, abs(y0[j]))
                hi = np.array(derivative(*(y0 + step), 0.0, p))
                lo = np.array(derivative(*(y0 - step), 0.0, p))
                jac[:, j] = (hi - lo) / (2 * step[j])
            assert np.abs(np.linalg.eigvals(jac)).max() <= fastest_rate(p) * 1.0001
