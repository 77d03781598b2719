"""The traditional SMC on PAM-Joint-v0: ``smc_joint``, from the joint's own third-order model.

The rig's integral SMC (:mod:`pam_gym.controllers.smc`) cannot be carried through the
pulley as PISMC and PID are (:mod:`pam_gym.controllers.joint_position`): its equivalent
control is the muscle's third-order model with the rig's payload M and spring k. This
is the same design on the joint's own model (docs/joint.md, "The traditional SMC on the
joint").

**Third-order model.** The joint's equation of motion (docs/joint.md),
``J theta'' = r (F1 - F2) - b_j theta' - m g l sin(theta) + d``, with eq 4's
``F_i = Pg_i A(x_i) - c v_i - mu v_i Pg_i`` on each muscle (x1,2 = x0 +- r theta,
v1,2 = +-r theta', a1,2 = +-r theta''), differentiated once, with eq 15 for each
``P_i'`` (eqs 6, 7, 13, 14) and ``d`` a constant torque:

.. math::

    \\dddot\\theta = f + g_1 u_1 - g_2 u_2, \\qquad
    g_i = \\frac{r\\,(A_i - \\mu v_i)\\,R T K_{av}\\,\\Psi_i}{J\\,V_i}

.. math::

    f = \\frac{1}{J}\\Big[\\sum_i \\pm r\\Big(A'_i v_i P_{g,i}
        - (A_i - \\mu v_i)\\frac{P_i A_i v_i}{V_i} - c\\,a_i - \\mu a_i P_{g,i}\\Big)
        - b_j \\ddot\\theta - m g l \\cos\\theta\\,\\dot\\theta\\Big]

(+ for muscle 1, - for muscle 2), with ``A = force_area`` (eq 3), ``A' =
force_area_slope``, ``V = volume`` (eq 2) and ``Psi = valve.psi`` (eqs 8-10) evaluated
by the SAME compiled functions as the plant (:func:`joint_third_order_model`), on the
controller's own nominal joint (``nominal_params``; default :class:`pam_gym.joint.JointParams`
on the reconstructed muscles). ``Psi_i`` is eq 13's fill branch ``Psi(Ps, P_i)`` for an
opening ``u_i >= 0`` and the vent branch ``Psi(P_i, Patm)`` otherwise; every ``g`` is > 0.

**Surface and law** (the rig's, on the angle; lambda NOT squared):

.. math::

    s = \\ddot e + 3\\lambda\\dot e + 3\\lambda^2 e + \\lambda^3 \\textstyle\\int e, \\qquad
    \\nu = \\dddot\\theta_D - 3\\lambda\\ddot e - 3\\lambda^2\\dot e - \\lambda^3 e
          - K\\,\\mathrm{sat}(s/\\phi)

with ``e = theta - theta_D`` (rad). The law wants ``theta''' = nu``.

**The differential drive in the inversion.** The command goes through the joint's
drive (:mod:`pam_gym.controllers.joint_drive`): ``u1 = u_c + u``, ``u2 = u_c - u``, with
``u_c`` this sample's output of the pressure-sum loop. So

.. math::

    \\dddot\\theta = f + (g_1 - g_2)\\,u_c + (g_1 + g_2)\\,u

and each ``g_i`` takes its branch by the sign of ``u_c +- u``, not of ``u``.
``G(u) = g_1(o_1) o_1 - g_2(o_2) o_2`` with ``o_{1,2} = u_c +- u`` is continuous,
piecewise linear and strictly increasing in ``u``, with its kinks at ``u = +-|u_c|``; so
``G(u) = nu - f`` has exactly one solution, found by comparing ``nu - f`` with G at the two
kinks (:func:`solve_differential`): above ``|u_c|`` valve 1 fills and valve 2 vents, below
``-|u_c|`` the reverse, and between both take the branch of ``u_c``'s sign. Each ``g``
is floored at :data:`G_FLOOR` (rad/s^3 per V).

**Valve lag** (as the rig's SMC): the law's ``u_des`` is the differential spool opening it
wants over the next period; the command is ``u = (u_des - d_s s_d) / (1 - d_s)``, with
``s_d = (s_1 - s_2) / 2`` the observer's differential spool opening and
``d_s = exp(-2 pi f_v dt)``; ``valve_bandwidth_hz = math.inf`` switches it off. The
common part ``u_c`` is the slow pressure-sum loop's and is not inverted. ``u`` is
clipped to ``+-2 u_max`` (beyond, both valves saturate whatever ``u_c``).

**Observer** (:class:`JointObserver`): the rig's ``ModelObserver`` on the joint. A
steady-state Kalman filter on the nominal joint's state ``[theta, theta', P1, P2]``
plus an unknown constant torque ``d`` (N m), propagated by the plant's own integrator
:func:`pam_gym.joint_dynamics.advance_joint` with its ``bias_torque`` argument (the
nominal spool lag included), corrected each sample by the measured angle and both
measured pressures. ``theta'' = joint_derivative(..., d)``. Why model-based, and why
``d``: as for the rig (:mod:`pam_gym.controllers.smc`). ``f`` holds ``-(B / J)
theta''`` (B = b_j + r^2 (2c + mu (Pg1 + Pg2)), B / J = 172 1/s at 200 kPa: the
equivalent control cancels the joint's muscle damping), and a weight or stiffness the
nominal joint gets wrong shows up at rest as a spurious acceleration that ``d`` absorbs.
``d`` starts at the value that balances the joint on the first readings (episodes start
at rest).

Pressures in f and g are the MEASURED gauge pressures plus the nominal Patm, clamped to
the nominal [Patm, Ps] (as the rig's SMC). Integral and anti-windup: the rig's (Slotine
and Li, sec. 7.1): ``int e`` starts on the surface, is re-initialised there at a
reference jump (``reinit_on_jump``, a change of theta_D that omega_D does not explain
by more than :data:`JUMP_RAD`), and is moved through the state while either valve's
command is saturated.

Units: e rad, s rad/s^2, f, nu and K rad/s^3, g rad/s^3 per V, u V. Gains: the law's
(:class:`JointSMCGains`) and the drive's (:class:`~pam_gym.controllers.joint_drive.DriveGains`);
an unknown name is a ``ValueError`` listing all. The defaults: lambda = 80 1/s, K = 2000
rad/s^3 and phi = 100 rad/s^2 are the best point of a small grid (lambda 20-160, K
0-5e4, phi 10-100) on RANDOM joint references and randomised plants, never the five
experiments: ``python -m pam_gym.controllers.joint_smc_grid`` (its module docstring;
the table in docs/joint.md). The rig's gains carried through r = 20 mm (K = 200 m/s^3 /
r = 1e4, phi = 0.2 m/s^2 / r = 10) track as closely there but make the valves chatter
(mean step-to-step change 0.28 V against 0.017). The observer's noises are the rig's
carried through r, not searched.

What it reads of the observation (:data:`pam_gym.joint_observation.JOINT_OBS_INDEX`):
``theta_meas``, ``p1_meas``, ``p2_meas``, ``theta_ref``, ``omega_ref``, ``alpha_ref``,
``jerk_ref`` (and the drive ``p1_meas``, ``p2_meas``). Never ``info``.

Both protocols on the joint's shapes, as ``pismc_joint``: ``reset`` / ``act(obs (11,))
-> (2,)`` and ``reset_batch(n, ...)`` / ``act_batch(obs (n, 11)) -> (n, 2)``; ``act`` is
``act_batch(obs[None])[0]``, the same compiled code. Each joint has its own observer row
and its own integral; all share the nominal model, its Kalman gain and the gains.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from pam_gym._index import KAV, MU, PATM, PS, C, R, T
from pam_gym._joint_index import GRAVITY, INERTIA, JOINT_DAMPING, LINK_LENGTH, LINK_MASS, R_PULLEY
from pam_gym.controllers.base import NonFiniteCommandError, build_gains, gain
from pam_gym.controllers.filters import (
    check_batch_size,
    check_sample_time,
    clip,
    integrator_peek,
)
from pam_gym.controllers.joint_drive import (
    DRIVE_COLUMNS,
    DRIVE_LAST,
    DriveGains,
    drive_constants,
    drive_step,
)
from pam_gym.controllers.joint_position import JointActs, _check_joint_spaces
from pam_gym.controllers.smc import JUMP_M, _fma
from pam_gym.joint import JointParams, holding_pressures, resolve_joint_params
from pam_gym.joint_dynamics import advance_joint, contractions, joint_derivative, joint_substeps
from pam_gym.joint_observation import (
    JOINT_OBS_SCALES,
    OBS_ALPHA_REF,
    OBS_JERK_REF,
    OBS_OMEGA_REF,
    OBS_P1_MEAS,
    OBS_P2_MEAS,
    OBS_THETA_MEAS,
    OBS_THETA_REF,
    SCALE_PULLEY_M,
)
from pam_gym.muscle import force_area, force_area_slope, volume
from pam_gym.valve import psi, spool_decay

__all__ = ["G_FLOOR", "JUMP_RAD", "JointObserver", "JointSMC", "JointSMCGains",
           "joint_third_order_model", "smc_joint", "solve_differential"]

#: Smallest input gain the law divides by, rad/s^3 per V: the rig's 1 m/s^3 per V
#: (:data:`pam_gym.controllers.smc.G_FLOOR`) at the default pulley.
G_FLOOR = 1.0 / SCALE_PULLEY_M
#: A change of theta_D within one sample that omega_D does not explain by more than this
#: is a jump (a step in the reference), rad: the rig's 0.1 mm at the default pulley.
JUMP_RAD = JUMP_M / SCALE_PULLEY_M

# Columns of an observer row (JointObserver.z).
_ZTH, _ZOM, _ZP1, _ZP2, _ZD, _ZS1, _ZS2, _ZPRIMED = range(8)
_Z_COLUMNS = 8
_N_EST = 5  # estimated states: theta, omega, P1, P2, d
# Columns of the law's own row: int e dt (rad s), previous theta_ref (rad), has a previous.
_IE, _REF_PREV, _HAS_PREV = 0, 1, 2
_COLUMNS = 3  # then the LAST values
#: the law's recorded internals per joint (after its COLUMNS)
LAST = ("e", "de", "dde", "ie", "s", "f", "g", "u_des", "u")
_INF = math.inf
_U_CLIP = 2.0  # the law's u is clipped to +-_U_CLIP u_max


# --- the model ------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _muscle_terms(x: float, v: float, a: float, pressure: float, p: np.ndarray):
    """One muscle's share of F' (N/s) without the valve, and its input factor
    (A - mu v) R T Kav / V (N/s per (kg/s)/Psi... i.e. F' per V per unit Psi)."""
    A = force_area(x, p)
    dA = force_area_slope(x, p)
    V = volume(x, p)
    pg = pressure - p[PATM]
    a_eff = A - p[MU] * v
    free = dA * v * pg - a_eff * pressure * A * v / V - p[C] * a - p[MU] * a * pg
    return free, a_eff * p[R] * p[T] * p[KAV] / V


@njit(cache=True)
def joint_third_order_model(theta: float, omega: float, alpha: float, p1: float, p2: float,
                            p: np.ndarray, q: np.ndarray):
    """The joint's third-order model theta''' = f + g1 u1 - g2 u2 (module docstring).

    :param theta: angle, rad. :param omega: rate, rad/s. :param alpha: acceleration,
        rad/s^2. :param p1, p2: absolute chamber pressures, Pa.
    :param p: packed nominal muscle parameters. :param q: packed nominal joint.
    :return: (f rad/s^3, g1_fill, g1_vent, g2_fill, g2_vent rad/s^3 per V), every g > 0.
    """
    r = q[R_PULLEY]
    J = q[INERTIA]
    x1, x2 = contractions(theta, q)
    free1, in1 = _muscle_terms(x1, r * omega, r * alpha, p1, p)
    free2, in2 = _muscle_terms(x2, -r * omega, -r * alpha, p2, p)
    f = (r * (free1 - free2) - q[JOINT_DAMPING] * alpha
         - q[LINK_MASS] * q[GRAVITY] * q[LINK_LENGTH] * math.cos(theta) * omega) / J
    c1 = r * in1 / J
    c2 = r * in2 / J
    return (f, c1 * psi(p[PS], p1, p), c1 * psi(p1, p[PATM], p),
            c2 * psi(p[PS], p2, p), c2 * psi(p2, p[PATM], p))


@njit(cache=True, inline="always")
def solve_differential(demand: float, u_c: float, g1_fill: float, g1_vent: float,
                       g2_fill: float, g2_vent: float):
    """The u with ``g1(o1) o1 - g2(o2) o2 = demand``, ``o1,2 = u_c +- u`` (module docstring).

    :param demand: nu - f, rad/s^3. :param u_c: the drive's common command, V.
    :param g1_fill, g1_vent, g2_fill, g2_vent: the branches' input gains, rad/s^3 per V
        (floored at :data:`G_FLOOR` here).
    :return: (u V, g1 + g2 of the branches taken, rad/s^3 per V).
    """
    g1f = max(g1_fill, G_FLOOR)
    g1v = max(g1_vent, G_FLOOR)
    g2f = max(g2_fill, G_FLOOR)
    g2v = max(g2_vent, G_FLOOR)
    # between the kinks both openings have the sign of u_c (its branch on both valves)
    g1m, g2m = (g1f, g2f) if u_c >= 0.0 else (g1v, g2v)
    a = abs(u_c)
    hi = (g1m - g2m) * u_c + (g1m + g2m) * a  # G(|u_c|)
    lo = (g1m - g2m) * u_c - (g1m + g2m) * a  # G(-|u_c|)
    if demand > hi:  # u > |u_c|: valve 1 fills, valve 2 vents
        g1, g2 = g1f, g2v
    elif demand < lo:  # u < -|u_c|: valve 1 vents, valve 2 fills
        g1, g2 = g1v, g2f
    else:
        g1, g2 = g1m, g2m
    return (demand - (g1 - g2) * u_c) / (g1 + g2), g1 + g2


# --- the observer ------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _observer_correct(z: np.ndarray, i: int, theta_meas: float, p1: float, p2: float,
                      gain_matrix: np.ndarray, p: np.ndarray, q: np.ndarray):
    """Fuse joint i's readings (rad, Pa absolute) into row i of ``z`` -> (theta rad,
    omega rad/s, alpha rad/s^2, d N m). An unprimed row starts at rest on the readings
    with the d that balances the joint there."""
    if z[i, _ZPRIMED] == 0.0:
        z[i, _ZTH] = theta_meas
        z[i, _ZOM] = 0.0
        z[i, _ZP1] = p1
        z[i, _ZP2] = p2
        z[i, _ZD] = -q[INERTIA] * joint_derivative(theta_meas, 0.0, p1, p2, 0.0, 0.0, p, q)[1]
        z[i, _ZS1] = 0.0
        z[i, _ZS2] = 0.0
        z[i, _ZPRIMED] = 1.0
    else:
        r_th = theta_meas - z[i, _ZTH]
        r_1 = p1 - z[i, _ZP1]
        r_2 = p2 - z[i, _ZP2]
        for j in range(_N_EST):
            z[i, j] = z[i, j] + _fma(gain_matrix[j, 0], r_th,
                                     _fma(gain_matrix[j, 1], r_1, gain_matrix[j, 2] * r_2))
        z[i, _ZP1] = clip(z[i, _ZP1], p[PATM], p[PS])
        z[i, _ZP2] = clip(z[i, _ZP2], p[PATM], p[PS])
    th, om, d = z[i, _ZTH], z[i, _ZOM], z[i, _ZD]
    alpha = joint_derivative(th, om, z[i, _ZP1], z[i, _ZP2], 0.0, 0.0, p, q, d)[1]
    return th, om, alpha, d


@njit(cache=True, inline="always")
def _observer_predict(z: np.ndarray, i: int, u1: float, u2: float, h: float, n_sub: int,
                      spool_half: float, p: np.ndarray, q: np.ndarray,
                      scratch: np.ndarray) -> None:
    """Advance row i of ``z`` one period with the commands (V) held: the plant's own
    :func:`pam_gym.joint_dynamics.advance_joint` on the NOMINAL joint with the estimated
    torque ``d`` as its ``bias_torque``. ``scratch``: float64 (6,)."""
    for j in range(4):
        scratch[j] = z[i, j]
    scratch[4] = z[i, _ZS1]
    scratch[5] = z[i, _ZS2]
    advance_joint(scratch, u1, u2, h, n_sub, spool_half, p, q, z[i, _ZD])
    for j in range(4):
        z[i, j] = scratch[j]
    z[i, _ZS1] = scratch[4]
    z[i, _ZS2] = scratch[5]


@njit(cache=True)
def _correct_rows(z, theta_meas, p1, p2, gain_matrix, p, q, out):
    for i in range(z.shape[0]):
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = _observer_correct(
            z, i, theta_meas[i], p1[i], p2[i], gain_matrix, p, q)


@njit(cache=True)
def _predict_rows(z, u1, u2, h, n_sub, spool_half, p, q):
    scratch = np.empty(6)
    for i in range(z.shape[0]):
        _observer_predict(z, i, u1[i], u2[i], h, n_sub, spool_half, p, q, scratch)


class JointObserver:
    """State observer on the nominal joint with a torque-bias state (a Kalman filter),
    for ``n`` joints at once (one row of :attr:`z` each).

    Estimated state ``[theta rad, omega rad/s, P1 Pa, P2 Pa, d N m]``, plus both spool
    openings (V, known from the commands). ``d`` is an unknown constant torque in the
    joint's equation (J theta'' = ... + d). Each sample: :meth:`correct` with the
    measured angle and both absolute pressures (``z += L (y - [theta, P1, P2])``), then
    :meth:`predict` one period with the commands, by the plant's own
    :func:`pam_gym.joint_dynamics.advance_joint` on the nominal joint and its nominal
    spool lag. ``L`` (5 x 3) is the steady-state Kalman gain of that predictor linearised
    at rest at theta = 0 holding ``pressure_sum_pa`` (valves closed), for random-walk
    process noise ``q_omega_rad_s`` on omega, ``q_pressure_pa`` on each P and
    ``q_torque_n_m`` on d per sample, and reading noise ``angle_std_rad`` and
    ``pressure_std_pa``; the same for every joint.

    :param joint: the nominal joint. :param dt_s: sample time, s.
    :param q_omega_rad_s: rad/s. :param q_pressure_pa: Pa. :param q_torque_n_m: N m.
    :param angle_std_rad: rad. :param pressure_std_pa: Pa.
    :param valve_bandwidth_hz: nominal spool bandwidth, Hz (``math.inf``: no lag).
    :param pressure_sum_pa: the co-contraction (sum of gauge pressures) of the
        linearisation, Pa. :param n: number of joints.
    """

    def __init__(self, joint: JointParams, dt_s: float, q_omega_rad_s: float,
                 q_pressure_pa: float, q_torque_n_m: float, angle_std_rad: float,
                 pressure_std_pa: float, valve_bandwidth_hz: float, pressure_sum_pa: float,
                 n: int = 1) -> None:
        from scipy.linalg import solve_discrete_are  # only needed here

        self.joint = joint
        self.p = joint.muscle.as_array()
        self.q = joint.as_array()
        self.n_sub, self.h = joint_substeps(dt_s, self.p, self.q)
        self.spool_half = spool_decay(0.5 * self.h, valve_bandwidth_hz)
        g1, g2 = holding_pressures(joint, 0.0, pressure_sum_pa)
        patm = joint.muscle.Patm
        z0 = np.array([0.0, 0.0, g1 + patm, g2 + patm, 0.0, 0.0, 0.0, 1.0])
        jac = np.zeros((_N_EST, _N_EST))
        for j, eps in enumerate((1e-6, 1e-5, 10.0, 10.0, 1e-4)):
            pm = np.array([z0, z0])
            pm[0, j] += eps
            pm[1, j] -= eps
            _predict_rows(pm, np.zeros(2), np.zeros(2), self.h, self.n_sub, 0.0, self.p,
                          self.q)
            jac[:, j] = (pm[0, :_N_EST] - pm[1, :_N_EST]) / (2.0 * eps)
        #: the predictor's one-period map of [theta, omega, P1, P2, d], linearised (5 x 5)
        self.transition = jac
        #: the measurement map: theta, P1, P2 of the estimated state (3 x 5)
        self.measurement = np.zeros((3, _N_EST))
        self.measurement[0, _ZTH] = self.measurement[1, _ZP1] = self.measurement[2, _ZP2] = 1.0
        H = self.measurement
        qn = np.diag([1e-18, q_omega_rad_s**2, q_pressure_pa**2, q_pressure_pa**2,
                      q_torque_n_m**2])
        rn = np.diag([angle_std_rad**2, pressure_std_pa**2, pressure_std_pa**2])
        cov = solve_discrete_are(jac.T, H.T, qn, rn)
        #: the Kalman gain L, 5 x 3 (rows theta, omega, P1, P2, d; columns the angle's and
        #: both pressures' innovations)
        self.gain = np.ascontiguousarray(cov @ H.T @ np.linalg.inv(H @ cov @ H.T + rn))
        self.n = check_batch_size(n)
        #: per joint: theta rad, omega rad/s, P1 Pa, P2 Pa, d N m, spool 1 V, spool 2 V,
        #: primed (0/1)
        self.z = np.zeros((self.n, _Z_COLUMNS))

    def reset(self, n: int | None = None) -> None:
        """Forget the past (of ``n`` joints, if given); each joint's next sample starts at
        rest on its readings, with the d that balances the joint there."""
        if n is not None:
            self.n = check_batch_size(n)
        self.z = np.zeros((self.n, _Z_COLUMNS))

    def correct(self, theta_meas: ArrayLike, p1: ArrayLike, p2: ArrayLike
                ) -> tuple[NDArray[np.float64], ...]:
        """Fuse one reading per joint (rad, Pa absolute, Pa absolute; each shape (n,)) ->
        estimates (theta rad, omega rad/s, alpha rad/s^2, d N m), each of shape (n,)."""
        out = np.empty((self.n, 4))
        _correct_rows(self.z, self._rows(theta_meas, "theta_meas"), self._rows(p1, "p1"),
                      self._rows(p2, "p2"), self.gain, self.p, self.q, out)
        return out[:, 0], out[:, 1], out[:, 2], out[:, 3]

    def predict(self, u1_v: ArrayLike, u2_v: ArrayLike) -> None:
        """Advance every joint's estimate one period with its commands (V, shape (n,) each)
        held."""
        _predict_rows(self.z, self._rows(u1_v, "u1_v"), self._rows(u2_v, "u2_v"), self.h,
                      self.n_sub, self.spool_half, self.p, self.q)

    def _rows(self, values: ArrayLike, what: str) -> NDArray[np.float64]:
        arr = np.asarray(values, dtype=np.float64)
        if arr.shape != (self.n,):
            raise ValueError(f"JointObserver of n = {self.n} joints: {what} needs shape "
                             f"({self.n},), got {arr.shape}")
        return np.ascontiguousarray(arr)


# --- the law -------------------------------------------------------------------------------
@njit(cache=True)
def _smc_joint_step(obs: np.ndarray, z: np.ndarray, st: np.ndarray, gain_matrix: np.ndarray,
                    p: np.ndarray, q: np.ndarray, k: np.ndarray, drive_st: np.ndarray,
                    drive_peek: np.ndarray, drive_k: np.ndarray, u_law: np.ndarray,
                    out: np.ndarray) -> int:
    """One sample of ``smc_joint`` for every joint (row) of ``obs``: the drive's u_c, the
    observer's correction, the law, the drive, the observer's prediction (one compiled
    call); returns the number of joints whose commands were not finite. ``k``: the
    constants of :meth:`JointSMC._constants`."""
    dt, lam_3, lam2_3, lam_cube = k[0], k[1], k[2], k[3]
    k_switch, phi, reinit, spool_d = k[4], k[5], k[6] != 0.0, k[7]
    h, n_sub, spool_half, u_max = k[8], int(k[9]), k[10], k[11]
    n = obs.shape[0]
    # this sample's u_c: the drive run on a copy of its state (u_c does not depend on u)
    for i in range(n):
        for j in range(drive_st.shape[1]):
            drive_peek[i, j] = drive_st[i, j]
        u_law[i] = 0.0
    drive_step(obs, u_law, drive_peek, drive_k, out)
    L = _COLUMNS
    for i in range(n):
        th_meas = np.float64(obs[i, OBS_THETA_MEAS]) * JOINT_OBS_SCALES[OBS_THETA_MEAS]
        p1 = clip(np.float64(obs[i, OBS_P1_MEAS]) * JOINT_OBS_SCALES[OBS_P1_MEAS] + p[PATM],
                  p[PATM], p[PS])
        p2 = clip(np.float64(obs[i, OBS_P2_MEAS]) * JOINT_OBS_SCALES[OBS_P2_MEAS] + p[PATM],
                  p[PATM], p[PS])
        th_ref = np.float64(obs[i, OBS_THETA_REF]) * JOINT_OBS_SCALES[OBS_THETA_REF]
        om_ref = np.float64(obs[i, OBS_OMEGA_REF]) * JOINT_OBS_SCALES[OBS_OMEGA_REF]
        al_ref = np.float64(obs[i, OBS_ALPHA_REF]) * JOINT_OBS_SCALES[OBS_ALPHA_REF]
        je_ref = np.float64(obs[i, OBS_JERK_REF]) * JOINT_OBS_SCALES[OBS_JERK_REF]
        th, om, al, _ = _observer_correct(z, i, th_meas, p1, p2, gain_matrix, p, q)
        e = th - th_ref
        de = om - om_ref
        dde = al - al_ref
        has_prev = st[i, _HAS_PREV] != 0.0
        jump = has_prev and abs(th_ref - st[i, _REF_PREV] - om_ref * dt) > JUMP_RAD
        ie_surface = -(dde + lam_3 * de + lam2_3 * e) / lam_cube  # the int e with s = 0
        if not has_prev or (jump and reinit):
            st[i, _IE] = ie_surface - e * dt  # Slotine: start on the surface
        st[i, _REF_PREV] = th_ref
        st[i, _HAS_PREV] = 1.0
        trial = integrator_peek(st[i, _IE], e, dt, -_INF, _INF)
        s = dde + lam_3 * de + lam2_3 * e + lam_cube * trial
        f, g1f, g1v, g2f, g2v = joint_third_order_model(th, om, al, p1, p2, p, q)
        nu = je_ref - lam_3 * dde - lam2_3 * de - lam_cube * e
        nu -= k_switch * clip(s / phi, -1.0, 1.0)
        u_c = drive_peek[i, DRIVE_COLUMNS + 2]
        u_des, g_u = solve_differential(nu - f, u_c, g1f, g1v, g2f, g2v)
        # valve-lag inversion of the differential opening (u_c is the slow loop's)
        s_diff = 0.5 * (z[i, _ZS1] - z[i, _ZS2])
        u_raw = (u_des - spool_d * s_diff) / (1.0 - spool_d)
        if abs(u_c + u_raw) > u_max or abs(u_c - u_raw) > u_max:
            st[i, _IE] = ie_surface  # anti-windup: move the surface through the state
        else:
            st[i, _IE] = trial
        u = clip(u_raw, -_U_CLIP * u_max, _U_CLIP * u_max)
        u_law[i] = u
        st[i, L], st[i, L + 1], st[i, L + 2], st[i, L + 3], st[i, L + 4] = (
            e, de, dde, st[i, _IE], s)
        st[i, L + 5], st[i, L + 6], st[i, L + 7], st[i, L + 8] = f, g_u, u_des, u
    bad = drive_step(obs, u_law, drive_st, drive_k, out)
    scratch = np.empty(6)
    for i in range(n):
        # the commands the plant gets: the float32 actions times u_max
        u1 = np.float64(out[i, 0]) * u_max
        u2 = np.float64(out[i, 1]) * u_max
        if math.isfinite(u1) and math.isfinite(u2):
            _observer_predict(z, i, u1, u2, h, n_sub, spool_half, p, q, scratch)
    return bad


@dataclass(frozen=True)
class JointSMCGains:
    """Settings of the joint's integral SMC (module docstring: lambda, K and phi from the
    grid of :mod:`pam_gym.controllers.joint_smc_grid`, the observer's noises the rig's
    SMC's carried through the 20 mm pulley)."""

    lam: float = gain(80.0, "1/s", doc="surface bandwidth lambda, NOT squared",
                      tune=(5.0, 500.0))
    k_switch: float = gain(2000.0, "rad/s^3", "nonnegative",
                           doc="switching gain K (40 m/s^3 of cable at 20 mm)",
                           tune=(50.0, 2.5e6))
    phi: float = gain(100.0, "rad/s^2", doc="boundary layer of sat(s/phi) (2 m/s^2 of "
                      "cable at 20 mm)", tune=(0.05, 1e3))
    observer_q_omega_rad_s: float = gain(
        5e-3, "rad/s", doc="observer: rate process noise per sample, 1 sigma (the rig's "
        "1e-4 m/s / 20 mm)", tune=(5e-5, 0.5))
    observer_q_pressure_pa: float = gain(
        5.0, "Pa", doc="observer: pressure process noise per sample, 1 sigma",
        tune=(0.1, 500.0))
    observer_q_torque_n_m: float = gain(
        1e-3, "N m", doc="observer: torque-bias process noise per sample, 1 sigma (the "
        "rig's 0.05 N x 20 mm)", tune=(1e-6, 0.1))
    observer_angle_std_rad: float = gain(
        5.7e-5, "rad", doc="observer: angle reading noise, 1 sigma (lab: 50 urad noise and "
        "the 95.9 urad quantum's 27.7)")
    observer_pressure_std_pa: float = gain(
        300.0, "Pa", doc="observer: pressure reading noise, 1 sigma (lab)")
    reinit_on_jump: bool = gain(
        True, "", "bool", doc="re-initialise int e so that s = 0 at a reference jump")
    valve_bandwidth_hz: float = gain(
        109.0, "Hz", "positive_or_inf",
        doc="nominal spool lag, inverted by the law and modelled by the observer "
            "(math.inf: none)")


class JointSMC(JointActs):
    """The integral SMC on the joint's own third-order model, through the differential
    drive (module docstring), for one joint or a batch.

    :param nominal_params: the joint the controller believes in: a ``JointParams``, a
        dict of its overrides, or None (the default joint, reconstructed muscles).
    :param overrides: gains of :class:`JointSMCGains` and of the drive
        (:class:`~pam_gym.controllers.joint_drive.DriveGains`).
    :raises ValueError: an unknown gain (listing the valid ones) or a bad value.
    """

    name = "smc_joint"
    #: the law's recorded internals, then the drive's (:attr:`last`)
    LAST: ClassVar[tuple[str, ...]] = LAST
    LAW_FIELDS: ClassVar[tuple[str, ...]] = tuple(
        f.name for f in dataclasses.fields(JointSMCGains))
    DRIVE_FIELDS: ClassVar[tuple[str, ...]] = tuple(
        f.name for f in dataclasses.fields(DriveGains))

    def __init__(self, nominal_params: JointParams | Mapping[str, Any] | None = None,
                 **overrides: Any) -> None:
        unknown = sorted(set(overrides) - set(self.LAW_FIELDS) - set(self.DRIVE_FIELDS))
        if unknown:
            raise ValueError(
                f"unknown gain(s) {', '.join(unknown)} for {self.name}; valid gains: the "
                f"law's {', '.join(self.LAW_FIELDS)}; the drive's "
                f"{', '.join(self.DRIVE_FIELDS)}")
        #: the law's gains
        self.law_gains: JointSMCGains = build_gains(
            JointSMCGains, {k: v for k, v in overrides.items() if k in self.LAW_FIELDS})
        #: the pressure-sum loop's gains
        self.drive_gains: DriveGains = build_gains(
            DriveGains, {k: v for k, v in overrides.items() if k in self.DRIVE_FIELDS})
        #: the nominal joint (the model of the law and the observer)
        self.nominal_params = resolve_joint_params(nominal_params)
        self._p = self.nominal_params.muscle.as_array()
        self._q = self.nominal_params.as_array()
        self.dt_s: float | None = None
        self.u_max_v = 2.5
        self.n = 0
        self._obs: JointObserver | None = None
        self._obs_dt = math.nan
        self._st = np.zeros((0, _COLUMNS + len(LAST)))
        self._k = np.zeros(12)
        self._drive_st = np.zeros((0, DRIVE_COLUMNS + len(DRIVE_LAST)))
        self._drive_peek = np.zeros_like(self._drive_st)
        self._drive_k = np.zeros(5)
        self._u_law = np.zeros(0)
        self._stepped = False

    @property
    def gains(self) -> dict[str, Any]:
        """Every gain by name: the law's and the drive's."""
        out = dataclasses.asdict(self.law_gains)
        out.update(dataclasses.asdict(self.drive_gains))
        return out

    @property
    def observer(self) -> JointObserver | None:
        """The observer of the last reset (its ``z`` holds every joint's estimate)."""
        return self._obs

    def reset_batch(self, n: int, *, dt_s: float, observation_space: gym.spaces.Box,
                    action_space: gym.spaces.Box, u_max_v: float = 2.5) -> None:
        """Clear the state of ``n`` joints before their episodes.

        :param n: number of joints (rows of every later batch), >= 1.
        :param dt_s: control period, s. :param u_max_v: the valve voltage of action 1, V.
        :param observation_space: ONE joint's, Box (11,).
        :param action_space: ONE joint's, Box(-1, 1, (2,)).
        :raises ValueError: a bad count, period, voltage or space.
        """
        n = check_batch_size(n)
        dt_s = check_sample_time(dt_s)
        u_max = float(u_max_v)
        if not math.isfinite(u_max) or u_max <= 0.0:
            raise ValueError(f"u_max_v = {u_max_v!r} must be finite and > 0 V (the joint's "
                             "valves: 2.5)")
        _check_joint_spaces(self.name, observation_space, action_space)
        g = self.law_gains
        if self._obs is None or self._obs_dt != dt_s:  # the Kalman gain depends on dt only
            self._obs = JointObserver(
                self.nominal_params, dt_s, g.observer_q_omega_rad_s, g.observer_q_pressure_pa,
                g.observer_q_torque_n_m, g.observer_angle_std_rad, g.observer_pressure_std_pa,
                g.valve_bandwidth_hz, self.drive_gains.sum_setpoint_pa, n=n)
            self._obs_dt = dt_s
        else:
            self._obs.reset(n)
        self.dt_s = dt_s
        self.u_max_v = u_max
        self.n = n
        self._st = np.zeros((n, _COLUMNS + len(LAST)))
        self._k = self._constants()
        self._drive_st = np.zeros((n, DRIVE_COLUMNS + len(DRIVE_LAST)))
        self._drive_peek = np.zeros_like(self._drive_st)
        self._drive_k = drive_constants(self.drive_gains, dt_s, u_max)
        self._u_law = np.zeros(n)
        self._stepped = False

    def _constants(self) -> np.ndarray:
        g, dt, lam, o = self.law_gains, self.dt_s, self.law_gains.lam, self._obs
        assert dt is not None and o is not None
        return np.array([
            dt, 3.0 * lam, 3.0 * lam**2, lam**3,
            g.k_switch, g.phi, float(g.reinit_on_jump), spool_decay(dt, g.valve_bandwidth_hz),
            o.h, float(o.n_sub), o.spool_half, self.u_max_v,
        ])

    def _act(self, obs: np.ndarray) -> NDArray[np.float32]:
        out = np.empty((obs.shape[0], 2), np.float32)
        self._stepped = True
        o = self._obs
        if _smc_joint_step(obs, o.z, self._st, o.gain, self._p, self._q, self._k,
                           self._drive_st, self._drive_peek, self._drive_k, self._u_law, out):
            rigs = np.flatnonzero(np.isnan(out[:, 0]))
            i = int(rigs[0])
            raise NonFiniteCommandError(
                f"{self.name} computed a non-finite command (u = "
                f"{self._st[i, _COLUMNS + LAST.index('u')]} V, u_c = "
                f"{self._drive_st[i, DRIVE_COLUMNS + DRIVE_LAST.index('u_c')]} V) from "
                f"observation {obs[i]} (joint {i}; {rigs.size} of {out.shape[0]} failed)",
                rigs, out)
        return out

    @property
    def last(self) -> dict[str, NDArray[np.float64]]:
        """The latest internals of every joint: the law's (``e`` rad, ``de`` rad/s,
        ``dde`` rad/s^2, ``ie`` rad s, ``s`` rad/s^2, ``f`` rad/s^3, ``g`` rad/s^3 per V,
        ``u_des`` and ``u`` V) and the drive's (``p_sum``, ``p_sum_error`` Pa, ``u_c``,
        ``u1``, ``u2`` V), name -> array (n,); empty before the first sample after a
        reset."""
        if not self._stepped:
            return {}
        out = {k: self._st[:, _COLUMNS + j].copy() for j, k in enumerate(LAST)}
        out.update({k: self._drive_st[:, DRIVE_COLUMNS + j].copy()
                    for j, k in enumerate(DRIVE_LAST)})
        return out

    def __repr__(self) -> str:
        return (f"JointSMC(name={self.name!r}, law={self.law_gains}, "
                f"drive={self.drive_gains})")


def smc_joint(nominal_params: JointParams | Mapping[str, Any] | None = None,
              **overrides: Any) -> JointSMC:
    """The traditional integral SMC on the joint's own third-order model, through the
    differential drive: ``controllers.make("smc_joint")`` (module docstring)."""
    return JointSMC(nominal_params, **overrides)
