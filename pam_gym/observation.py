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
=====  ==============  ===================================================  =========  ======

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
    "Measurement",
    "decode",
    "fill_observation",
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

    For a batch (shape (n, 9)) each field is an array of shape (n,).
    """
    si = np.asarray(obs, dtype=np.float64) * OBS_SCALES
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
def reward(x_true, x_ref, action, action_prev, w_u, w_du):
    """Per-step reward -|x - x_D| / 1 mm - w_u a^2 - w_du (a - a_prev)^2 (module docs).

    :param x_true: true contraction, m. :param x_ref: reference, m.
    :param action: action in [-1, 1]. :param action_prev: previous action.
    """
    da = action - action_prev
    return -abs(x_true - x_ref) / _ERR_SCALE - w_u * action * action - w_du * da * da
