"""The validated settings of a ``PAM-Track-v0`` env, shared by the scalar and vector env.

Both envs take the same constructor arguments (documented in
:class:`pam_gym.env.PAMTrackEnv`). :func:`resolve_settings` turns the arguments into one
frozen :class:`TrackSettings` and :func:`resolve_reference_spec` checks a reference
(constructor argument or reset option), each raising ``ValueError`` that names the bad
value, the constraint and the fix, so that a bad argument is refused when the env is
made, never on a later step. What ``reset`` and ``step`` take (seeds, options, actions)
is checked in :mod:`pam_gym.inputs`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from pam_gym.dynamics import substeps_for
from pam_gym.kernel import X_MAX_M, X_MIN_M
from pam_gym.lab import LabConfig, resolve_fidelity
from pam_gym.observation import DEFAULT_REWARD_WEIGHTS
from pam_gym.params import PAMParams, resolve_params
from pam_gym.randomization import DomainRandomization, resolve_randomization
from pam_gym.references import DEFAULT_MAX_REST_S, MIN_REST_S, Reference, make_reference
from pam_gym.rig import RigConfig, rig_substeps

__all__ = [
    "MAX_CONTROL_HZ",
    "TrackSettings",
    "resolve_reference_spec",
    "resolve_settings",
]

#: Highest control rate accepted, Hz (the paper's loop runs at 1 kHz).
MAX_CONTROL_HZ = 10_000.0


@dataclass(frozen=True)
class TrackSettings:
    """The validated constructor arguments of a ``PAM-Track-v0`` env (scalar or vector).

    :param params: nominal plant. :param lab: nominal lab elements.
    :param control_hz: control rate, Hz. :param reward_weights: (w_u, w_du).
    :param random_duration_s: length of random references, s.
    :param randomization: per-episode domain randomisation, or None.
    :param error_integral: the observation has the tenth field ``error_integral``
        (:mod:`pam_gym.observation`).
    :param random_max_rest_s: longest rest of the random references' ``moves`` kind, s
        (:func:`pam_gym.references.random_reference`).
    """

    params: PAMParams
    lab: LabConfig
    control_hz: float
    reward_weights: tuple[float, float]
    random_duration_s: float
    randomization: DomainRandomization | None
    error_integral: bool = False
    random_max_rest_s: float = DEFAULT_MAX_REST_S


def _finite_number(name: str, value: Any, hint: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} = {value!r} must be a number; {hint}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} = {value} must be finite; {hint}")
    return value


def resolve_settings(
    fidelity: str | LabConfig,
    params: PAMParams | str | Mapping[str, float] | None,
    control_hz: float,
    randomize: bool | DomainRandomization,
    reward_weights: tuple[float, float],
    random_duration_s: float,
    error_integral: bool = False,
    random_max_rest_s: float = DEFAULT_MAX_REST_S,
) -> TrackSettings:
    """Validate the env's constructor arguments (see :class:`pam_gym.env.PAMTrackEnv`).

    :raises ValueError: naming the bad value, the constraint and the fix.
    """
    plant = resolve_params(params)
    lab = resolve_fidelity(fidelity)
    hz = _finite_number("control_hz", control_hz, "pass the control rate in Hz, e.g. 1000.0")
    if not 0.0 < hz <= MAX_CONTROL_HZ:
        raise ValueError(
            f"control_hz = {hz:g} must lie in (0, {MAX_CONTROL_HZ:g}] Hz; the paper's rig "
            "runs at 1000.0"
        )
    substeps_for(1.0 / hz, plant.as_array())  # refuses a plant no sub-step count can hold
    if isinstance(lab, RigConfig):
        lab.check_plant(plant.u_max)
        if lab.any_on:
            rig_substeps(1.0 / hz, plant.as_array())  # refuses one its delay ring cannot hold
    try:
        w_u, w_du = reward_weights
    except (TypeError, ValueError):
        raise ValueError(
            f"reward_weights = {reward_weights!r} must be a pair (w_u, w_du), e.g. "
            f"{DEFAULT_REWARD_WEIGHTS}"
        ) from None
    weights = []
    for name, w in (("w_u", w_u), ("w_du", w_du)):
        w = _finite_number(f"reward weight {name}", w, "pass a number >= 0")
        if w < 0.0:
            raise ValueError(f"reward weight {name} = {w:g} must be >= 0 (it is a penalty)")
        weights.append(w)
    duration = _finite_number(
        "random_duration_s", random_duration_s, "pass the random references' length in s"
    )
    if round(duration * hz) < 1:
        raise ValueError(
            f"random_duration_s = {duration:g} s is shorter than one control period at "
            f"{hz:g} Hz; pass at least {1.0 / hz:g} s (default 10.0)"
        )
    if not isinstance(error_integral, (bool, np.bool_)):
        raise ValueError(
            f"error_integral = {error_integral!r} must be True or False (whether the "
            "observation has the integral of the measured error)"
        )
    rest = _finite_number(
        "random_max_rest_s", random_max_rest_s,
        f"pass the longest rest of random references in s (default {DEFAULT_MAX_REST_S:g})",
    )
    if rest < MIN_REST_S:
        raise ValueError(
            f"random_max_rest_s = {rest:g} s must be >= {MIN_REST_S:g} s, the shortest rest "
            f"of the random references; pass e.g. 10.0 for rests as long as the paper's"
        )
    return TrackSettings(plant, lab, hz, (weights[0], weights[1]), duration,
                         resolve_randomization(randomize, plant, lab), bool(error_integral),
                         rest)


def resolve_reference_spec(reference: Any, control_hz: float) -> str | Reference:
    """``"random"`` stays a string; a paper id or a Reference becomes a checked Reference.

    :param reference: an id of ``REFERENCE_IDS`` or a :class:`Reference`.
    :param control_hz: control rate, Hz (the reference must last at least one period).
    :raises ValueError: unknown id, wrong type, too short, or starting outside the
        physical range [X_MIN_M, X_MAX_M].
    """
    if isinstance(reference, str) and reference == "random":
        return "random"
    try:
        ref = make_reference(reference)
    except TypeError as err:
        raise ValueError(str(err)) from None
    if round(ref.duration_s * control_hz) < 1:
        raise ValueError(
            f"reference {ref.name!r} lasts {ref.duration_s:g} s, shorter than one control "
            f"period at {control_hz:g} Hz; make it longer or raise control_hz"
        )
    x0 = ref(0.0)[0]
    if not X_MIN_M <= x0 <= X_MAX_M:
        raise ValueError(
            f"reference {ref.name!r} starts at x_D(0) = {x0 * 1e3:.4g} mm, outside the "
            f"physical range [{X_MIN_M * 1e3:g}, {X_MAX_M * 1e3:g}] mm; start it inside"
        )
    return ref

