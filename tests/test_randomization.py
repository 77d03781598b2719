"""Domain randomisation: documented ranges, reproducible draws, validated input."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest

from pam_gym import randomization
from pam_gym.env import PAMTrackEnv
from pam_gym.lab import LabConfig
from pam_gym.params import preset
from pam_gym.quantities import QUANTITIES, quantity_values
from pam_gym.randomization import DomainRandomization, Relative, resolve_randomization


def test_default_ranges_are_the_documented_ones():
    assert DomainRandomization().ranges() == {
        "payload_kg": (0.45, 1.35),
        "stiffness_n_per_mm": Relative(0.8, 1.2),
        "supply_kpa_gauge": (290.0, 390.0),
        "discharge_coefficient": Relative(0.85, 1.15),
        "temperature_k": (283.0, 308.0),
        "position_noise_um": Relative(0.5, 2.0),
        "pressure_noise_pa": Relative(0.5, 2.0),
        "damping_n_s_per_mm": None,
        "friction_mm_s": None,
        "valve_bandwidth_hz": None,
        "position_quantum_um": None,
        "pressure_quantum_pa": None,
    }
    for name, bounds in DomainRandomization().ranges().items():
        row = next(line for line in randomization.__doc__.splitlines()
                   if re.match(rf"``{name}``\s{{2,}}", line))
        shown = re.split(r"\s{2,}", row.strip())[1]
        if bounds is None:
            assert shown == "None (off)", name
        elif isinstance(bounds, Relative):
            assert shown == f"Relative({bounds.low:g}, {bounds.high:g})", name
        else:
            assert shown == f"{bounds[0]:g} .. {bounds[1]:g}", name


def test_the_fields_are_the_named_quantities_in_draw_order_then_the_rig():
    fields = tuple(f.name for f in dataclasses.fields(DomainRandomization))
    assert fields == (*QUANTITIES, "rig")


def test_samples_stay_inside_their_ranges():
    dr = DomainRandomization()
    nominal, lab0 = preset(), LabConfig.lab()
    rng = np.random.default_rng(0)
    for _ in range(300):
        p, lab = dr.sample(rng, nominal, lab0)
        assert 0.45 <= p.M <= 1.35
        assert 0.8 <= p.k / nominal.k <= 1.2
        assert 290e3 <= p.Ps - p.Patm <= 390e3  # supply_kpa_gauge
        assert 0.85 <= p.Cf / nominal.Cf <= 1.15
        assert 283.0 <= p.T <= 308.0
        assert 0.5 <= lab.position_noise_m / lab0.position_noise_m <= 2.0
        assert 0.5 <= lab.pressure_noise_pa / lab0.pressure_noise_pa <= 2.0
        # Everything not randomised is the nominal value.
        assert (p.L0, p.b, p.n, p.c, p.mu, p.Patm, p.Kav) == (
            nominal.L0, nominal.b, nominal.n, nominal.c, nominal.mu, nominal.Patm, nominal.Kav
        )
        assert lab.position_quantum_m == lab0.position_quantum_m
        assert lab.valve_bandwidth_hz == lab0.valve_bandwidth_hz


def test_same_generator_state_gives_the_same_plant_bit_for_bit():
    dr = DomainRandomization()
    a = dr.sample(np.random.default_rng(42))
    b = dr.sample(np.random.default_rng(42))
    assert a == b
    assert a != dr.sample(np.random.default_rng(43))


def test_draws_follow_the_documented_order_one_uniform_each():
    rng = np.random.default_rng(5)
    p, lab = DomainRandomization().sample(np.random.default_rng(5))
    u = rng.uniform
    assert p.M == u(0.45, 1.35)
    assert p.k == u(0.8, 1.2) * preset().k
    assert p.Ps == u(391.3e3, 491.3e3)  # 290 .. 390 kPa gauge, drawn in Pa absolute
    assert p.Cf == u(0.85, 1.15) * preset().Cf
    assert p.T == u(283.0, 308.0)
    assert lab.position_noise_m == u(0.5, 2.0) * LabConfig.lab().position_noise_m
    assert lab.pressure_noise_pa == u(0.5, 2.0) * LabConfig.lab().pressure_noise_pa


def test_a_field_set_to_none_is_neither_drawn_nor_changed():
    rng = np.random.default_rng(1)
    before = rng.bit_generator.state
    p, lab = DomainRandomization.none().sample(rng)
    assert rng.bit_generator.state == before
    assert p == preset() and lab == LabConfig.lab()
    only_mass = DomainRandomization.none().replace(payload_kg=(1.0, 1.0))
    p, _ = only_mass.sample(np.random.default_rng(0))
    assert p.M == 1.0 and p.k == preset().k


def test_noise_factors_keep_an_ideal_lab_noise_free():
    _, lab = DomainRandomization().sample(np.random.default_rng(0), lab=LabConfig.ideal())
    assert lab.position_noise_m == 0.0 and lab.pressure_noise_pa == 0.0


def test_an_absolute_range_is_in_the_unit_of_its_name():
    dr = DomainRandomization.none().replace(stiffness_n_per_mm=(7.0, 7.0),
                                            supply_kpa_gauge=(250.0, 250.0),
                                            position_noise_um=(2.0, 2.0))
    p, lab = dr.sample(np.random.default_rng(0))
    assert p.k == 7000.0 and p.Ps == 250e3 + p.Patm
    assert lab.position_noise_m == pytest.approx(2e-6, rel=1e-15)
    values = quantity_values(p, lab)
    assert values["stiffness_n_per_mm"] == 7.0 and values["supply_kpa_gauge"] == 250.0


def test_a_relative_range_follows_the_nominal_plant():
    dr = DomainRandomization.none().replace(friction_mm_s=Relative(2.0, 2.0),
                                            supply_kpa_gauge=Relative(0.5, 0.5))
    nominal = preset("geometry_fixed")  # ten times the reconstructed friction
    p, _ = dr.sample(np.random.default_rng(0), nominal)
    assert p.mu == 2.0 * nominal.mu
    assert p.Ps - p.Patm == pytest.approx(0.5 * (nominal.Ps - nominal.Patm))  # gauge


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("payload_kg", (1.0, 0.5), "low > high"),
        ("stiffness_n_per_mm", Relative(0.0, 1.0), "factors must be > 0"),
        ("temperature_k", (math.nan, 300.0), "finite"),
        ("supply_kpa_gauge", (400.0,), "pair"),
        ("discharge_coefficient", "wide", "pair"),
        ("friction_mm_s", Relative("x", 2), "pair"),
    ],
)
def test_invalid_ranges_raise_value_error(field, value, match):
    with pytest.raises(ValueError, match=match):
        DomainRandomization(**{field: value})


@pytest.mark.parametrize(
    ("field", "value", "match"),
    [
        ("supply_kpa_gauge", (-20.0, 390.0), "plant at .*supply_kpa_gauge = -20.*Ps"),
        ("payload_kg", (-0.1, 0.5), "plant at payload_kg = -0.1.*M"),
        ("position_noise_um", (-1.0, 2.0), "rig at position_noise_um = -1:.*>= 0"),
    ],
)
def test_ranges_reaching_an_impossible_plant_are_refused_up_front(field, value, match):
    unphysical = DomainRandomization(**{field: value})
    with pytest.raises(ValueError, match=match):
        unphysical.check(preset())
    with pytest.raises(ValueError, match="impossible"):
        PAMTrackEnv(randomize=unphysical)


def test_resolve_randomization_maps_the_env_argument():
    assert resolve_randomization(False, preset()) is None
    assert resolve_randomization(True, preset()) == DomainRandomization()
    custom = DomainRandomization(payload_kg=(0.5, 0.6))
    assert resolve_randomization(custom, preset()) is custom
    with pytest.raises(ValueError, match="randomize"):
        resolve_randomization(1, preset())
    with pytest.raises(ValueError, match="Generator"):
        DomainRandomization().sample(np.random.RandomState(0))


def test_env_draws_a_new_plant_at_each_reset_only_when_randomised():
    env = PAMTrackEnv(reference="step", randomize=True)
    env.reset(seed=0)
    plants = [env.params]
    for _ in range(3):
        env.reset()
        plants.append(env.params)
    assert len({p.M for p in plants}) == 4
    assert np.array_equal(env._p, env.params.as_array())  # the kernel steps that plant
    env.reset(seed=0)
    assert env.params == plants[0]
    fixed = PAMTrackEnv(reference="step")
    fixed.reset(seed=0)
    fixed.reset()
    assert fixed.params == preset()
