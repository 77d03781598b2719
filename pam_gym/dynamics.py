"""The plant as one system (eq 16) and its fixed-step integrator.

State ``[x, v, P, u_spool]``: contraction (m), contraction rate (m/s), absolute chamber
pressure (Pa) and the valve spool's opening expressed as the command it realises (V).

Integrator: classical RK4 with the valve command held (zero-order hold) over each
control period, split into ``n_sub`` equal sub-steps, the pressure clamped to [Patm, Ps]
after each sub-step (the valve can do neither). Why RK4 and 0.5 ms: the plant is stiff
in its mechanical mode (eigenvalue about -3173 1/s at mid-stroke, up to about -4050 1/s
at supply pressure), which caps the stable RK4 step at 0.69 ms over the workspace (both
in tests/test_physics.py), so RK4 at 1 ms diverges; two 0.5 ms sub-steps per 1 ms sample
are stable everywhere and match a tight LSODA solution to within 20 nm and 0.1 Pa at
every sample of the paper's references (about 10 nm at worst, on the step:
tests/test_integrator.py). The sub-step also follows the plant: its fastest mode is the
mass on the damping b = c + mu (Ps - Patm) and on the stiffness
k_eff = k (spring) + Ps A^2 / V (the air column) + Pg |dA/dx| (the shrinking area),
bounded by ``b / 2M + sqrt((b / 2M)^2 + k_eff / M)`` whether the mode is real or
oscillatory, so a lighter, stiffer or more damped plant gets shorter sub-steps
(:func:`max_stable_substep`;
``geometry_fixed``'s mu = 15.1 mm s needs 7 per millisecond, a spring of 1e7 N/m 4:
tests/test_physics.py), never more than 75 % of RK4's stability limit. A plant that
would need more than :data:`MAX_SUBSTEPS` sub-steps per control period is refused
(:func:`substeps_for`): it could only be simulated frozen or hours slow.
The spool's first-order lag is integrated exactly: within a sub-step of length h the
spool is u_cmd + (u0 - u_cmd) exp(-t / tau), evaluated at the RK4 stage times.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numba import njit

from pam_gym._index import L0, MU, PATM, PS, B, C, K, M, N
from pam_gym.chamber import pressure_rate
from pam_gym.muscle import acceleration, force_area

__all__ = [
    "MAX_SUBSTEP_S",
    "MAX_SUBSTEPS",
    "derivative",
    "rhs",
    "advance",
    "equilibrium_pressure",
    "substeps_for",
    "split_period",
    "max_stable_substep",
]

#: Longest integration sub-step, s: below RK4's 0.69 ms stability limit with margin.
MAX_SUBSTEP_S = 0.5e-3
#: RK4's stability limit on the negative real axis: |1 + z + z^2/2 + z^3/6 + z^4/24| = 1.
RK4_REAL_LIMIT = 2.7853
#: Fraction of that limit a sub-step may use.
STABILITY_FRACTION = 0.75
#: Most RK4 sub-steps one control period may take; a plant that needs more is refused.
MAX_SUBSTEPS = 10_000


@njit(cache=True, inline="always")
def derivative(x: float, v: float, pressure: float, u: float, p: np.ndarray):
    """Right-hand side of eq 16: (dx/dt m/s, dv/dt m/s^2, dP/dt Pa/s).

    :param x: contraction, m. :param v: contraction rate, m/s.
    :param pressure: absolute chamber pressure, Pa. :param u: valve opening, V.
    """
    return v, acceleration(x, v, pressure, p), pressure_rate(x, v, pressure, u, p)


def rhs(y: np.ndarray, u_cmd: float, p: np.ndarray, spool_tau_s: float = 0.0) -> np.ndarray:
    """Continuous right-hand side for ``scipy.integrate.solve_ivp`` (the reference solver).

    :param y: state [x m, v m/s, P Pa, u_spool V].
    :param u_cmd: valve command held constant, V.
    :param p: packed parameters.
    :param spool_tau_s: spool time constant, s; 0 for no lag (the spool is the command).
    :return: d/dt of the state.
    """
    u = u_cmd if spool_tau_s == 0.0 else y[3]
    dx, dv, dp = derivative(y[0], y[1], y[2], u, p)
    du = 0.0 if spool_tau_s == 0.0 else (u_cmd - y[3]) / spool_tau_s
    return np.array([dx, dv, dp, du])


@njit(cache=True, inline="always")
def _rk4_substep(x, v, P, ua, um, ub, h, p, bias):
    k1x, k1v, k1p = derivative(x, v, P, ua, p)
    k1v += bias
    k2x, k2v, k2p = derivative(x + 0.5 * h * k1x, v + 0.5 * h * k1v, P + 0.5 * h * k1p, um, p)
    k2v += bias
    k3x, k3v, k3p = derivative(x + 0.5 * h * k2x, v + 0.5 * h * k2v, P + 0.5 * h * k2p, um, p)
    k3v += bias
    k4x, k4v, k4p = derivative(x + h * k3x, v + h * k3v, P + h * k3p, ub, p)
    k4v += bias
    x = x + h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
    v = v + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
    P = P + h / 6.0 * (k1p + 2.0 * k2p + 2.0 * k3p + k4p)
    return x, v, min(max(P, p[PATM]), p[PS])  # clamp to [Patm, Ps]: the valve can do neither


@njit(cache=True)
def advance(state: np.ndarray, u_cmd: float, h: float, n_sub: int, spool_half: float,
            p: np.ndarray, accel_bias: float = 0.0) -> bool:
    """Advance one control period in place: ``n_sub`` RK4 sub-steps of ``h`` seconds.

    :param state: [x m, v m/s, P Pa, u_spool V], updated in place.
    :param u_cmd: valve command held over the period (zero-order hold), V.
    :param h: sub-step, s. :param n_sub: number of sub-steps.
    :param spool_half: exp(-h / (2 tau)) of the spool lag; 0 for no lag.
    :param p: packed parameters.
    :param accel_bias: constant acceleration added to eq 4, m/s^2 (0 for the plant; an
        observer uses it for an estimated force bias d / M).
    :return: True when every state value is finite.
    """
    x, v, P, us = state[0], state[1], state[2], state[3]
    if spool_half == 0.0:
        us = u_cmd
    full = spool_half * spool_half
    for _ in range(n_sub):
        um = u_cmd + (us - u_cmd) * spool_half
        ub = u_cmd + (us - u_cmd) * full
        x, v, P = _rk4_substep(x, v, P, us, um, ub, h, p, accel_bias)
        us = ub
    state[0], state[1], state[2], state[3] = x, v, P, us
    return math.isfinite(x) and math.isfinite(v) and math.isfinite(P)


@njit(cache=True)
def equilibrium_pressure(x: float, p: np.ndarray) -> float:
    """Absolute pressure that holds contraction ``x`` at rest: Patm + k x / A(x), Pa (eq 4).

    :param x: contraction, m.
    """
    return p[PATM] + p[K] * x / force_area(x, p)


def fastest_rate(p: np.ndarray) -> float:
    """Upper bound on the magnitude of the plant's fastest eigenvalue, 1/s (eq 4, 14, 15).

    Eq 4 linearised is ``M x'' + b x' + k_eff x``: damping ``b = c + mu (Ps - Patm)`` (the
    friction at supply pressure), stiffness ``k_eff = k + Ps A^2 / V + (Ps - Patm) |A'|``
    (spring, air column at supply pressure, area change), A and V taken at x = 0 where
    A is largest and V smallest, ``|A'| = 6 L0 / (4 pi n^2)``. Both roots of
    ``M s^2 + b s + k_eff`` lie within ``b / 2M + sqrt((b / 2M)^2 + k_eff / M)``; for
    ``reconstructed`` that is 4088 1/s against the Jacobian's 4038 at supply pressure.

    :param p: packed parameters.
    """
    wind = 4.0 * math.pi * p[N] ** 2
    area = (3.0 * p[L0] ** 2 - p[B] ** 2) / wind
    volume = p[L0] * (p[B] ** 2 - p[L0] ** 2) / wind
    gauge = p[PS] - p[PATM]
    k_eff = p[K] + p[PS] * area * area / volume + gauge * 6.0 * p[L0] / wind
    half = (p[C] + p[MU] * gauge) / (2.0 * p[M])
    return half + math.sqrt(half * half + k_eff / p[M])


def max_stable_substep(p: np.ndarray) -> float:
    """Longest RK4 sub-step that stays stable on this plant, with margin, s.

    ``STABILITY_FRACTION * RK4_REAL_LIMIT / fastest_rate(p)`` (RK4's stability region
    reaches 2.79 on the real axis and 2.83 on the imaginary one), capped at
    ``MAX_SUBSTEP_S``.

    :param p: packed parameters.
    """
    return min(MAX_SUBSTEP_S, STABILITY_FRACTION * RK4_REAL_LIMIT / fastest_rate(p))


def substeps_for(period_s: float, p: np.ndarray | None = None) -> tuple[int, float]:
    """Number and length (s) of equal sub-steps of one control period.

    None is longer than ``MAX_SUBSTEP_S`` nor, given the plant, than
    :func:`max_stable_substep`.

    :param period_s: control period, s. :param p: packed parameters (None: only the
        0.5 ms cap, right for ``reconstructed``).
    :raises ValueError: the period would need more than :data:`MAX_SUBSTEPS` sub-steps.
    """
    h_max = MAX_SUBSTEP_S if p is None else max_stable_substep(p)
    return split_period(
        period_s, h_max, lambda: float("nan") if p is None else fastest_rate(p),
        "Raise the mass M, lower the stiffness k, damping c or friction mu, or raise "
        "control_hz",
    )


def split_period(period_s: float, h_max_s: float, rate: Callable[[], float],
                 fix: str) -> tuple[int, float]:
    """Number and length (s) of the fewest equal sub-steps of at most ``h_max_s`` in a period.

    The one rule every fixed-step plant uses (this module's plant, the antagonistic joint
    of :mod:`pam_gym.joint_dynamics`).

    :param period_s: control period, s. :param h_max_s: longest stable sub-step, s.
    :param rate: returns the plant's fastest mode, 1/s (called only for the error).
    :param fix: the error's last sentence: which parameters to change.
    :raises ValueError: the period would need more than :data:`MAX_SUBSTEPS` sub-steps.
    """
    needed = period_s / h_max_s - 1e-9
    if not needed <= MAX_SUBSTEPS:  # also catches nan
        raise ValueError(
            f"this plant needs {needed:.3g} RK4 sub-steps per control period of "
            f"{period_s * 1e3:.6g} ms (its fastest mode is {rate():.4g} 1/s, stable sub-step "
            f"{h_max_s * 1e6:.3g} us), more than the cap of {MAX_SUBSTEPS}: it would run "
            f"frozen or hours slow. {fix}"
        )
    n = max(1, math.ceil(needed))
    return n, period_s / n
