"""The validated settings of a ``PAM-Joint-v0`` env and what one reset draws.

The scalar env (:class:`pam_gym.joint_env.PAMJointEnv`) and the vector env
(:class:`pam_gym.joint_vector_env.PAMJointVectorEnv`) take the same constructor arguments.
:func:`resolve_joint_settings` turns them into one frozen :class:`JointSettings` and
:func:`resolve_joint_reference_spec` checks a reference (constructor argument or reset
option), each raising ``ValueError`` that names the bad value, the constraint and the fix,
so that a bad argument is refused when the env is made.

:func:`draw_joint_episode` takes everything random about an episode from the env's
Generator in one fixed order, which both envs share (as :func:`pam_gym.episode.draw_episode`
does for PAM-Track-v0): (1) the joint and lab, if randomised
(:meth:`pam_gym.joint_randomization.JointRandomization.sample`); (2) the reference, if
``"random"`` (:func:`pam_gym.joint_references.random_joint_reference`); (3) the first
noise block (:data:`pam_gym.joint_kernel.NOISE_BLOCK` x 3 standard normals), if the
sensors are noisy. So env i of a vector env seeded ``s`` draws exactly what a scalar env
seeded ``s + i`` draws.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from pam_gym.episode import fill_noise
from pam_gym.joint import CO_CONTRACTION_PA, JointParams, holding_pressures, resolve_joint_params
from pam_gym.joint_dynamics import joint_substeps
from pam_gym.joint_lab import JointLabConfig, resolve_joint_fidelity
from pam_gym.joint_observation import DEFAULT_REWARD_WEIGHTS
from pam_gym.joint_randomization import JointRandomization, resolve_joint_randomization
from pam_gym.joint_references import (
    JOINT_REFERENCE_IDS,
    paper_joint_reference,
    random_joint_reference,
)
from pam_gym.params import PAMParams
from pam_gym.references import DEFAULT_MAX_REST_S, MIN_REST_S, Reference
from pam_gym.settings import MAX_CONTROL_HZ

__all__ = [
    "JointSettings",
    "JointEpisode",
    "resolve_joint_settings",
    "resolve_joint_reference_spec",
    "draw_joint_episode",
    "rest_state",
]


@dataclass(frozen=True)
class JointSettings:
    """The validated constructor arguments of a ``PAM-Joint-v0`` env (scalar or vector).

    :param joint: the nominal joint. :param lab: the nominal lab elements.
    :param control_hz: control rate, Hz. :param reward_weights: (w_u, w_du).
    :param random_duration_s: length of random references, s.
    :param randomization: per-episode randomisation, or None.
    :param random_max_rest_s: longest rest of random ``moves`` references, s.
    :param co_contraction_pa: the sum of both gauge pressures at reset, Pa.
    """

    joint: JointParams
    lab: JointLabConfig
    control_hz: float
    reward_weights: tuple[float, float]
    random_duration_s: float
    randomization: JointRandomization | None
    random_max_rest_s: float
    co_contraction_pa: float


@dataclass(frozen=True)
class JointEpisode:
    """What one reset drew.

    :param reference: the angle reference, rad. :param joint: the joint.
    :param lab: the lab. :param n_steps: episode length, steps.
    :param has_noise: whether the sensors are noisy (the noise block is drawn).
    :param rest: the state at reset (:func:`rest_state`).
    """

    reference: Reference
    joint: JointParams
    lab: JointLabConfig
    n_steps: int
    has_noise: bool
    rest: tuple[float, float, float]


def _finite_number(name: str, value: Any, hint: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} = {value!r} must be a number; {hint}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} = {value} must be finite; {hint}")
    return value


def resolve_joint_settings(
    fidelity: str | JointLabConfig,
    params: JointParams | Mapping[str, Any] | str | PAMParams | None,
    control_hz: float,
    randomize: bool | JointRandomization,
    reward_weights: tuple[float, float],
    random_duration_s: float,
    random_max_rest_s: float,
    co_contraction_pa: float,
) -> JointSettings:
    """Validate the env's constructor arguments (see :class:`pam_gym.joint_env.PAMJointEnv`).

    ``params`` is a :class:`JointParams`, a dict of its field overrides, None (the
    default joint), or a muscle preset name or :class:`PAMParams` (the default joint on
    those muscles).

    :raises ValueError: naming the bad value, the constraint and the fix.
    """
    if isinstance(params, (str, PAMParams)):
        joint = JointParams(muscle=params)
    else:
        joint = resolve_joint_params(params)
    lab = resolve_joint_fidelity(fidelity)
    hz = _finite_number("control_hz", control_hz, "pass the control rate in Hz, e.g. 1000.0")
    if not 0.0 < hz <= MAX_CONTROL_HZ:
        raise ValueError(f"control_hz = {hz:g} must lie in (0, {MAX_CONTROL_HZ:g}] Hz; the "
                         "paper's rig runs at 1000.0")
    joint_substeps(1.0 / hz, joint.muscle.as_array(), joint.as_array())
    try:
        w_u, w_du = reward_weights
    except (TypeError, ValueError):
        raise ValueError(f"reward_weights = {reward_weights!r} must be a pair (w_u, w_du), "
                         f"e.g. {DEFAULT_REWARD_WEIGHTS}") from None
    weights = []
    for name, w in (("w_u", w_u), ("w_du", w_du)):
        w = _finite_number(f"reward weight {name}", w, "pass a number >= 0")
        if w < 0.0:
            raise ValueError(f"reward weight {name} = {w:g} must be >= 0 (it is a penalty)")
        weights.append(w)
    duration = _finite_number("random_duration_s", random_duration_s,
                              "pass the random references' length in s")
    if round(duration * hz) < 1:
        raise ValueError(f"random_duration_s = {duration:g} s is shorter than one control "
                         f"period at {hz:g} Hz; pass at least {1.0 / hz:g} s (default 10.0)")
    rest = _finite_number("random_max_rest_s", random_max_rest_s,
                          f"pass the longest rest of random references in s (default "
                          f"{DEFAULT_MAX_REST_S:g})")
    if rest < MIN_REST_S:
        raise ValueError(f"random_max_rest_s = {rest:g} s must be >= {MIN_REST_S:g} s, the "
                         "shortest rest of the random references")
    s = _finite_number("co_contraction_pa", co_contraction_pa,
                       f"pass the sum of both gauge pressures in Pa, e.g. {CO_CONTRACTION_PA:g}")
    for theta in (-joint.theta_max, joint.theta_max):
        try:
            holding_pressures(joint, theta, s)
        except ValueError as err:
            raise ValueError(f"co_contraction_pa = {s:g} cannot hold the joint at rest over "
                             f"+-theta_max: {err}") from None
    randomization = resolve_joint_randomization(randomize, joint, s)
    return JointSettings(joint, lab, hz, (weights[0], weights[1]), duration, randomization,
                         rest, s)


def resolve_joint_reference_spec(reference: Any, settings: JointSettings) -> str | Reference:
    """``"random"`` stays a string; a paper id becomes its mapped Reference (rad); a
    :class:`Reference` is taken as an angle reference in rad.

    :raises ValueError: an unknown id or another type, a reference shorter than a control
        period, or one that starts outside +-theta_max (it could not start at rest).
    """
    if isinstance(reference, str):
        if reference == "random":
            return "random"
        if reference not in JOINT_REFERENCE_IDS:
            raise ValueError(f"unknown reference {reference!r}; valid ids: "
                             + ", ".join(JOINT_REFERENCE_IDS)
                             + " (or a pam_gym.references.Reference in rad)")
        ref = paper_joint_reference(reference, settings.joint)
    elif isinstance(reference, Reference):
        ref = reference
    else:
        raise ValueError(f"reference = {reference!r} must be an id of "
                         + ", ".join(JOINT_REFERENCE_IDS)
                         + " or a pam_gym.references.Reference in rad")
    hz = settings.control_hz
    if round(ref.duration_s * hz) < 1:
        raise ValueError(f"reference {ref.name!r} lasts {ref.duration_s:g} s, shorter than one "
                         f"control period at {hz:g} Hz; make it longer or raise control_hz")
    theta0 = ref(0.0)[0]
    tmax = settings.joint.theta_max
    if not abs(theta0) <= tmax:
        raise ValueError(f"reference {ref.name!r} starts at theta_D(0) = {theta0:.4g} rad, "
                         f"outside +-theta_max = +-{tmax:.4g} rad, where the joint cannot "
                         "start at rest; start it inside (a joint reference is in rad)")
    return ref


def rest_state(joint: JointParams, theta: float,
               co_contraction_pa: float) -> tuple[float, float, float]:
    """The state an episode starts from: at rest at ``theta`` with the holding pressures.

    :return: (theta rad, P1 Pa absolute, P2 Pa absolute), from
        :func:`pam_gym.joint.holding_pressures` at the co-contraction.
    """
    # the ends of a random reference are +-theta_max up to a float's rounding
    theta = max(-joint.theta_max, min(joint.theta_max, float(theta)))
    g1, g2 = holding_pressures(joint, theta, co_contraction_pa)
    return theta, g1 + joint.muscle.Patm, g2 + joint.muscle.Patm


def draw_joint_episode(settings: JointSettings, reference_spec: str | Reference,
                       rng: np.random.Generator, noise: np.ndarray) -> JointEpisode:
    """Draw a new episode from ``rng`` in the fixed order both envs share (module docs).

    :param settings: the env's settings. :param reference_spec: ``"random"`` or a Reference.
    :param rng: the env's generator. :param noise: the env's noise block (NOISE_BLOCK, 3),
        written.
    """
    if settings.randomization is not None:
        joint, lab = settings.randomization.sample(rng, settings.joint, settings.lab)
    else:
        joint, lab = settings.joint, settings.lab
    if isinstance(reference_spec, Reference):
        reference = reference_spec
    else:
        reference = random_joint_reference(rng, settings.joint, settings.random_duration_s,
                                           settings.random_max_rest_s)
    has_noise = lab.angle_noise_rad > 0.0 or lab.pressure_noise_pa > 0.0
    fill_noise(rng, noise, has_noise)
    n_steps = round(reference.duration_s * settings.control_hz)
    rest = rest_state(joint, reference(0.0)[0], settings.co_contraction_pa)
    return JointEpisode(reference, joint, lab, n_steps, has_noise, rest)
