"""Plant parameters: the muscle, the air and the valve, as validated frozen dataclasses.

The presets, and why they differ from the paper's printed values, are on the docs' model
page (docs/model.md, "Parameter presets"). Fields keep the paper's symbols (``M``,
``L0``, ``b``, ...) so that an override reads like the paper
(``gym.make("PAM-Track-v0", params={"M": 0.9})``); every field's unit is in its
docstring. All values are SI: m, kg, s, Pa (absolute unless the name says gauge), K, V.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "PAMParams",
    "PRESETS",
    "PRESET_NAMES",
    "preset",
    "resolve_params",
    "PARAM_INDEX",
]


def _doc(text: str) -> Any:
    return field(metadata={"doc": text})


@dataclass(frozen=True)
class PAMParams:
    """Physical parameters of the muscle, the air and the valve (docs/model.md).

    Derived gas constants ``C1``, ``C2``, ``Cr`` follow the standard forms (the paper's
    eq 11 and Table 2 print typos; docs/model.md, "Every deviation from the paper").
    The set is validated once, at construction: a physically impossible value raises
    ``ValueError`` naming the field, the constraint and what to do.
    """

    M: float = _doc("moving mass of the free end, kg (eq 4)")
    L0: float = _doc("rest length of the muscle, m (eq 1)")
    b: float = _doc("length of one braid fibre, m (eqs 2, 3; L = b cos(theta))")
    n: float = _doc("turns of one braid fibre around the tube, dimensionless (eqs 2, 3)")
    k: float = _doc("linear stiffness, N/m (eq 4)")
    c: float = _doc("viscous damping, N s/m (eq 4)")
    mu: float = _doc("pressure-proportional friction, m s: force mu * v * Pg in N (eq 4)")
    Ps: float = _doc("supply pressure, Pa absolute (eq 13)")
    Patm: float = _doc("atmospheric pressure, Pa absolute (eq 13)")
    R: float = _doc("gas constant of air, J/(kg K) (eq 6)")
    gamma: float = _doc("ratio of specific heats, dimensionless (eqs 8-12)")
    T: float = _doc("air temperature, K (eqs 6, 9, 10)")
    Cf: float = _doc("discharge coefficient of the valve orifice, dimensionless (eqs 9, 10)")
    Kav: float = _doc("valve area gain, m^2/V: A_v = Kav * u (eq 15)")
    u_max: float = _doc("valve command range, V: |u| <= u_max (section before Table 2)")

    def __post_init__(self) -> None:
        _validate(self)

    # --- derived constants (eqs 8-10, standard forms) ---------------------------------
    @property
    def C1(self) -> float:
        """Choked-flow constant sqrt(g/R (2/(g+1))^((g+1)/(g-1))), sqrt(kg K / J) (eq 9)."""
        g = self.gamma
        return math.sqrt(g / self.R * (2.0 / (g + 1.0)) ** ((g + 1.0) / (g - 1.0)))

    @property
    def C2(self) -> float:
        """Unchoked-flow constant sqrt(2 g / (R (g-1))), sqrt(kg K / J) (eqs 10, 12)."""
        g = self.gamma
        return math.sqrt(2.0 * g / (self.R * (g - 1.0)))

    @property
    def Cr(self) -> float:
        """Critical pressure ratio (2/(g+1))^(g/(g-1)), dimensionless (eq 8)."""
        g = self.gamma
        return (2.0 / (g + 1.0)) ** (g / (g - 1.0))

    def replace(self, **overrides: float) -> PAMParams:
        """Return a copy with some fields changed (validated); unknown names are refused.

        :param overrides: field name -> new value, in the field's SI unit.
        """
        return resolve_params(self, overrides)

    def as_array(self) -> np.ndarray:
        """Pack the parameters for the compiled physics, float64, order of ``PARAM_INDEX``."""
        values = [float(getattr(self, name)) for name in _FIELD_NAMES]
        values += [self.C1, self.C2, self.Cr]
        arr = np.array(values, dtype=np.float64)
        arr.setflags(write=False)
        return arr

    def describe(self) -> dict[str, str]:
        """Field name -> documented meaning and unit."""
        return {f.name: f.metadata["doc"] for f in dataclasses.fields(self)}


_FIELD_NAMES: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(PAMParams))
#: Position of each quantity in :meth:`PAMParams.as_array` (the compiled physics' view).
PARAM_INDEX: dict[str, int] = {
    name: i for i, name in enumerate(_FIELD_NAMES + ("C1", "C2", "Cr"))
}


def _validate(p: PAMParams) -> None:
    for name in _FIELD_NAMES:
        value = getattr(p, name)
        if not isinstance(value, (int, float, np.floating, np.integer)) or isinstance(
            value, bool
        ):
            raise ValueError(
                f"parameter {name} = {value!r} must be a real number ({p.describe()[name]})"
            )
        if not math.isfinite(value) or value <= 0.0:
            raise ValueError(
                f"parameter {name} = {value!r} must be finite and > 0 "
                f"({p.describe()[name]}); pass a positive value"
            )
    if p.gamma <= 1.0:
        raise ValueError(f"parameter gamma = {p.gamma} must exceed 1 (air: 1.4)")
    if p.b <= p.L0:
        raise ValueError(
            f"braid fibre length b = {p.b * 1e3:.4g} mm must exceed the rest length "
            f"L0 = {p.L0 * 1e3:.4g} mm: L = b cos(theta) needs b > L, and with b <= L0 the "
            f"chamber volume V(L0) = {_volume(p, p.L0) * 1e6:.4g} cm^3 is not positive "
            "(eq 2). Use preset 'reconstructed' (b = 225 mm) or pass b > L0."
        )
    if p.Ps <= p.Patm:
        raise ValueError(
            f"supply pressure Ps = {p.Ps:.6g} Pa must exceed atmospheric pressure "
            f"Patm = {p.Patm:.6g} Pa (both absolute); pass Ps as an absolute pressure"
        )
    if 3.0 * p.L0**2 <= p.b**2:
        raise ValueError(
            f"force area A(0) = (3 L0^2 - b^2)/(4 pi n^2) is not positive for L0 = "
            f"{p.L0 * 1e3:.4g} mm, b = {p.b * 1e3:.4g} mm (eq 3): the braid angle exceeds "
            "54.7 deg and the muscle cannot pull; pass b < sqrt(3) L0"
        )
    # A(x) > 0 over the workspace: x from 0 to the contraction held at supply pressure.
    x_max = _workspace_max(p)
    if not math.isfinite(x_max) or _area(p, p.L0 - x_max) <= 0.0:
        raise ValueError(
            "the force area A(x) reaches zero inside the workspace at supply pressure "
            f"(k = {p.k:.4g} N/m is too soft for Ps = {p.Ps:.6g} Pa); raise k or lower Ps"
        )


def _volume(p: PAMParams, L: float) -> float:
    return L * (p.b**2 - L**2) / (4.0 * math.pi * p.n**2)  # eq 2


def _area(p: PAMParams, L: float) -> float:
    return (3.0 * L**2 - p.b**2) / (4.0 * math.pi * p.n**2)  # eq 3


def _workspace_max(p: PAMParams) -> float:
    """Contraction held statically at supply pressure (bisection on Pg A(x) = k x)."""
    lo, hi = 0.0, p.L0 - p.b / math.sqrt(3.0)  # A = 0 at L = b / sqrt(3)
    pg = p.Ps - p.Patm
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if pg * _area(p, p.L0 - mid) - p.k * mid > 0.0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


_RECONSTRUCTED: dict[str, float] = {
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

#: Preset values, SI (docs/model.md). ``paper_as_printed`` is kept so that it can be
#: refused with the reason: it violates b > L0.
PRESETS: dict[str, dict[str, float]] = {
    "reconstructed": dict(_RECONSTRUCTED),
    "geometry_fixed": {**_RECONSTRUCTED, "mu": 15.1e-3, "Cf": 0.28},
    # The rig tier's calibration (docs/calibration.md): ``pam-calibrate --out
    # docs/calibration/rig`` fits c, k, mu and Cf at fidelity rig to Table 4 and the
    # step's bounds; these are its calibration.json's values in SI (a test holds them
    # equal).
    "rig_calibrated": {
        **_RECONSTRUCTED,
        "c": 588.7741787323956,
        "k": 9643.184003685621,
        "mu": 0.00010374630032323806,
        "Cf": 0.5003757358763864,
    },
    "paper_as_printed": {
        **_RECONSTRUCTED,
        "b": 22.5e-3,
        "n": 1.0,
        "k": 254e3,
        "mu": 15.1e-3,
        "T": 273.0,
        "Cf": 0.28,
    },
}
PRESET_NAMES: tuple[str, ...] = tuple(PRESETS)


def preset(name: str = "reconstructed") -> PAMParams:
    """Build a named preset (docs/model.md, "Parameter presets").

    :param name: ``reconstructed`` (default), ``geometry_fixed``, ``rig_calibrated``
        (the mechanics and valve fitted at fidelity ``rig``, docs/calibration.md) or
        ``paper_as_printed`` (which is refused: it violates b > L0).
    :raises ValueError: unknown name, or the preset is physically impossible.
    """
    if name not in PRESETS:
        raise ValueError(f"unknown parameter preset {name!r}; valid presets: "
                         + ", ".join(PRESET_NAMES))
    try:
        return PAMParams(**PRESETS[name])
    except ValueError as err:
        raise ValueError(f"preset {name!r} cannot be simulated: {err}") from None


def resolve_params(
    params: PAMParams | str | Mapping[str, float] | None = None,
    overrides: Mapping[str, float] | None = None,
) -> PAMParams:
    """Turn what a user passed into a validated :class:`PAMParams`.

    :param params: a ``PAMParams``, a preset name, a mapping of overrides on top of
        ``reconstructed``, or None (``reconstructed``).
    :param overrides: further field overrides applied on top, SI units.
    :raises ValueError: an unknown field name (the message lists the valid ones) or an
        impossible value.
    :raises TypeError: a value that is not a real number (a bool, None, a string, a
        sequence), naming the field.
    """
    if params is None:
        base = preset("reconstructed")
    elif isinstance(params, PAMParams):
        base = params
    elif isinstance(params, str):
        base = preset(params)
    elif isinstance(params, Mapping):
        base, overrides = preset("reconstructed"), {**params, **(overrides or {})}
    else:
        raise ValueError(
            f"params = {params!r} must be a PAMParams, a preset name "
            f"({', '.join(PRESET_NAMES)}) or a dict of field overrides"
        )
    if not overrides:
        return base
    unknown = sorted(set(overrides) - set(_FIELD_NAMES))
    if unknown:
        raise ValueError(
            f"unknown plant parameter(s) {', '.join(unknown)}; valid names: "
            + ", ".join(_FIELD_NAMES)
        )
    values = {name: _real(name, v) for name, v in overrides.items()}
    return dataclasses.replace(base, **values)


def _real(name: str, value: object) -> float:
    """One override as a float, refusing anything that is not a real number by type."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer,
                                                          np.floating)):
        nominal = preset("reconstructed")
        raise TypeError(
            f"plant parameter {name} = {value!r} ({type(value).__name__}) must be a real "
            f"number ({nominal.describe()[name]}); pass e.g. {name}={getattr(nominal, name)!r}"
        )
    return float(value)
