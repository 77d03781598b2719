"""The joint's differential drive: one position command onto PAM-Joint-v0's two valves.

Every position law on the joint (:mod:`pam_gym.controllers.joint_position`) drives the
pair the standard way: its command ``u`` (V) is applied differentially and a
pressure-sum loop sets the common command ``u_c`` (V) that holds the co-contraction:

.. math::

    u_1 = \\mathrm{clip}(u_c + u, \\pm u_{max}), \\qquad
    u_2 = \\mathrm{clip}(u_c - u, \\pm u_{max})

.. math::

    u_c = \\mathrm{clip}\\Big(-K_{P,\\Sigma}\\,\\varepsilon
          - K_{I,\\Sigma} \\textstyle\\int \\varepsilon\\,dt, \\; \\pm u_{max}\\Big),
    \\qquad \\varepsilon = P_{g,1} + P_{g,2} - S

with ``P_g,i`` the MEASURED gauge pressures of the observation
(:data:`pam_gym.joint_observation.JOINT_OBS_INDEX` ``p1_meas``, ``p2_meas``) and ``S``
the co-contraction set point (default :data:`pam_gym.joint.CO_CONTRACTION_PA`, the sum
PAM-Joint-v0 starts an episode at). ``u > 0`` fills muscle 1 and vents muscle 2, which
turns the link towards positive theta; ``u_c > 0`` fills both. Before clipping,
``u_1 - u_2 = 2u`` and ``u_1 + u_2 = 2u_c``.

Units: pressures in Pa (gauge), commands in V; ``sum_kp_v_per_pa`` in V/Pa,
``sum_ki_v_per_pa_s`` in V/(Pa s). The actions are ``u_i / u_max`` (PAM-Joint-v0's
action scale, Box(-1, 1, (2,)), ``u_max`` = the muscle preset's 2.5 V).

Anti-windup: conditional integration (clamping), as PID and PISMC: the sample's
``epsilon dt`` is not added while the unclipped ``u_c`` exceeds ``+-u_max`` and the error
would push it further.

Batches: the state of n rigs is one float64 array, one row per rig (the integral, then
the recorded internals), and :func:`drive_step` runs the drive rig by rig in compiled
code; a rig's row never reads another's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from pam_gym.controllers.base import gain
from pam_gym.controllers.filters import clip, integrator_peek
from pam_gym.joint import CO_CONTRACTION_PA
from pam_gym.joint_observation import JOINT_OBS_SCALES, OBS_P1_MEAS, OBS_P2_MEAS

__all__ = ["DRIVE_COLUMNS", "DRIVE_LAST", "DriveGains", "drive_constants", "drive_step"]

_INT = 0  # int (P1 + P2 - S) dt, Pa s
#: float64 state values per rig before the recorded internals
DRIVE_COLUMNS = _INT + 1
#: the drive's recorded internals per rig: pressure sum Pa, its error Pa, u_c V, u1 V, u2 V
DRIVE_LAST = ("p_sum", "p_sum_error", "u_c", "u1", "u2")
_INF = math.inf


@njit(cache=True)
def drive_step(obs: np.ndarray, u_v: np.ndarray, st: np.ndarray, k: np.ndarray,
               out: np.ndarray) -> int:
    """One sample of the drive for every rig (row) of ``obs``.

    :param obs: joint observations, (n, 11) float32/float64 (:mod:`pam_gym.joint_observation`).
    :param u_v: the position law's command per rig, V, (n,).
    :param st: the drive's state, (n, DRIVE_COLUMNS + len(DRIVE_LAST)) float64, updated.
    :param k: :func:`drive_constants`.
    :param out: the actions, (n, 2) float32, written (NaN for a non-finite command).
    :return: the number of rigs whose commands were not finite.
    """
    kp, ki, setpoint, dt, u_max = k[0], k[1], k[2], k[3], k[4]
    bad = 0
    for i in range(obs.shape[0]):
        p1 = np.float64(obs[i, OBS_P1_MEAS]) * JOINT_OBS_SCALES[OBS_P1_MEAS]
        p2 = np.float64(obs[i, OBS_P2_MEAS]) * JOINT_OBS_SCALES[OBS_P2_MEAS]
        p_sum = p1 + p2
        err = p_sum - setpoint
        trial = integrator_peek(st[i, _INT], err, dt, -_INF, _INF)
        uc_raw = -(kp * err + ki * trial)
        winding = abs(uc_raw) > u_max and uc_raw * err < 0.0
        if not winding:
            st[i, _INT] = trial
        u_c = clip(-(kp * err + ki * st[i, _INT]), -u_max, u_max)
        u = u_v[i]
        u1 = clip(u_c + u, -u_max, u_max)
        u2 = clip(u_c - u, -u_max, u_max)
        L = DRIVE_COLUMNS
        st[i, L], st[i, L + 1], st[i, L + 2], st[i, L + 3], st[i, L + 4] = (
            p_sum, err, u_c, u1, u2)
        if math.isfinite(u1) and math.isfinite(u2):
            out[i, 0] = u1 / u_max
            out[i, 1] = u2 / u_max
        else:
            out[i, 0] = np.nan
            out[i, 1] = np.nan
            bad += 1
    return bad


@dataclass(frozen=True)
class DriveGains:
    """The pressure-sum loop of the differential drive (module docstring)."""

    sum_setpoint_pa: float = gain(
        CO_CONTRACTION_PA, "Pa",
        doc="co-contraction set point S: the sum of both gauge pressures the loop holds "
            "(default pam_gym.joint.CO_CONTRACTION_PA = 200 kPa, the env's start)",
        tune=(50e3, 400e3))
    sum_kp_v_per_pa: float = gain(
        1e-5, "V/Pa", "nonnegative",
        doc="proportional gain on P1 + P2 - S (1e-5 V/Pa = 1 V per 100 kPa)",
        tune=(1e-7, 1e-3))
    sum_ki_v_per_pa_s: float = gain(
        1e-4, "V/(Pa s)", "nonnegative",
        doc="integral gain on P1 + P2 - S", tune=(1e-7, 1e-2))

    def __post_init__(self) -> None:
        if self.sum_kp_v_per_pa == 0.0 and self.sum_ki_v_per_pa_s == 0.0:
            raise ValueError(
                "DriveGains: sum_kp_v_per_pa = sum_ki_v_per_pa_s = 0 switches the "
                "pressure-sum loop off and leaves the co-contraction to drift; pass "
                "sum_kp_v_per_pa > 0 (default 1e-5 V/Pa) or sum_ki_v_per_pa_s > 0 "
                "(default 1e-4 V/(Pa s))")


def drive_constants(gains: DriveGains, dt_s: float, u_max_v: float) -> np.ndarray:
    """The constants :func:`drive_step` reads: kp V/Pa, ki V/(Pa s), S Pa, dt s, u_max V."""
    return np.array([gains.sum_kp_v_per_pa, gains.sum_ki_v_per_pa_s, gains.sum_setpoint_pa,
                     dt_s, u_max_v])
