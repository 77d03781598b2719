"""The antagonistic joint as one system and its fixed-step integrator (PAM-Joint-v0).

Two muscles of one preset pull on a cable over a pulley of radius r on a revolute joint
(docs/joint.md). State ``[theta, omega, P1, P2, u_spool1, u_spool2]``: joint angle (rad,
0 hanging down), angular rate (rad/s), the two ABSOLUTE chamber pressures (Pa) and the
two valve spools' openings expressed as the commands they realise (V); the positions are
:data:`THETA` ... :data:`U_SPOOL2`, the length :data:`N_STATE`. ``p`` is the muscles'
packed :meth:`pam_gym.params.PAMParams.as_array` (both muscles are the same preset),
``q`` the joint's :meth:`pam_gym.joint.JointParams.as_array`.

Contractions and rates (a cable over the pulley, muscle 1 shortening for positive
theta)::

    x1 = x0 + r theta,  x2 = x0 - r theta,  v1 = r omega,  v2 = -r omega
    J omega' = r (F1 - F2) - b_j omega - m g l sin(theta)
    F_i = Pg_i A(x_i) - c v_i - mu v_i Pg_i                    (eqs 3, 4: muscle.tension)
    P_i' = (R T mdot_i - P_i A(x_i) v_i) / V(x_i)              (eqs 6-15: chamber.pressure_rate)

The muscle, valve and chamber physics are not copied: each muscle is
:func:`pam_gym.muscle.tension` and :func:`pam_gym.chamber.pressure_rate` (which calls the
valve's :func:`pam_gym.valve.mass_flow`) called on its own contraction, rate, pressure and
spool; the linear rig's payload M and spring k are not used.

Integrator: the linear rig's scheme (:mod:`pam_gym.dynamics`): classical RK4 with each
valve's command held over the control period (zero-order hold), ``n_sub`` equal
sub-steps, both pressures clamped to [Patm, Ps] after each sub-step, each spool's
first-order lag integrated exactly at the RK4 stage times. The sub-step follows the
joint's fastest mode (:func:`joint_fastest_rate`: the valves' pressure mode, 267.4 1/s, for
the default joint, whose mechanical mode is bounded by 241.7 1/s; the linear rig's is 4088),
capped at the rig's 0.5 ms: 2 sub-steps per 1 ms sample (:func:`joint_substeps`).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from pam_gym._index import KAV, L0, MU, PATM, PS, U_MAX, B, C, N, R, T
from pam_gym._joint_index import (
    GRAVITY,
    INERTIA,
    JOINT_DAMPING,
    LINK_LENGTH,
    LINK_MASS,
    R_PULLEY,
    X_OFFSET,
    X_WORKSPACE,
)
from pam_gym.chamber import pressure_rate
from pam_gym.dynamics import (
    MAX_SUBSTEP_S,
    RK4_REAL_LIMIT,
    STABILITY_FRACTION,
    split_period,
)
from pam_gym.muscle import tension, volume
from pam_gym.valve import R_LINEAR, psi

__all__ = [
    "THETA",
    "OMEGA",
    "P1",
    "P2",
    "U_SPOOL1",
    "U_SPOOL2",
    "N_STATE",
    "contractions",
    "gravity_torque",
    "joint_torque",
    "joint_derivative",
    "in_range",
    "advance_joint",
    "joint_rhs",
    "valve_rate_bound",
    "joint_fastest_rate",
    "joint_mechanical_rate",
    "joint_max_stable_substep",
    "joint_substeps",
]

#: Positions in the joint's state vector (module docs).
THETA, OMEGA, P1, P2, U_SPOOL1, U_SPOOL2 = range(6)
#: Length of the joint's state vector.
N_STATE = 6


@njit(cache=True, inline="always")
def contractions(theta: float, q: np.ndarray):
    """The muscles' contractions (x1, x2) = (x0 + r theta, x0 - r theta), m.

    :param theta: joint angle, rad. :param q: packed joint parameters.
    """
    return q[X_OFFSET] + q[R_PULLEY] * theta, q[X_OFFSET] - q[R_PULLEY] * theta


@njit(cache=True, inline="always")
def gravity_torque(theta: float, q: np.ndarray) -> float:
    """The link's weight about the joint m g l sin(theta), N m (theta = 0 hanging down).

    :param theta: joint angle, rad. :param q: packed joint parameters.
    """
    return q[LINK_MASS] * q[GRAVITY] * q[LINK_LENGTH] * math.sin(theta)


@njit(cache=True, inline="always")
def joint_torque(theta: float, omega: float, p1: float, p2: float, p: np.ndarray,
                 q: np.ndarray) -> float:
    """The pair's torque on the joint r (F1 - F2), N m, F_i by eqs 3-4 on each muscle.

    F_i = Pg_i A(x_i) - c v_i - mu v_i Pg_i with v1 = r omega, v2 = -r omega
    (:func:`pam_gym.muscle.tension`, called once per muscle).

    :param theta: joint angle, rad. :param omega: joint rate, rad/s.
    :param p1, p2: absolute chamber pressures, Pa. :param p: packed muscle parameters.
    :param q: packed joint parameters.
    """
    r = q[R_PULLEY]
    x1, x2 = contractions(theta, q)
    return r * (tension(x1, r * omega, p1, p) - tension(x2, -r * omega, p2, p))


@njit(cache=True, inline="always")
def joint_derivative(theta: float, omega: float, p1: float, p2: float, u1: float, u2: float,
                     p: np.ndarray, q: np.ndarray, bias_torque: float = 0.0):
    """Right-hand side of the joint: (dtheta/dt rad/s, domega/dt rad/s^2, dP1/dt Pa/s,
    dP2/dt Pa/s).

    J omega' = r (F1 - F2) - b_j omega - m g l sin(theta) + d; each pressure by eqs 6-15
    (:func:`pam_gym.chamber.pressure_rate`) on its muscle's contraction, rate and valve.

    :param theta: joint angle, rad. :param omega: joint rate, rad/s.
    :param p1, p2: absolute chamber pressures, Pa. :param u1, u2: valve openings, V.
    :param p: packed muscle parameters. :param q: packed joint parameters.
    :param bias_torque: a constant torque d added to the joint's equation, N m: 0 for the
        plant (the env never passes it); the joint SMC's observer passes its estimate of
        the torque the nominal model misses (:mod:`pam_gym.controllers.joint_smc`).
    """
    r = q[R_PULLEY]
    x1, x2 = contractions(theta, q)
    v1 = r * omega
    v2 = -r * omega
    torque = r * (tension(x1, v1, p1, p) - tension(x2, v2, p2, p))
    domega = (torque - q[JOINT_DAMPING] * omega - gravity_torque(theta, q)
              + bias_torque) / q[INERTIA]
    return (omega, domega, pressure_rate(x1, v1, p1, u1, p),
            pressure_rate(x2, v2, p2, u2, p))


@njit(cache=True, inline="always")
def in_range(theta: float, q: np.ndarray) -> bool:
    """Whether both contractions lie in [0, workspace at supply] (else the episode ends).

    :param theta: joint angle, rad. :param q: packed joint parameters.
    """
    x1, x2 = contractions(theta, q)
    w = q[X_WORKSPACE]
    return 0.0 <= x1 <= w and 0.0 <= x2 <= w


@njit(cache=True, inline="always")
def range_limit(q: np.ndarray) -> float:
    """The largest |theta| at which both contractions stay in [0, workspace], rad:
    min(x0, x_ws - x0) / r (0.794 rad for the default joint); :func:`in_range` holds for
    every |theta| up to it.

    :param q: packed joint parameters.
    """
    return min(q[X_OFFSET], q[X_WORKSPACE] - q[X_OFFSET]) / q[R_PULLEY]


def joint_rhs(y: np.ndarray, u1_cmd: float, u2_cmd: float, p: np.ndarray, q: np.ndarray,
              spool_tau_s: float = 0.0) -> np.ndarray:
    """Continuous right-hand side for ``scipy.integrate.solve_ivp`` (the reference solver).

    :param y: state [theta rad, omega rad/s, P1 Pa, P2 Pa, u_spool1 V, u_spool2 V].
    :param u1_cmd, u2_cmd: valve commands held constant, V.
    :param p: packed muscle parameters. :param q: packed joint parameters.
    :param spool_tau_s: spool time constant, s; 0 for no lag (the spool is the command).
    :return: d/dt of the state.
    """
    lag = spool_tau_s != 0.0
    u1 = y[U_SPOOL1] if lag else u1_cmd
    u2 = y[U_SPOOL2] if lag else u2_cmd
    dth, dom, dp1, dp2 = joint_derivative(y[THETA], y[OMEGA], y[P1], y[P2], u1, u2, p, q)
    du1 = (u1_cmd - y[U_SPOOL1]) / spool_tau_s if lag else 0.0
    du2 = (u2_cmd - y[U_SPOOL2]) / spool_tau_s if lag else 0.0
    return np.array([dth, dom, dp1, dp2, du1, du2])


@njit(cache=True, inline="always")
def _rk4_substep(th, om, pa, pb, u1a, u1m, u1b, u2a, u2m, u2b, h, p, q, d):
    k1t, k1o, k1a, k1b = joint_derivative(th, om, pa, pb, u1a, u2a, p, q, d)
    k2t, k2o, k2a, k2b = joint_derivative(th + 0.5 * h * k1t, om + 0.5 * h * k1o,
                                          pa + 0.5 * h * k1a, pb + 0.5 * h * k1b,
                                          u1m, u2m, p, q, d)
    k3t, k3o, k3a, k3b = joint_derivative(th + 0.5 * h * k2t, om + 0.5 * h * k2o,
                                          pa + 0.5 * h * k2a, pb + 0.5 * h * k2b,
                                          u1m, u2m, p, q, d)
    k4t, k4o, k4a, k4b = joint_derivative(th + h * k3t, om + h * k3o, pa + h * k3a,
                                          pb + h * k3b, u1b, u2b, p, q, d)
    th = th + h / 6.0 * (k1t + 2.0 * k2t + 2.0 * k3t + k4t)
    om = om + h / 6.0 * (k1o + 2.0 * k2o + 2.0 * k3o + k4o)
    pa = pa + h / 6.0 * (k1a + 2.0 * k2a + 2.0 * k3a + k4a)
    pb = pb + h / 6.0 * (k1b + 2.0 * k2b + 2.0 * k3b + k4b)
    # clamp to [Patm, Ps]: neither valve can push below atmosphere or above supply
    return th, om, min(max(pa, p[PATM]), p[PS]), min(max(pb, p[PATM]), p[PS])


@njit(cache=True)
def advance_joint(state: np.ndarray, u1_cmd: float, u2_cmd: float, h: float, n_sub: int,
                  spool_half: float, p: np.ndarray, q: np.ndarray,
                  bias_torque: float = 0.0) -> bool:
    """Advance the joint one control period in place: ``n_sub`` RK4 sub-steps of ``h`` s.

    The scheme of :func:`pam_gym.dynamics.advance`, on both muscles at once.

    :param state: [theta rad, omega rad/s, P1 Pa, P2 Pa, u_spool1 V, u_spool2 V],
        updated in place.
    :param u1_cmd, u2_cmd: the valves' commands held over the period, V.
    :param h: sub-step, s. :param n_sub: number of sub-steps.
    :param spool_half: exp(-h / (2 tau)) of the spools' lag (both valves alike); 0 for
        no lag.
    :param p: packed muscle parameters. :param q: packed joint parameters.
    :param bias_torque: constant torque added to the joint's equation, N m (0 for the
        plant; an observer passes its estimated torque bias, as the linear rig's
        :func:`pam_gym.dynamics.advance` takes ``accel_bias``).
    :return: True when every state value is finite.
    """
    th, om, pa, pb = state[THETA], state[OMEGA], state[P1], state[P2]
    s1, s2 = state[U_SPOOL1], state[U_SPOOL2]
    if spool_half == 0.0:
        s1 = u1_cmd
        s2 = u2_cmd
    full = spool_half * spool_half
    for _ in range(n_sub):
        m1 = u1_cmd + (s1 - u1_cmd) * spool_half
        b1 = u1_cmd + (s1 - u1_cmd) * full
        m2 = u2_cmd + (s2 - u2_cmd) * spool_half
        b2 = u2_cmd + (s2 - u2_cmd) * full
        th, om, pa, pb = _rk4_substep(th, om, pa, pb, s1, m1, b1, s2, m2, b2, h, p, q,
                                      bias_torque)
        s1 = b1
        s2 = b2
    state[THETA], state[OMEGA], state[P1], state[P2] = th, om, pa, pb
    state[U_SPOOL1], state[U_SPOOL2] = s1, s2
    return (math.isfinite(th) and math.isfinite(om) and math.isfinite(pa)
            and math.isfinite(pb))


def valve_rate_bound(p: np.ndarray) -> float:
    """Upper bound on a chamber's pressure mode through its open valve, 1/s.

    ``|d P'/d P| = R T Kav u |d Psi/d P| / V`` (eqs 6, 7): Psi is steepest on its straight
    line to zero above r = 0.995 (``pam_gym.valve.R_LINEAR``), where filling and venting
    both have the slope ``Psi(Ps, 0.995 Ps) / (0.005 Ps)``; at full opening u_max and the
    smallest volume V(0): 267.4 1/s for ``reconstructed``. The linear rig's mechanical mode
    (4088 1/s) is far faster; the joint's (241 1/s) is not.

    :param p: packed muscle parameters.
    """
    slope = psi(p[PS], R_LINEAR * p[PS], p) / ((1.0 - R_LINEAR) * p[PS])
    return p[R] * p[T] * p[KAV] * p[U_MAX] * slope / volume(0.0, p)


def joint_fastest_rate(p: np.ndarray, q: np.ndarray) -> float:
    """Upper bound on the magnitude of the joint's fastest eigenvalue, 1/s: the larger of
    :func:`joint_mechanical_rate` and :func:`valve_rate_bound` (267.4 1/s, the valves',
    for the default joint; a test holds it against the Jacobian's eigenvalues).

    :param p: packed muscle parameters. :param q: packed joint parameters.
    """
    return max(joint_mechanical_rate(p, q), valve_rate_bound(p))


def joint_mechanical_rate(p: np.ndarray, q: np.ndarray) -> float:
    """Upper bound on the magnitude of the joint's mechanical eigenvalues, 1/s.

    The joint linearised is ``J theta'' + B theta' + K theta`` with
    ``B = b_j + 2 r^2 (c + mu (Ps - Patm))`` (both muscles' damping and friction at supply
    pressure) and ``K = 2 r^2 (Ps A^2 / V + (Ps - Patm) |A'|) + m g l`` (both air columns
    and area changes at supply pressure, A and V at x = 0 where A is largest and V
    smallest, and the weight at its largest). Both roots lie within
    ``B / 2J + sqrt((B / 2J)^2 + K / J)``, as for the linear rig
    (:func:`pam_gym.dynamics.fastest_rate`): 241.7 1/s for the default joint.

    :param p: packed muscle parameters. :param q: packed joint parameters.
    """
    wind = 4.0 * math.pi * p[N] ** 2
    area = (3.0 * p[L0] ** 2 - p[B] ** 2) / wind  # eq 3 at x = 0
    volume = p[L0] * (p[B] ** 2 - p[L0] ** 2) / wind  # eq 2 at x = 0
    gauge = p[PS] - p[PATM]
    r2 = q[R_PULLEY] ** 2
    k_eff = (2.0 * r2 * (p[PS] * area * area / volume + gauge * 6.0 * p[L0] / wind)
             + q[LINK_MASS] * q[GRAVITY] * q[LINK_LENGTH])
    half = (q[JOINT_DAMPING] + 2.0 * r2 * (p[C] + p[MU] * gauge)) / (2.0 * q[INERTIA])
    return half + math.sqrt(half * half + k_eff / q[INERTIA])


def joint_max_stable_substep(p: np.ndarray, q: np.ndarray) -> float:
    """Longest RK4 sub-step that stays stable on this joint, with margin, s.

    ``STABILITY_FRACTION * RK4_REAL_LIMIT / joint_fastest_rate`` capped at
    ``MAX_SUBSTEP_S``: the linear rig's rule (:func:`pam_gym.dynamics.max_stable_substep`).

    :param p: packed muscle parameters. :param q: packed joint parameters.
    """
    return min(MAX_SUBSTEP_S, STABILITY_FRACTION * RK4_REAL_LIMIT / joint_fastest_rate(p, q))


def joint_substeps(period_s: float, p: np.ndarray, q: np.ndarray) -> tuple[int, float]:
    """Number and length (s) of equal sub-steps of one control period of the joint.

    :param period_s: control period, s. :param p: packed muscle parameters.
    :param q: packed joint parameters.
    :raises ValueError: the period would need more than
        :data:`pam_gym.dynamics.MAX_SUBSTEPS` sub-steps.
    """
    return split_period(
        period_s, joint_max_stable_substep(p, q), lambda: joint_fastest_rate(p, q),
        "Raise the link's mass m, length l or added inertia J_add, lower the pulley "
        "radius r, or raise control_hz",
    )
