"""The muscle: McKibben geometry, force and the equation of motion (eqs 1-5).

Contraction ``x`` (m) is positive when the muscle shortens; ``L = L0 - x`` (eq 1). All
functions are numba-compiled and take the packed parameter array ``p`` of
:meth:`pam_gym.params.PAMParams.as_array`; they are the one copy of this physics, called
by the environments, the controllers' nominal models and the tests alike.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from pam_gym._index import L0, MU, PATM, B, C, K, M, N

__all__ = [
    "length",
    "volume",
    "force_area",
    "force_area_slope",
    "force",
    "tension",
    "acceleration",
]


@njit(cache=True, inline="always")
def length(x: float, p: np.ndarray) -> float:
    """Muscle length L = L0 - x, m (eq 1). :param x: contraction, m."""
    return p[L0] - x


@njit(cache=True, inline="always")
def volume(x: float, p: np.ndarray) -> float:
    """Chamber volume V = L (b^2 - L^2) / (4 pi n^2), m^3 (eq 2). :param x: contraction, m."""
    L = p[L0] - x
    return L * (p[B] * p[B] - L * L) / (4.0 * math.pi * p[N] * p[N])


@njit(cache=True, inline="always")
def force_area(x: float, p: np.ndarray) -> float:
    """Force area A = -dV/dL = (3 L^2 - b^2) / (4 pi n^2), m^2 (eq 3).

    The muscle pulls with F = Pg * A (virtual work with gauge pressure: no force at
    atmospheric pressure, docs/model.md); ``dV/dt = A v`` (eq 14, since dL/dt = -v).

    :param x: contraction, m.
    """
    L = p[L0] - x
    return (3.0 * L * L - p[B] * p[B]) / (4.0 * math.pi * p[N] * p[N])


@njit(cache=True, inline="always")
def force_area_slope(x: float, p: np.ndarray) -> float:
    """dA/dx = -6 L / (4 pi n^2), m (derivative of eq 3; used by the SMC's model)."""
    return -6.0 * (p[L0] - x) / (4.0 * math.pi * p[N] * p[N])


@njit(cache=True, inline="always")
def force(x: float, pressure: float, p: np.ndarray) -> float:
    """Pulling force F = (P - Patm) A(x), N (eq 3, gauge pressure).

    :param x: contraction, m. :param pressure: absolute chamber pressure, Pa.
    """
    return (pressure - p[PATM]) * force_area(x, p)


@njit(cache=True, inline="always")
def tension(x: float, v: float, pressure: float, p: np.ndarray) -> float:
    """The muscle's pull on its load Pg A(x) - c v - mu v Pg, N (eq 4's muscle terms).

    Eq 4 without the linear rig's spring and payload: the force the muscle exerts at
    contraction ``x`` and contraction rate ``v``, with its viscous damping and its
    pressure-proportional friction (gauge Pg). The linear rig divides it, less k x, by M
    (:func:`acceleration`); the antagonistic joint (:mod:`pam_gym.joint_dynamics`) takes
    it once per muscle.

    :param x: contraction, m. :param v: contraction rate, m/s.
    :param pressure: absolute chamber pressure, Pa.
    """
    pg = pressure - p[PATM]
    return pg * force_area(x, p) - p[C] * v - p[MU] * v * pg


@njit(cache=True, inline="always")
def acceleration(x: float, v: float, pressure: float, p: np.ndarray) -> float:
    """dv/dt = (Pg A(x) - c v - mu v Pg - k x) / M, m/s^2 (eq 4, mu-term with gauge Pg).

    :param x: contraction, m. :param v: contraction rate, m/s.
    :param pressure: absolute chamber pressure, Pa.
    """
    return (tension(x, v, pressure, p) - p[K] * x) / p[M]
