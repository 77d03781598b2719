"""What a controller of ``PAM-Joint-v0`` sees: the observation, field by field, and the reward.

The joint's counterpart of :mod:`pam_gym.observation`, defined once here: the kernel
(:mod:`pam_gym.joint_kernel`) writes it, the envs take their spaces from it and a
controller reads its fields by :data:`JOINT_OBS_INDEX` or :func:`decode_joint`. It holds only
what the lab measures (the angle encoder, both pressure sensors) or what the controller
itself knows (its reference and its last two commands); the true state is in ``info``,
for scoring only.

Each field is a physical quantity divided by a fixed scale. The scales are
PAM-Track-v0's, carried through the default pulley: a length scale of PAM-Track-v0
divided by r = 20 mm (:data:`SCALE_PULLEY_M`) is the angle scale here (0.04 m -> 2 rad,
0.1 m/s -> 5 rad/s, 1 mm -> 0.05 rad), so that 1 on the angle fields is the same cable
travel as 1 on the linear rig's. The scales never depend on the joint's parameters (a
randomised pulley keeps them). The bounds are PAM-Track-v0's.

=====  ==============  ===================================================  ==========  ======
index  name            quantity                                             scale       bounds
=====  ==============  ===================================================  ==========  ======
0      theta_meas      measured joint angle (encoder), 0 hanging down       2 rad       +-2
1      p1_meas         measured gauge pressure of muscle 1                  340 kPa     +-2
2      p2_meas         measured gauge pressure of muscle 2                  340 kPa     +-2
3      theta_ref       reference angle theta_D(t)                           2 rad       +-2
4      omega_ref       reference rate d theta_D / dt                        5 rad/s     +-5
5      alpha_ref       reference angular acceleration                       50 rad/s^2  +-20
6      jerk_ref        reference angular jerk                               250 rad/s^3 +-200
7      error_meas      theta_meas - theta_ref                               0.05 rad    +-100
8      omega_meas      (theta_meas - previous theta_meas) / period          5 rad/s     +-100
9      u1_prev         the previous action on valve 1 (0 at reset)          1           +-1
10     u2_prev         the previous action on valve 2 (0 at reset)          1           +-1
=====  ==============  ===================================================  ==========  ======

Muscle 1 shortens as theta grows (:mod:`pam_gym.joint_dynamics`), so filling it (a
positive action on valve 1) and venting muscle 2 turns the link towards positive theta.

Reward (per step, dimensionless), PAM-Track-v0's form on the angle::

    r = -|theta - theta_D| / 0.05 rad - w_u (a1^2 + a2^2)
        - w_du ((a1 - a1_prev)^2 + (a2 - a2_prev)^2)

with the TRUE angle, the clipped actions and the weights ``(w_u, w_du) = (0.01, 0.05)``
(:data:`pam_gym.observation.DEFAULT_REWARD_WEIGHTS`). The error scale
:data:`REWARD_ANGLE_SCALE_RAD` = 0.05 rad is 1 mm of cable at the default pulley: 1 mm
of error costs 1 per step, as on the linear rig.

Termination. The step on which the joint leaves its range (either contraction outside
[0, workspace]) also subtracts :func:`termination_penalty`: every step from this one to
the episode's end at the lowest reward an in-range step can have,
2 theta_lim / 0.05 rad + 2 w_u + 8 w_du, with theta_lim = min(x0, x_ws - x0) / r the
range's half-width (:func:`pam_gym.joint_dynamics.range_limit`; |theta - theta_D| <
2 theta_lim while both are in range, a1^2 + a2^2 <= 2, each (a - a_prev)^2 <= 4).
Without it every reward is negative, so leaving the range early would end the costs and
an agent would learn to terminate. With it, an episode that terminates returns less than
it would have by staying in range to its end, whatever it did there.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from pam_gym.observation import DEFAULT_REWARD_WEIGHTS, OBS_FIELDS

__all__ = [
    "SCALE_PULLEY_M",
    "JOINT_OBS_FIELDS",
    "JOINT_OBS_INDEX",
    "JOINT_OBS_SCALES",
    "JOINT_OBS_BOUNDS",
    "JOINT_OBS_SIZE",
    "OBS_THETA_MEAS",
    "OBS_P1_MEAS",
    "OBS_P2_MEAS",
    "OBS_THETA_REF",
    "OBS_OMEGA_REF",
    "OBS_ALPHA_REF",
    "OBS_JERK_REF",
    "OBS_ERROR_MEAS",
    "OBS_OMEGA_MEAS",
    "OBS_U1_PREV",
    "OBS_U2_PREV",
    "REWARD_ANGLE_SCALE_RAD",
    "DEFAULT_REWARD_WEIGHTS",
    "JointMeasurement",
    "joint_observation_bounds",
    "decode_joint",
    "fill_joint_observation",
    "joint_reward",
    "termination_penalty",
]

#: The pulley radius through which PAM-Track-v0's length scales become angle scales, m
#: (the default joint's r).
SCALE_PULLEY_M = 20e-3

_TRACK = {f[0]: f for f in OBS_FIELDS}


def _angle_field(name: str, track_name: str, unit: str) -> tuple[str, float, str, float]:
    _, scale, _, bound = _TRACK[track_name]
    return (name, scale / SCALE_PULLEY_M, unit, bound)


#: (name, scale in SI, unit of the scaled quantity, bound of the scaled value)
JOINT_OBS_FIELDS: tuple[tuple[str, float, str, float], ...] = (
    _angle_field("theta_meas", "x_meas", "rad"),
    ("p1_meas", *_TRACK["p_meas"][1:]),
    ("p2_meas", *_TRACK["p_meas"][1:]),
    _angle_field("theta_ref", "x_ref", "rad"),
    _angle_field("omega_ref", "v_ref", "rad/s"),
    _angle_field("alpha_ref", "a_ref", "rad/s^2"),
    _angle_field("jerk_ref", "j_ref", "rad/s^3"),
    _angle_field("error_meas", "error_meas", "rad"),
    _angle_field("omega_meas", "v_meas", "rad/s"),
    ("u1_prev", *_TRACK["u_prev"][1:]),
    ("u2_prev", *_TRACK["u_prev"][1:]),
)
JOINT_OBS_SIZE = len(JOINT_OBS_FIELDS)
#: Field name -> its index in the observation.
JOINT_OBS_INDEX: dict[str, int] = {f[0]: i for i, f in enumerate(JOINT_OBS_FIELDS)}
#: Scale of each field, SI units (the observation is the quantity divided by it).
JOINT_OBS_SCALES = np.array([f[1] for f in JOINT_OBS_FIELDS], dtype=np.float64)
#: Bound of each scaled field: the observation space is [-JOINT_OBS_BOUNDS, JOINT_OBS_BOUNDS].
JOINT_OBS_BOUNDS = np.array([f[3] for f in JOINT_OBS_FIELDS], dtype=np.float32)
JOINT_OBS_SCALES.setflags(write=False)
JOINT_OBS_BOUNDS.setflags(write=False)

# Plain integers that numba folds into the compiled code.
OBS_THETA_MEAS = JOINT_OBS_INDEX["theta_meas"]
OBS_P1_MEAS = JOINT_OBS_INDEX["p1_meas"]
OBS_P2_MEAS = JOINT_OBS_INDEX["p2_meas"]
OBS_THETA_REF = JOINT_OBS_INDEX["theta_ref"]
OBS_OMEGA_REF = JOINT_OBS_INDEX["omega_ref"]
OBS_ALPHA_REF = JOINT_OBS_INDEX["alpha_ref"]
OBS_JERK_REF = JOINT_OBS_INDEX["jerk_ref"]
OBS_ERROR_MEAS = JOINT_OBS_INDEX["error_meas"]
OBS_OMEGA_MEAS = JOINT_OBS_INDEX["omega_meas"]
OBS_U1_PREV = JOINT_OBS_INDEX["u1_prev"]
OBS_U2_PREV = JOINT_OBS_INDEX["u2_prev"]

#: The reward's unit of angle error, rad: 1 mm of cable at the default pulley.
REWARD_ANGLE_SCALE_RAD = 1e-3 / SCALE_PULLEY_M


def joint_observation_bounds() -> np.ndarray:
    """Bounds of the scaled fields (float32, a copy): the observation space is [-b, b]."""
    return JOINT_OBS_BOUNDS.copy()


class JointMeasurement(NamedTuple):
    """An observation of ``PAM-Joint-v0`` in SI units (see the module table)."""

    theta_meas: float  #: measured angle, rad
    p1_meas: float  #: measured gauge pressure of muscle 1, Pa
    p2_meas: float  #: measured gauge pressure of muscle 2, Pa
    theta_ref: float  #: reference angle, rad
    omega_ref: float  #: reference rate, rad/s
    alpha_ref: float  #: reference angular acceleration, rad/s^2
    jerk_ref: float  #: reference angular jerk, rad/s^3
    error_meas: float  #: measured tracking error theta_meas - theta_ref, rad
    omega_meas: float  #: backward-difference rate of the measured angle, rad/s
    u1_prev: float  #: previous action on valve 1, in [-1, 1]
    u2_prev: float  #: previous action on valve 2, in [-1, 1]


def decode_joint(obs: np.ndarray) -> JointMeasurement:
    """One observation (shape (11,)) -> :class:`JointMeasurement` in SI units; for a batch
    (shape (n, 11)) each field is an array of shape (n,).

    :raises ValueError: the last axis is not of length 11.
    """
    arr = np.asarray(obs, dtype=np.float64)
    if arr.shape[-1:] != (JOINT_OBS_SIZE,):
        raise ValueError(f"a PAM-Joint-v0 observation has {JOINT_OBS_SIZE} fields on its last "
                         f"axis; got shape {arr.shape}")
    si = arr * JOINT_OBS_SCALES
    if si.ndim == 1:
        return JointMeasurement(*(float(v) for v in si))
    return JointMeasurement(*np.moveaxis(si, -1, 0))


@njit(cache=True, inline="always")
def fill_joint_observation(out, theta_meas, p1_gauge, p2_gauge, theta_ref, omega_ref,
                           alpha_ref, jerk_ref, omega_meas, u1_prev, u2_prev):
    """Write the scaled observation (module table) into ``out`` (float32, shape (11,)).

    Inputs in SI units: rad, Pa gauge, Pa gauge, rad, rad/s, rad/s^2, rad/s^3, rad/s, and
    the two actions. Every field is clipped to its bound.
    """
    out[OBS_THETA_MEAS] = theta_meas / JOINT_OBS_SCALES[OBS_THETA_MEAS]
    out[OBS_P1_MEAS] = p1_gauge / JOINT_OBS_SCALES[OBS_P1_MEAS]
    out[OBS_P2_MEAS] = p2_gauge / JOINT_OBS_SCALES[OBS_P2_MEAS]
    out[OBS_THETA_REF] = theta_ref / JOINT_OBS_SCALES[OBS_THETA_REF]
    out[OBS_OMEGA_REF] = omega_ref / JOINT_OBS_SCALES[OBS_OMEGA_REF]
    out[OBS_ALPHA_REF] = alpha_ref / JOINT_OBS_SCALES[OBS_ALPHA_REF]
    out[OBS_JERK_REF] = jerk_ref / JOINT_OBS_SCALES[OBS_JERK_REF]
    out[OBS_ERROR_MEAS] = (theta_meas - theta_ref) / JOINT_OBS_SCALES[OBS_ERROR_MEAS]
    out[OBS_OMEGA_MEAS] = omega_meas / JOINT_OBS_SCALES[OBS_OMEGA_MEAS]
    out[OBS_U1_PREV] = u1_prev / JOINT_OBS_SCALES[OBS_U1_PREV]
    out[OBS_U2_PREV] = u2_prev / JOINT_OBS_SCALES[OBS_U2_PREV]
    for i in range(JOINT_OBS_SIZE):  # keep inside the documented bounds
        b = JOINT_OBS_BOUNDS[i]
        if out[i] > b:
            out[i] = b
        elif out[i] < -b:
            out[i] = -b


@njit(cache=True, inline="always")
def joint_reward(theta, theta_ref, a1, a2, a1_prev, a2_prev, w_u, w_du):
    """Per-step reward (module docs), dimensionless.

    :param theta: true angle, rad. :param theta_ref: reference, rad.
    :param a1, a2: the clipped actions in [-1, 1]. :param a1_prev, a2_prev: the previous ones.
    :param w_u, w_du: weights of the effort and the chatter terms.
    """
    d1 = a1 - a1_prev
    d2 = a2 - a2_prev
    return (-abs(theta - theta_ref) / REWARD_ANGLE_SCALE_RAD - w_u * (a1 * a1 + a2 * a2)
            - w_du * (d1 * d1 + d2 * d2))


@njit(cache=True, inline="always")
def termination_penalty(steps_left, range_limit_rad, w_u, w_du):
    """What the terminating step's reward also subtracts (module docs), dimensionless:
    ``steps_left * (2 range_limit_rad / REWARD_ANGLE_SCALE_RAD + 2 w_u + 8 w_du)``.

    :param steps_left: the terminating step and the steps after it (the episode's length
        minus the steps taken before it). :param range_limit_rad: theta_lim, rad.
    :param w_u, w_du: the reward's weights.
    """
    return steps_left * (2.0 * range_limit_rad / REWARD_ANGLE_SCALE_RAD + 2.0 * w_u
                         + 8.0 * w_du)
