"""The proportional valve: orifice flow (eqs 7-13) and the spool's lag.

``u`` is the valve command in volts (|u| <= 2.5 V); the open area is ``Av = Kav u``.
Positive ``u`` connects the chamber to the supply, negative ``u`` vents it to atmosphere
(eq 13). Compiled with numba; ``p`` is :meth:`pam_gym.params.PAMParams.as_array`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from pam_gym._index import C1, C2, CF, CR, GAMMA, KAV, PATM, PS, T

__all__ = ["R_LINEAR", "psi", "psi_at", "mass_flow", "spool_decay"]

#: Above this pressure ratio eq 10 is replaced by a straight line to zero at r = 1: its
#: slope is infinite at r -> 1, which makes explicit integration ring (docs/model.md).
R_LINEAR = 0.995


@njit(cache=True, inline="always")
def _psi_unchoked(pu: float, r: float, temperature: float, p: np.ndarray) -> float:
    # eq 10; r^((g-1)/g) = r / r^(1/g) saves a power.
    r_inv_g = r ** (1.0 / p[GAMMA])
    return p[C2] * p[CF] * pu / math.sqrt(temperature) * r_inv_g * math.sqrt(1.0 - r / r_inv_g)


@njit(cache=True, inline="always")
def psi_at(pu: float, pd: float, temperature: float, p: np.ndarray) -> float:
    """Area-normalised mass flow Psi(Pu, Pd) of air upstream at ``temperature``, kg/(s m^2)
    (eqs 8-10).

    Choked (eq 9) for Pd/Pu <= Cr, unchoked (eq 10) above, 0 when Pu <= Pd, and for
    Pd/Pu > 0.995 the straight line from Psi(0.995) to 0 at r = 1 (see ``R_LINEAR``).
    The isothermal plant calls it through :func:`psi` with the plant's T; the rig's heat
    transfer (:mod:`pam_gym.rig_dynamics`) with the supply's or the chamber gas's.

    :param pu: upstream absolute pressure, Pa. :param pd: downstream absolute pressure, Pa.
    :param temperature: upstream air temperature, K.
    """
    if pu <= pd:
        return 0.0
    r = pd / pu
    if r <= p[CR]:
        return p[C1] * p[CF] * pu / math.sqrt(temperature)  # eq 9
    if r > R_LINEAR:
        return _psi_unchoked(pu, R_LINEAR, temperature, p) * (1.0 - r) / (1.0 - R_LINEAR)
    return _psi_unchoked(pu, r, temperature, p)


@njit(cache=True, inline="always")
def psi(pu: float, pd: float, p: np.ndarray) -> float:
    """Area-normalised mass flow Psi(Pu, Pd) at the plant's temperature T, kg/(s m^2)
    (eqs 8-10): :func:`psi_at` with ``temperature = T``.

    :param pu: upstream absolute pressure, Pa. :param pd: downstream absolute pressure, Pa.
    """
    return psi_at(pu, pd, p[T], p)


@njit(cache=True, inline="always")
def mass_flow(u: float, pressure: float, p: np.ndarray) -> float:
    """Mass flow into the chamber mdot = Kav u Psi, kg/s (eqs 7, 13).

    u >= 0 fills from the supply (Pu = Ps, Pd = P); u < 0 vents to atmosphere (Pu = P,
    Pd = Patm), giving a negative flow.

    :param u: valve command, V. :param pressure: absolute chamber pressure, Pa.
    """
    if u >= 0.0:
        return p[KAV] * u * psi(p[PS], pressure, p)
    return p[KAV] * u * psi(pressure, p[PATM], p)


def spool_decay(dt_s: float, bandwidth_hz: float) -> float:
    """Factor exp(-dt / tau) of a first-order spool lag with tau = 1 / (2 pi f_bw).

    The spool follows u_spool' = (u_cmd - u_spool) / tau; over a step of ``dt_s`` with
    the command held, u_spool(dt) = u_cmd + (u_spool(0) - u_cmd) * factor. Returns 0 for
    an infinite bandwidth (no lag).

    :param dt_s: time, s. :param bandwidth_hz: spool bandwidth, Hz (LS-V05s: 109 Hz).
    """
    if math.isinf(bandwidth_hz):
        return 0.0
    return math.exp(-dt_s * 2.0 * math.pi * bandwidth_hz)
