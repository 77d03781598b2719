"""Parameter presets and their validation (docs/model.md, "Parameter presets")."""

import dataclasses
import math
import re

import numpy as np
import pytest

from pam_gym import _index
from pam_gym.params import PARAM_INDEX, PRESET_NAMES, PAMParams, preset, resolve_params

FIELD_NAMES = tuple(f.name for f in dataclasses.fields(PAMParams))

# docs/model.md, "Parameter presets", column `reconstructed`, in SI.
RECONSTRUCTED_SI = {
    "M": 0.45,
    "L0": 203.2e-3,
    "b": 225e-3,
    "n": 1.538,
    "k": 9.5e3,
    "c": 1.31e3,
    "mu": 1.51e-3,
    "Ps": 441.3e3,
    "Patm": 101.3e3,
    "R": 287.1,
    "gamma": 1.4,
    "T": 293.15,
    "Cf": 0.5898,
    "Kav": 2e-6,
    "u_max": 2.5,
}


def test_reconstructed_is_the_default() -> None:
    default = preset()
    assert default == preset("reconstructed")
    assert resolve_params(None) == default
    assert resolve_params("reconstructed") == default


def test_reconstructed_has_the_values_of_the_presets_table() -> None:
    p = preset("reconstructed")
    assert set(RECONSTRUCTED_SI) == set(FIELD_NAMES)
    for name, value in RECONSTRUCTED_SI.items():
        assert getattr(p, name) == pytest.approx(value, rel=1e-12), name


def test_reconstructed_validates_when_built_field_by_field() -> None:
    p = PAMParams(**RECONSTRUCTED_SI)
    assert p == preset()
    # b > L0 and a positive force area at both ends of the braid's range (eq 3).
    assert p.b > p.L0
    assert 3.0 * p.L0**2 > p.b**2


def test_geometry_fixed_has_table_mu_15_1e_3_and_cf_0_28() -> None:
    fixed = preset("geometry_fixed")
    assert fixed.mu == pytest.approx(15.1e-3, rel=1e-12)
    assert fixed.Cf == pytest.approx(0.28, rel=1e-12)
    for name in FIELD_NAMES:
        if name not in ("mu", "Cf"):
            assert getattr(fixed, name) == getattr(preset(), name), name


def test_preset_names_are_the_three_documented_ones() -> None:
    assert set(PRESET_NAMES) == {"reconstructed", "geometry_fixed", "rig_calibrated",
                                 "paper_as_printed"}


def test_paper_as_printed_is_refused_naming_b_l0_and_the_negative_volume() -> None:
    with pytest.raises(ValueError) as info:
        preset("paper_as_printed")
    msg = str(info.value)
    assert "paper_as_printed" in msg
    assert re.search(r"\bb = 22\.5 mm", msg), msg
    assert re.search(r"\bL0 = 203\.2 mm", msg), msg
    match = re.search(r"V\(L0\) = (-?[0-9.]+(?:e[-+]?\d+)?) cm\^3", msg)
    assert match, msg
    # docs/model.md: as printed, V(L0) = -660 cm^3.
    assert float(match.group(1)) == pytest.approx(-660.0, rel=2e-3)


def test_b_not_above_l0_is_refused_for_any_preset_base() -> None:
    with pytest.raises(ValueError, match=r"\bb = .*L0 = "):
        preset().replace(b=preset().L0)


def test_unknown_preset_name_lists_valid_presets() -> None:
    with pytest.raises(ValueError) as info:
        preset("no_such_preset")
    msg = str(info.value)
    assert "no_such_preset" in msg
    for name in PRESET_NAMES:
        assert name in msg


@pytest.mark.parametrize(
    "call",
    [
        lambda: resolve_params(None, {"mass": 1.0}),
        lambda: resolve_params({"mass": 1.0}),
        lambda: preset().replace(mass=1.0),
    ],
    ids=["overrides", "mapping", "replace"],
)
def test_unknown_override_name_raises_listing_valid_names(call) -> None:
    with pytest.raises(ValueError) as info:
        call()
    msg = str(info.value)
    assert "mass" in msg
    valid = msg.split("valid names:")[1]
    listed = {s.strip() for s in valid.split(",")}
    assert listed == set(FIELD_NAMES)


def test_known_overrides_are_applied_and_validated() -> None:
    p = resolve_params("reconstructed", {"M": 0.9, "k": 8e3})
    assert (p.M, p.k) == (0.9, 8e3)
    assert resolve_params({"M": 0.9}).M == 0.9
    assert preset().replace(Cf=0.3).Cf == 0.3


@pytest.mark.parametrize("bad", [-1.0, 0.0, math.nan, math.inf], ids=["neg", "zero", "nan", "inf"])
@pytest.mark.parametrize("name", FIELD_NAMES)
def test_non_positive_or_non_finite_value_is_refused_naming_the_field(name, bad) -> None:
    with pytest.raises(ValueError, match=rf"\bparameter {re.escape(name)} = "):
        preset().replace(**{name: bad})


@pytest.mark.parametrize("bad", ["1.0", True, None], ids=["str", "bool", "none"])
def test_non_number_is_refused_naming_the_field(bad) -> None:
    fields = dict(RECONSTRUCTED_SI, M=bad)
    with pytest.raises(ValueError, match=r"\bparameter M = "):
        PAMParams(**fields)


@pytest.mark.parametrize("Ps", [101.3e3, 90e3], ids=["equal", "below"])
def test_supply_not_above_atmosphere_is_refused(Ps) -> None:
    with pytest.raises(ValueError, match=r"Ps = .*Patm = "):
        preset().replace(Ps=Ps)


def test_gamma_not_above_one_is_refused() -> None:
    with pytest.raises(ValueError, match=r"\bgamma\b"):
        preset().replace(gamma=1.0)


def test_braid_beyond_magic_angle_is_refused() -> None:
    # A(0) = (3 L0^2 - b^2) / (4 pi n^2) <= 0 when b >= sqrt(3) L0 (eq 3).
    with pytest.raises(ValueError, match=r"force area A\(0\)"):
        preset().replace(b=math.sqrt(3.0) * preset().L0 * 1.001)


def test_derived_c1_c2_cr_are_0_04041_0_15615_0_5283() -> None:
    p = preset()
    assert p.C1 == pytest.approx(0.04041, rel=2e-4)
    assert p.C2 == pytest.approx(0.15615, rel=2e-4)
    assert p.Cr == pytest.approx(0.5283, rel=2e-4)


def test_as_array_packs_every_field_and_the_derived_constants_at_param_index() -> None:
    p = preset()
    arr = p.as_array()
    assert arr.dtype == np.float64
    assert arr.shape == (len(PARAM_INDEX),)
    assert sorted(PARAM_INDEX.values()) == list(range(len(PARAM_INDEX)))
    for name, i in PARAM_INDEX.items():
        assert arr[i] == getattr(p, name), name
    with pytest.raises(ValueError):
        arr[0] = 1.0  # read-only: the compiled physics must not see a mutated copy


def test_index_constants_match_param_index() -> None:
    constants = {
        name: value
        for name, value in vars(_index).items()
        if name.isupper() and isinstance(value, int)
    }
    assert constants == {name.upper(): i for name, i in PARAM_INDEX.items()}


def test_params_are_frozen() -> None:
    p = preset()
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.M = 1.0  # type: ignore[misc]
    assert p.M == 0.45
