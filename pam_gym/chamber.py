"""The chamber: isothermal pressure dynamics (eqs 6, 14, 15).

Compiled with numba; ``p`` is :meth:`pam_gym.params.PAMParams.as_array`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from pam_gym._index import R, T
from pam_gym.muscle import force_area, volume
from pam_gym.valve import mass_flow

__all__ = ["pressure_rate"]


@njit(cache=True, inline="always")
def pressure_rate(x: float, v: float, pressure: float, u: float, p: np.ndarray) -> float:
    """dP/dt = (R T mdot - P dV/dt) / V with dV/dt = A(x) v, Pa/s (eqs 6, 14, 15).

    :param x: contraction, m. :param v: contraction rate, m/s.
    :param pressure: absolute chamber pressure, Pa. :param u: valve opening, V.
    """
    return (p[R] * p[T] * mass_flow(u, pressure, p) - pressure * force_area(x, p) * v) / volume(
        x, p
    )
