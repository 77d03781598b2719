"""What a controller sees: the observation vector, field by field, and the reward.

The observation holds only what the rig measures or the controller itself knows (its
reference and its last command); the true state is in ``info``, for scoring only. Each
field is a physical quantity divided by a fixed scale so that it is of order one; the
scales never depend on the plant's parameters. :func:`decode` turns an observation back
into SI units for a classical controller.

=====  ==============  ===================================================  =========  ======
index  name            quantity                                             scale      bounds
=====  ==============  ===================================================  =========  ======
0      x_meas          measured contraction (string potentiometer)          0.04 m     +-2
1      p_meas          measured gauge pressure (transducer)                 340 kPa    +-2
2      x_ref           reference contraction x_D(t)                         0.04 m     +-2
3      v_ref           reference velocity dx_D/dt                           0.1 m/s    +-5
4      a_ref           reference acceleration                               1 m/s^2    +-20
5      j_ref           reference jerk                                       5 m/s^3    +-200
6      error_meas      x_meas - x_ref                                       1 mm       +-100
7      v_meas          (x_meas - previous x_meas) / control period          0.1 m/s    +-100
8      u_prev          the previous action (the command now on the valve)   1          +-1
9      error_integral  only with ``error_integral=True``: the running sum   0.1 mm s   +-100
                       of error_meas * control period since the reset
=====  ==============  ===================================================  =========  ======

The optional field ``error_integral`` (``gym.make("PAM-Track-v0", error_integral=True)``,
observation shape (10,)) is the controller's own integral of the MEASURED error,
``I_k = sum_{i=1..k} (x_meas,i - x_ref,i) * dt`` in m s (``I_0 = 0`` at the reset,
``dt = 1 / control_hz``), the integral action a classical PI controller keeps. It lets a
policy hold a position over a long rest against a steady bias. It is scaled by 0.1 mm s
(so a 0.1 mm offset held for 1 s reads 1) and the sum itself is clamped to +-10 mm s
(the bound; anti-windup: the sum never runs on beyond what the observation can show, so it
comes back as soon as the error changes sign). Without the option the observation is the
nine fields above, exactly as before.

A residual policy (``pismc+ppo``, :mod:`pam_gym.baselines.residual`) sees one more field
after these, :data:`BASE_COMMAND_FIELD`: the command of the controller it corrects
(PISMC) at that instant divided by u_max = 2.5 V, i.e. the action PISMC asks for, in
[-1, 1] (:func:`residual_observation_size`: 10, or 11 with the error integral).

Reward (per step, dimensionless): ``r = -|x - x_D| / 1 mm - w_u a^2 - w_du (a - a_prev)^2``
with the TRUE contraction ``x``, action ``a`` in [-1, 1], default ``w_u = 0.01`` and
``w_du = 0.05``: tracking error first, a small effort and chatter term.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

__all__ = [
    "OBS_FIELDS",
    "OBS_INDEX",
    "OBS_SCALES",
    "OBS_BOUNDS",
    "OBS_SIZE",
    "OBS_X_MEAS",
    "OBS_P_MEAS",
    "OBS_X_REF",
    "OBS_V_REF",
    "OBS_A_REF",
    "OBS_J_REF",
    "OBS_ERROR_MEAS",
    "OBS_V_MEAS",
    "OBS_U_PREV",
    "OBS_ERROR_INTEGRAL",
    "ERROR_INTEGRAL_FIELD",
    "ERROR_INTEGRAL_SCALE",
    "ERROR_INTEGRAL_LIMIT",
    "BASE_COMMAND_FIELD",
    "BASE_COMMAND_SCALE",
    "residual_observation_size",
    "observation_fields",
    "observation_size",
    "observation_bounds",
    "error_integral_step",
    "Measurement",
    "decode",
    "fill_observation",
    "fill_error_integral",
    "reward",
    "DEFAULT_REWARD_WEIGHTS",
]

#: (name, scale in SI, unit of the scaled quantity, bound of the scaled value)
OBS_FIELDS: tuple[tuple[str, float, str, float], ...] = (
    ("x_meas", 0.04, "m", 2.0),
    ("p_meas", 340e3, "Pa gauge", 2.0),
    ("x_ref", 0.04, "m", 2.0),
    ("v_ref", 0.1, "m/s", 5.0),
    ("a_ref", 1.0, "m/s^2", 20.0),
    ("j_ref", 5.0, "m/s^3", 200.0),
    ("error_meas", 1e-3, "m", 100.0),
    ("v_meas", 0.1, "m/s", 100.0),
    ("u_prev", 1.0, "action", 1.0),
)
OBS_SIZE = len(OBS_FIELDS)
#: Field name -> its index in the observation.
OBS_INDEX: dict[str, int] = {f[0]: i for i, f in enumerate(OBS_FIELDS)}
#: Scale of each field, SI units (the observation is the quantity divided by it).
OBS_SCALES = np.array([f[1] for f in OBS_FIELDS], dtype=np.float64)
#: Bound of each scaled field: the observation space is [-OBS_BOUNDS, OBS_BOUNDS].
OBS_BOUNDS = np.array([f[3] for f in OBS_FIELDS], dtype=np.float32)
OBS_SCALES.setflags(write=False)
OBS_BOUNDS.setflags(write=False)

# The index of each field, as plain integers that numba folds into the compiled code.
OBS_X_MEAS = OBS_INDEX["x_meas"]
OBS_P_MEAS = OBS_INDEX["p_meas"]
OBS_X_REF = OBS_INDEX["x_ref"]
OBS_V_REF = OBS_INDEX["v_ref"]
OBS_A_REF = OBS_INDEX["a_ref"]
OBS_J_REF = OBS_INDEX["j_ref"]
OBS_ERROR_MEAS = OBS_INDEX["error_meas"]
OBS_V_MEAS = OBS_INDEX["v_meas"]
OBS_U_PREV = OBS_INDEX["u_prev"]

#: The optional tenth field (name, scale in SI, unit, bound): the integral of the measured
#: error, m s (module docs), present only with ``error_integral=True``.
ERROR_INTEGRAL_FIELD: tuple[str, float, str, float] = ("error_integral", 1e-4, "m s", 100.0)
#: Its index in an observation that has it (after the nine fields of :data:`OBS_FIELDS`).
OBS_ERROR_INTEGRAL = OBS_SIZE
#: Its scale, m s (0.1 mm s).
ERROR_INTEGRAL_SCALE = ERROR_INTEGRAL_FIELD[1]
#: The clamp of the running sum itself, m s (the bound times the scale: 10 mm s).
ERROR_INTEGRAL_LIMIT = ERROR_INTEGRAL_FIELD[3] * ERROR_INTEGRAL_FIELD[1]


#: A residual policy's last field (name, scale in SI, unit, bound): the corrected
#: controller's command, V, divided by u_max = 2.5 V (the action it asks for).
BASE_COMMAND_FIELD: tuple[str, float, str, float] = ("base_command", 2.5, "V", 1.0)
#: Its scale, V: the valve's range u_max, which the env maps the action 1 onto.
BASE_COMMAND_SCALE = BASE_COMMAND_FIELD[1]


def residual_observation_size(error_integral: bool = False) -> int:
    """Length of a residual policy's observation: :func:`observation_size` plus
    :data:`BASE_COMMAND_FIELD` (10, or 11 with ``error_integral``)."""
    return observation_size(error_integral) + 1


def observation_fields(error_integral: bool = False) -> tuple[tuple[str, float, str, float], ...]:
    """The fields of an observation, in order: :data:`OBS_FIELDS`, plus
    :data:`ERROR_INTEGRAL_FIELD` with ``error_integral``."""
    return (*OBS_FIELDS, ERROR_INTEGRAL_FIELD) if error_integral else OBS_FIELDS


def observation_size(error_integral: bool = False) -> int:
    """Length of an observation: 9, or 10 with ``error_integral``."""
    return OBS_SIZE + 1 if error_integral else OBS_SIZE


def observation_bounds(error_integral: bool = False) -> np.ndarray:
    """Bounds of the scaled fields (float32): the observation space is [-b, b]."""
    return np.array([f[3] for f in observation_fields(error_integral)], dtype=np.float32)

DEFAULT_REWARD_WEIGHTS: tuple[float, float] = (0.01, 0.05)
_ERR_SCALE = 1e-3  # m, the reward's error unit


class Measurement(NamedTuple):
    """An observation in SI units (see the module table)."""

    x_meas: float  #: measured contraction, m
    p_meas: float  #: measured gauge pressure, Pa
    x_ref: float  #: reference contraction, m
    v_ref: float  #: reference velocity, m/s
    a_ref: float  #: reference acceleration, m/s^2
    j_ref: float  #: reference jerk, m/s^3
    error_meas: float  #: measured tracking error x_meas - x_ref, m
    v_meas: float  #: backward-difference velocity of the measured position, m/s
    u_prev: float  #: previous action, in [-1, 1]


def decode(obs: np.ndarray) -> Measurement:
    """One observation (shape (9,)) -> :class:`Measurement` in SI units.

    For a batch (shape (n, 9)) each field is an array of shape (n,). An observation with
    the error integral (shape (10,) or (n, 10)) decodes its nine fields; the integral is
    ``obs[..., OBS_ERROR_INTEGRAL] * ERROR_INTEGRAL_SCALE`` in m s.
    """
    arr = np.asarray(obs, dtype=np.float64)
    if arr.shape[-1:] == (OBS_SIZE + 1,):
        arr = arr[..., :OBS_SIZE]
    si = arr * OBS_SCALES
    if si.ndim == 1:
        return Measurement(*(float(v) for v in si))
    return Measurement(*si.T)


@njit(cache=True, inline="always")
def fill_observation(out, x_meas, p_meas_gauge, x_ref, v_ref, a_ref, j_ref, v_meas, u_prev):
    """Write the scaled observation (module table) into ``out`` (float32, shape (9,)).

    Inputs in SI units: m, Pa gauge, m, m/s, m/s^2, m/s^3, m/s, and the action.
    ``OBS_SCALES`` and ``OBS_BOUNDS`` are global arrays, which numba compiles in as
    constants.
    """
    out[OBS_X_MEAS] = x_meas / OBS_SCALES[OBS_X_MEAS]
    out[OBS_P_MEAS] = p_meas_gauge / OBS_SCALES[OBS_P_MEAS]
    out[OBS_X_REF] = x_ref / OBS_SCALES[OBS_X_REF]
    out[OBS_V_REF] = v_ref / OBS_SCALES[OBS_V_REF]
    out[OBS_A_REF] = a_ref / OBS_SCALES[OBS_A_REF]
    out[OBS_J_REF] = j_ref / OBS_SCALES[OBS_J_REF]
    out[OBS_ERROR_MEAS] = (x_meas - x_ref) / OBS_SCALES[OBS_ERROR_MEAS]
    out[OBS_V_MEAS] = v_meas / OBS_SCALES[OBS_V_MEAS]
    out[OBS_U_PREV] = u_prev / OBS_SCALES[OBS_U_PREV]
    for i in range(OBS_SIZE):  # keep inside the documented bounds
        b = OBS_BOUNDS[i]
        if out[i] > b:
            out[i] = b
        elif out[i] < -b:
            out[i] = -b


@njit(cache=True, inline="always")
def error_integral_step(integral, error, dt):
    """The running sum of the measured error after one more period, m s: ``integral +
    error * dt`` clamped to +-:data:`ERROR_INTEGRAL_LIMIT` (anti-windup, module docs).

    :param integral: the sum so far, m s. :param error: x_meas - x_ref, m.
    :param dt: the control period, s.
    """
    i = integral + error * dt
    if i > ERROR_INTEGRAL_LIMIT:
        return ERROR_INTEGRAL_LIMIT
    if i < -ERROR_INTEGRAL_LIMIT:
        return -ERROR_INTEGRAL_LIMIT
    return i


@njit(cache=True, inline="always")
def fill_error_integral(out, integral):
    """Write the scaled error integral into ``out[9]`` if the observation has that field
    (length 10); an observation of the nine default fields is left as it is.

    :param integral: the running sum, m s, already clamped by :func:`error_integral_step`.
    """
    if out.shape[0] > OBS_SIZE:
        out[OBS_ERROR_INTEGRAL] = integral / ERROR_INTEGRAL_SCALE


@njit(cache=True, inline="always")
def reward(x_true, x_ref, action, action_prev, w_u, w_du):
    """Per-step reward -|x - x_D| / 1 mm - w_u a^2 - w_du (a - a_prev)^2 (module docs).

    :param x_true: true contraction, m. :param x_ref: reference, m.
    :param action: action in [-1, 1]. :param action_prev: previous action.
    """
    da = action - action_prev
    return -abs(x_true - x_ref) / _ERR_SCALE - w_u * action * action - w_du * da * da
