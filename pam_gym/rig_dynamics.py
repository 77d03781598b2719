"""The rig tier's right-hand side: eq 16 plus the elements of :class:`pam_gym.rig.RigConfig`.

State ``[x, v, P, T_g, F_h1, F_h2, F_h3, F_h4, F_f]``: contraction (m), rate (m/s),
absolute pressure (Pa), gas temperature (K), the four Maxwell-slip forces of the braid
and the guide's friction force (N). The input ``u`` is the spool opening the flow sees
(V, after the line's delay and attenuation; :mod:`pam_gym.kernel` keeps the delay ring).
``q`` is :meth:`pam_gym.rig.RigConfig.as_array`.

The eq 16 physics is not copied: eq 4 is :func:`pam_gym.muscle.acceleration` minus the
elements' forces over M, the geometry :func:`pam_gym.muscle.volume` and
:func:`pam_gym.muscle.force_area`, the orifice :func:`pam_gym.valve.psi_at` (with the
upstream temperature), and with no chamber element on
the pressure is :func:`pam_gym.chamber.pressure_rate` itself. An element that is off
adds no operation, so with every element off :func:`rig_derivative` is
:func:`pam_gym.dynamics.derivative` bit for bit (a test holds it).

Heat transfer (energy equation, supply and wall at the plant's T, ``T_s = T_w = T``)::

    dP/dt   = [g R (T_s mdot_in - T_g mdot_out) + (g - 1) hA (T_w - T_g) - g P A v] / V
    dT_g/dt = T_g (dP/dt / P + A v / V - (mdot_in - mdot_out) / m),   m = P V / (R T_g)

with ``V = V(x) + V_dead`` when the line is on. Without it the chamber is isothermal at
T (eq 6) and T_g stays constant.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from pam_gym._index import GAMMA, KAV, PATM, PS, U_MAX, M, R, T
from pam_gym._rig_index import (
    Q_FRIC,
    Q_FRIC_K,
    Q_HEAT,
    Q_HEAT_HA,
    Q_HYST,
    Q_HYST_K1,
    Q_HYST_K2,
    Q_HYST_K3,
    Q_HYST_K4,
    Q_HYST_W,
    Q_LEAK_IN,
    Q_LEAK_OUT,
    Q_LINE,
    Q_V_DEAD,
    Q_VALVE,
    Q_VALVE_DB,
    Q_VALVE_NF,
    Q_VALVE_U0,
    Q_VALVE_VENT,
)
from pam_gym.chamber import pressure_rate
from pam_gym.muscle import acceleration, force_area, volume
from pam_gym.valve import psi_at

__all__ = ["N_RIG_STATE", "valve_area", "rig_flows", "rig_derivative", "rig_rhs",
           "hysteresis_bound"]

#: Length of the rig tier's state vector.
N_RIG_STATE = 9


@njit(cache=True, inline="always")
def valve_area(u: float, p: np.ndarray, q: np.ndarray) -> float:
    """Signed open area of the non-ideal valve for the spool opening ``u``, m^2.

    Zero for ``|u - u0| <= delta_v``; else ``Kav u_max ((|u - u0| - delta_v) /
    (u_max - delta_v))^n_f`` with the sign of ``u - u0`` (positive: to the supply).

    :param u: spool opening, V.
    """
    a = u - q[Q_VALVE_U0]
    mag = abs(a) - q[Q_VALVE_DB]
    if mag <= 0.0:
        return 0.0
    frac = mag / (p[U_MAX] - q[Q_VALVE_DB])
    if q[Q_VALVE_NF] != 1.0:  # a power costs as much as the rest: only when it is one
        frac = frac ** q[Q_VALVE_NF]
    area = p[KAV] * p[U_MAX] * frac
    return area if a > 0.0 else -area


@njit(cache=True, inline="always")
def rig_flows(u: float, pressure: float, t_gas: float, p: np.ndarray, q: np.ndarray):
    """Mass flows (into the chamber from the supply, out of it to the exhaust), kg/s, >= 0.

    Filling air is upstream at the supply's temperature T, venting air at ``t_gas``. With
    the valve's non-idealities off the open area is eq 7's ``Kav u``
    (eqs 7, 13, as :func:`pam_gym.valve.mass_flow`).

    :param u: spool opening the flow sees, V. :param pressure: chamber pressure, Pa.
    :param t_gas: chamber gas temperature, K.
    """
    if q[Q_VALVE] == 0.0:  # eq 7 (pam_gym.valve.mass_flow, with the upstream temperature)
        if u >= 0.0:
            return p[KAV] * u * psi_at(p[PS], pressure, p[T], p), 0.0
        return 0.0, -p[KAV] * u * psi_at(pressure, p[PATM], t_gas, p)
    area = valve_area(u, p, q)
    to_supply = q[Q_LEAK_IN] + max(area, 0.0)  # open areas, m^2: the spool and the leaks
    to_exhaust = q[Q_LEAK_OUT] - q[Q_VALVE_VENT] * min(area, 0.0)
    m_in = to_supply * psi_at(p[PS], pressure, p[T], p) if to_supply > 0.0 else 0.0
    m_out = to_exhaust * psi_at(pressure, p[PATM], t_gas, p) if to_exhaust > 0.0 else 0.0
    return m_in, m_out


@njit(cache=True, inline="always")
def rig_derivative(x, v, pressure, t_gas, f1, f2, f3, f4, ff, u, p, q):
    """Right-hand side of the rig tier's state (module docs), SI units per second.

    :param x: contraction, m. :param v: rate, m/s. :param pressure: absolute, Pa.
    :param t_gas: gas temperature, K. :param f1, f2, f3, f4: Maxwell-slip forces, N.
    :param ff: friction force, N. :param u: spool opening the flow sees, V.
    :param p: packed plant. :param q: packed rig (:meth:`RigConfig.as_array`).
    :return: (dx, dv, dP, dT_g, dF_h1, dF_h2, dF_h3, dF_h4, dF_f).
    """
    dv = acceleration(x, v, pressure, p)  # eq 4
    d1 = d2 = d3 = d4 = dff = 0.0
    if q[Q_HYST] != 0.0:  # dF_h,i/dt = (w / delta_i) v, w = (beta/4) max(Pg, 0) A(L0)
        wv = q[Q_HYST_W] * max(pressure - p[PATM], 0.0) * v
        d1 = wv * q[Q_HYST_K1]
        d2 = wv * q[Q_HYST_K2]
        d3 = wv * q[Q_HYST_K3]
        d4 = wv * q[Q_HYST_K4]
        dv -= (f1 + f2 + f3 + f4) / p[M]
    if q[Q_FRIC] != 0.0:  # dF_f/dt = (F_c / z0) v
        dff = q[Q_FRIC_K] * v
        dv -= ff / p[M]
    if q[Q_LINE] == 0.0 and q[Q_HEAT] == 0.0 and q[Q_VALVE] == 0.0:
        return v, dv, pressure_rate(x, v, pressure, u, p), 0.0, d1, d2, d3, d4, dff  # eq 6
    vol = volume(x, p)
    if q[Q_LINE] != 0.0:
        vol += q[Q_V_DEAD]
    area_v = force_area(x, p) * v  # dV/dt (eq 14)
    m_in, m_out = rig_flows(u, pressure, t_gas, p, q)
    if q[Q_HEAT] == 0.0:  # eq 6, isothermal at T, in the volume with the line's
        return (v, dv, (p[R] * p[T] * (m_in - m_out) - pressure * area_v) / vol, 0.0,
                d1, d2, d3, d4, dff)
    g = p[GAMMA]
    dp = (g * p[R] * (p[T] * m_in - t_gas * m_out)
          + (g - 1.0) * q[Q_HEAT_HA] * (p[T] - t_gas) - g * pressure * area_v) / vol
    dt = t_gas * (dp / pressure + area_v / vol
                  - (m_in - m_out) * p[R] * t_gas / (pressure * vol))
    return v, dv, dp, dt, d1, d2, d3, d4, dff


def rig_rhs(y: np.ndarray, u: float, p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """:func:`rig_derivative` as an array, for ``scipy.integrate.solve_ivp`` (the reference).

    :param y: state (N_RIG_STATE,), the module's order. :param u: spool opening the flow
        sees, V. :param p: packed plant. :param q: packed rig.
    """
    return np.array(rig_derivative(*(float(value) for value in y), float(u), p, q))


@njit(cache=True, inline="always")
def hysteresis_bound(pressure: float, p: np.ndarray, q: np.ndarray) -> float:
    """Breakaway force of each Maxwell-slip element, ``(beta / 4) max(Pg, 0) A(L0)``, N.

    :param pressure: absolute chamber pressure, Pa.
    """
    return q[Q_HYST_W] * max(pressure - p[PATM], 0.0)

