"""Traditional integral sliding-mode control with model-based equivalent control.

The design the paper compares against (Slotine's integral surface; the docs' model page,
docs/model.md, "The controllers, as implemented").
The third-order model of the muscle, from eq 4 differentiated once with eq 15:

.. math::

    \\dddot x = f + g u, \\qquad
    g = \\frac{(A - \\mu v) R T K_{av} \\Psi}{M V}, \\qquad
    f = \\frac{A'(x) v P_g - (A - \\mu v) P A v / V - c a - \\mu a P_g - k v}{M}

with ``A = force_area``, ``A' = force_area_slope``, ``V = volume`` and ``Psi =
valve.psi`` evaluated by the SAME compiled functions as the plant, on the controller's
own nominal parameters (``nominal_params``; default the reconstructed plant), so model
mismatch can be studied. With lambda NOT squared:

.. math::

    s = \\Big(\\frac{d}{dt} + \\lambda\\Big)^3 \\int e
      = \\ddot e + 3\\lambda \\dot e + 3\\lambda^2 e + \\lambda^3 \\int e

.. math::

    u = \\frac{\\dddot x_D - f - 3\\lambda \\ddot e - 3\\lambda^2 \\dot e - \\lambda^3 e
              - K \\,\\mathrm{sat}(s/\\phi)}{g}, \\quad \\text{clipped to } \\pm u_{max}

Units: e m, de m/s, dde m/s^2, s m/s^2, f and K m/s^3, g m/s^3 per V, u V.

Valve branch. ``g`` depends on the sign of ``u`` (fill: Psi(Ps, P); vent: Psi(P,
Patm), eq 13). Both branches give g > 0, so the sign of the command equals the sign of
``nu - f`` (``nu`` the numerator without ``f``): the controller computes ``nu - f`` once,
picks the fill branch when it is >= 0 and the vent branch otherwise, and divides by that
branch's g. The choice is therefore consistent (the command has the sign of the branch
it was computed with) and unique. g is floored at ``G_FLOOR`` (near Ps when filling, or
near Patm when venting, the valve can do almost nothing and the command saturates).

Measurements and estimator. Pressure: the measured gauge pressure plus the NOMINAL
Patm, clamped to the nominal [Patm, Ps], used as is in f and g. Position, velocity and
acceleration: :class:`ModelObserver`, a steady-state Kalman filter on the nominal plant
(eq 16 through :func:`pam_gym.dynamics.derivative`, with the nominal spool lag) plus an
unknown constant force ``d`` in eq 4, corrected each sample by the measured position
and pressure; ``a = eq 4 (x, v, P) + d / M`` from its state. Why a model-based observer
and not a kinematic one (a linear observer or filtered differentiator on the position
alone): ``f`` contains ``-(c + mu Pg) a / M``, about -3000 1/s times the acceleration on
the reconstructed plant, i.e. the equivalent control cancels the muscle's stiff
mechanical damping (its eigenvalue of -3173 1/s at mid-stroke, tests/test_physics.py,
lies at the 1 kHz loop's Nyquist rate). A kinematic estimate of ``a`` is either too
noisy (every m/s^2 of error costs about 3000 / g = 0.7 V, with the input gain g = 4314
m/s^3 per V at mid-stroke of tests/test_controllers.py) or too late, and a late
cancellation of that damping is positive feedback. Why the force state ``d``: a
stiffness error ``dk`` of the nominal model shows up at rest as a spurious acceleration
``dk x / M`` (15 % at the paper's offset: 0.15 x 9.5 N/mm x 15.88 mm / 0.45 kg = 50
m/s^2), which the equivalent control would turn into about 50 x 3000 / 4314 = 35 V, far
beyond the valve's 2.5 V; ``d`` absorbs it. ``d`` starts at the value that balances eq 4
on the first readings (episodes start at rest).

Valve lag. The law wants the spool opening ``u_des = (nu - f) / g`` over the next
period, but the spool follows the command through a first-order lag (109 Hz on the lab
rig, unmodelled in the third-order model). The command is the one that brings the
spool from its estimated opening ``u_s`` to ``u_des`` in one period,
``u = (u_des - d_s u_s) / (1 - d_s)``, ``d_s = exp(-2 pi f_v dt)`` (about 2 u_des - u_s
at 109 Hz), clipped to +-u_max. ``valve_bandwidth_hz = math.inf`` switches it (and the
observer's lag) off. The inversion is not what keeps the law stable: on the lab rig the
law tracks the paper's 1 Hz sine as closely without it (max error 0.55 mm after the
first second either way), and the inversion raises the mean step-to-step change of the
command from 0.019 to 0.033 V (``tests/test_controllers.py``, seed 0).

Integral and anti-windup (Slotine and Li, sec. 7.1): ``int e`` starts at the value that
puts the first state on the surface (s = 0) and, with ``reinit_on_jump``, is reset the
same way when the reference jumps (a change of x_ref that v_ref does not explain by
more than ``JUMP_M``). While the command is saturated the surface is moved through the
current state (int e set so that s = 0) instead of integrating: this is back-calculation
onto the surface, and leaves no residual s to be worked off at the rate K afterwards.

Tuning, on the training family and never on the five evaluation experiments: grids
over lambda in {10 .. 200} 1/s, K in {0, 50, 200, 500} m/s^3, phi in {0.05, 0.2, 1} m/s^2
and the observer's pressure process noise in {2, 5, 20} Pa, scored on the lab-fidelity
reconstructed plant over ``pam_gym.references.random_reference`` seeds 100-115 (6 s
each) with the score J of :mod:`pam_gym.controllers.pid`. The score is flat over a wide
region of lambda and K; lambda = 80, K = 200, phi = 0.2 is the point of that region whose
command chatters least, and 5 Pa of pressure process noise keeps the chatter low. The
velocity and force process noises were set, not searched. The grids are not in the
repository. ``pam-tune`` is the route that is (docs/tuning.md): ``pam-tune --controller
smc --trials 500 --out eval/tuned/lab/smc.json`` gives gains close to these that improve
every paper figure; the verdict (``python -m pam_gym.eval.verdict``) scores both, as
"smc (shipped)" and "smc (tuned)". ``pam-eval --controller smc`` scores the defaults.

Batches: each rig has its own observer state (a row of :attr:`ModelObserver.z`) and its
own integral and previous reference (a row of the controller's state); all rigs share
the nominal model, its Kalman gain and the gains. :func:`_smc_step` runs the law and the
observer rig by rig in compiled code; ``act`` is the case n = 1
(:mod:`pam_gym.controllers.base`). The observer's correction ``L r`` (4 x 2 times the
two innovations) is computed as ``fma(L[j, 0], r_x, L[j, 1] r_P)``: one rounding for the
sum, the same on every CPU.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic
from numpy.typing import ArrayLike, NDArray

from pam_gym._index import KAV, MU, PATM, PS, C, R, T
from pam_gym._index import K as K_SPRING
from pam_gym._index import M as MASS
from pam_gym.controllers.base import BaseBatchController, gain, store_action
from pam_gym.controllers.filters import check_batch_size, clip, integrator_peek
from pam_gym.dynamics import advance, equilibrium_pressure, substeps_for
from pam_gym.muscle import acceleration, force_area, force_area_slope, volume
from pam_gym.observation import (
    OBS_A_REF,
    OBS_J_REF,
    OBS_P_MEAS,
    OBS_SCALES,
    OBS_V_REF,
    OBS_X_MEAS,
    OBS_X_REF,
)
from pam_gym.params import PAMParams, resolve_params
from pam_gym.references import PAPER_OFFSET_M
from pam_gym.valve import psi, spool_decay

__all__ = ["SMC", "SMCGains", "ModelObserver", "third_order_model", "G_FLOOR"]

#: Smallest input gain the SMC divides by, m/s^3 per V.
G_FLOOR = 1.0
#: A change of x_ref within one sample that v_ref does not explain by more than this is
#: a jump (a step in the reference), m.
JUMP_M = 1e-4

# Columns of an observer row (ModelObserver.z).
_ZX, _ZV, _ZP, _ZD, _ZSPOOL, _ZPRIMED = 0, 1, 2, 3, 4, 5
_Z_COLUMNS = 6
# Columns of the SMC's own row: int e dt (m s), previous x_ref (m), has a previous (0/1).
_IE, _XREF_PREV, _HAS_PREV = 0, 1, 2
_COLUMNS = 3  # then the LAST values
_INF = math.inf


@intrinsic
def _fma(typingctx, a, b, c):  # noqa: ARG001 - numba's intrinsic signature
    """a * b + c with one rounding (LLVM's fma: the instruction, or libm's fma)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):  # noqa: ARG001
        d = ir.DoubleType()
        fn = builder.module.declare_intrinsic("llvm.fma", [d], ir.FunctionType(d, [d, d, d]))
        return builder.call(fn, args)

    return sig, codegen


@njit(cache=True)
def third_order_model(
    x: float, v: float, a: float, pressure: float, p: np.ndarray
) -> tuple[float, float, float]:
    """The model x\'\'\' = f + g u: (f m/s^3, g_fill, g_vent m/s^3 per V).

    :param x: contraction, m. :param v: velocity, m/s. :param a: acceleration, m/s^2.
    :param pressure: absolute chamber pressure, Pa.
    :param p: packed nominal parameters (:meth:`PAMParams.as_array`).
    """
    A = force_area(x, p)
    dA = force_area_slope(x, p)
    V = volume(x, p)
    pg = pressure - p[PATM]
    a_eff = A - p[MU] * v
    f = (dA * v * pg - a_eff * pressure * A * v / V - p[C] * a - p[MU] * a * pg
         - p[K_SPRING] * v) / p[MASS]
    common = a_eff * p[R] * p[T] * p[KAV] / (p[MASS] * V)
    g_fill = common * psi(p[PS], pressure, p)
    g_vent = common * psi(pressure, p[PATM], p)
    return f, g_fill, g_vent


@njit(cache=True, inline="always")
def observer_correct(z: np.ndarray, i: int, x_meas: float, pressure: float,
                     gain_matrix: np.ndarray, p: np.ndarray) -> tuple[float, float, float, float]:
    """Fuse rig i's reading (m, Pa absolute) into row i of ``z`` -> (x m, v m/s, a m/s^2,
    d N). An unprimed row starts at rest on the reading with the d that balances eq 4."""
    if z[i, _ZPRIMED] == 0.0:
        z[i, _ZX] = x_meas
        z[i, _ZV] = 0.0
        z[i, _ZP] = pressure
        z[i, _ZD] = -p[MASS] * acceleration(x_meas, 0.0, pressure, p)
        z[i, _ZSPOOL] = 0.0
        z[i, _ZPRIMED] = 1.0
    else:
        r_x = x_meas - z[i, _ZX]
        r_p = pressure - z[i, _ZP]
        for j in range(4):
            z[i, j] = z[i, j] + _fma(gain_matrix[j, 0], r_x, gain_matrix[j, 1] * r_p)
        z[i, _ZP] = clip(z[i, _ZP], p[PATM], p[PS])
    x, v, P, d = z[i, _ZX], z[i, _ZV], z[i, _ZP], z[i, _ZD]
    return x, v, acceleration(x, v, P, p) + d / p[MASS], d


@njit(cache=True, inline="always")
def observer_predict(z: np.ndarray, i: int, u_cmd: float, h: float, n_sub: int,
                     spool_half: float, p: np.ndarray, scratch: np.ndarray) -> None:
    """Advance row i of ``z`` over one period with the command ``u_cmd`` (V) held.

    The plant's own integrator :func:`pam_gym.dynamics.advance` (RK4 sub-steps, command
    held, spool lag exact, P clamped) on the NOMINAL parameters, with the estimated force
    bias ``d`` (N, held constant) added to the equation of motion: M dv/dt = (eq 4) + d.
    ``scratch``: a float64 array of 4 (the integrator's state).
    """
    scratch[0], scratch[1], scratch[2], scratch[3] = z[i, _ZX], z[i, _ZV], z[i, _ZP], z[i, _ZSPOOL]
    advance(scratch, u_cmd, h, n_sub, spool_half, p, z[i, _ZD] / p[MASS])
    z[i, _ZX], z[i, _ZV], z[i, _ZP], z[i, _ZSPOOL] = scratch[0], scratch[1], scratch[2], scratch[3]


@njit(cache=True)
def _correct_rows(z, x_meas, pressure, gain_matrix, p, out):
    for i in range(z.shape[0]):
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = observer_correct(
            z, i, x_meas[i], pressure[i], gain_matrix, p)


@njit(cache=True)
def _predict_rows(z, u_cmd, h, n_sub, spool_half, p):
    scratch = np.empty(4)
    for i in range(z.shape[0]):
        observer_predict(z, i, u_cmd[i], h, n_sub, spool_half, p, scratch)


class ModelObserver:
    """State observer on the nominal plant with a force-bias state (a Kalman filter), for
    ``n`` rigs at once (one row of :attr:`z` each).

    State ``z = [x m, v m/s, P Pa, d N]`` plus the spool opening (V, known from the
    commands). ``d`` is an unknown constant force in eq 4 (M dv/dt = ... + d): it absorbs
    what the nominal model gets wrong in the force balance (stiffness, payload weight,
    friction), so that a mismatched model does not see a spurious acceleration
    ``d / M`` at rest, which the equivalent control would amplify by about c / M
    (2900 1/s). Each sample: correct ``z += L (y - [x, P])`` with the measured
    contraction and absolute pressure, then, once the command is known, predict one period
    with :func:`observer_predict` (the plant's own derivative on the NOMINAL parameters and
    the nominal spool lag). ``L`` (4 x 2) is the steady-state Kalman gain of the predictor
    linearised at X_LIN_M (mid-stroke, at rest, valve closed), for random-walk
    process noise ``q_velocity_m_s`` on v, ``q_pressure_pa`` on P and ``q_force_n`` on d
    per sample, and measurement noise ``position_std_m`` and ``pressure_std_pa``; it is
    the same for every rig. With the defaults of :class:`SMCGains` on the reconstructed
    plant the a-priori error map ``A (I - L H)`` has eigenvalue moduli 0.073, 0.939
    (twice) and 0.984 (the predictor alone: two on the unit circle), and the nonlinear
    observer's error decays at that rate (``tests/test_controllers.py``).

    :param p: packed nominal parameters. :param dt_s: sample time, s.
    :param q_velocity_m_s: m/s. :param q_pressure_pa: Pa. :param q_force_n: N.
    :param position_std_m: m. :param pressure_std_pa: Pa.
    :param valve_bandwidth_hz: nominal spool bandwidth, Hz (``math.inf``: no lag).
    :param n: number of rigs.
    """

    X_LIN_M = PAPER_OFFSET_M  #: linearisation point, m (the paper's offset, mid-stroke)

    def __init__(self, p: np.ndarray, dt_s: float, q_velocity_m_s: float,
                 q_pressure_pa: float, q_force_n: float, position_std_m: float,
                 pressure_std_pa: float, valve_bandwidth_hz: float, n: int = 1) -> None:
        from scipy.linalg import solve_discrete_are  # only needed here

        self.p = p
        self.n_sub, self.h = substeps_for(dt_s, p)
        self.spool_half = spool_decay(0.5 * self.h, valve_bandwidth_hz)
        x0 = self.X_LIN_M
        z0 = np.array([x0, 0.0, equilibrium_pressure(x0, p), 0.0, 0.0, 1.0])
        jac = np.zeros((4, 4))
        for i, eps in enumerate((1e-6, 1e-5, 10.0, 1e-2)):
            pm = np.array([z0, z0])
            pm[0, i] += eps
            pm[1, i] -= eps
            _predict_rows(pm, np.zeros(2), self.h, self.n_sub, 0.0, p)
            jac[:, i] = (pm[0, :4] - pm[1, :4]) / (2.0 * eps)
        H = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
        q = np.diag([1e-18, q_velocity_m_s**2, q_pressure_pa**2, q_force_n**2])
        r = np.diag([position_std_m**2, pressure_std_pa**2])
        cov = solve_discrete_are(jac.T, H.T, q, r)
        #: the Kalman gain L, 4 x 2 (rows x, v, P, d; columns the x and P innovations)
        self.gain = np.ascontiguousarray(cov @ H.T @ np.linalg.inv(H @ cov @ H.T + r))
        self.n = check_batch_size(n)
        #: per rig: x m, v m/s, P Pa, d N, spool opening V, primed (0/1)
        self.z = np.zeros((self.n, _Z_COLUMNS))

    def reset(self, n: int | None = None) -> None:
        """Forget the past (of ``n`` rigs, if given); each rig's next sample starts at
        rest on its readings, with the d that balances eq 4 there."""
        if n is not None:
            self.n = check_batch_size(n)
        self.z = np.zeros((self.n, _Z_COLUMNS))

    def correct(self, x_meas: ArrayLike, pressure: ArrayLike
                ) -> tuple[NDArray[np.float64], ...]:
        """Fuse one reading per rig (m, Pa absolute; shape (n,)) -> estimates (x m,
        v m/s, a m/s^2, d N), each of shape (n,)."""
        x = self._rows(x_meas, "x_meas")
        pr = self._rows(pressure, "pressure")
        out = np.empty((self.n, 4))
        _correct_rows(self.z, x, pr, self.gain, self.p, out)
        return out[:, 0], out[:, 1], out[:, 2], out[:, 3]

    @property
    def spool(self) -> NDArray[np.float64]:
        """Estimated spool opening of each rig, expressed as the command it realises, V."""
        return self.z[:, _ZSPOOL].copy()

    def predict(self, u_v: ArrayLike) -> None:
        """Advance every rig's estimate over one period with its command (V, shape (n,))
        held."""
        _predict_rows(self.z, self._rows(u_v, "u_v"), self.h, self.n_sub, self.spool_half,
                      self.p)

    def _rows(self, values: ArrayLike, what: str) -> NDArray[np.float64]:
        arr = np.asarray(values, dtype=np.float64)
        if arr.shape != (self.n,):
            raise ValueError(f"ModelObserver of n = {self.n} rigs: {what} needs shape "
                             f"({self.n},), got {arr.shape}")
        return np.ascontiguousarray(arr)


@njit(cache=True)
def _smc_step(obs: np.ndarray, z: np.ndarray, st: np.ndarray, gain_matrix: np.ndarray,
              p: np.ndarray, k: np.ndarray, out: np.ndarray) -> int:
    """One sample of the integral SMC and its observer for every rig (row) of ``obs``;
    returns the number of rigs whose command was not finite. ``k``: the constants of
    :meth:`SMC._reset_state`."""
    dt, lam_3, lam2_3, lam_cube = k[0], k[1], k[2], k[3]
    k_switch, phi, reinit, spool_d = k[4], k[5], k[6] != 0.0, k[7]
    h, n_sub, spool_half = k[8], int(k[9]), k[10]
    u_max, low, high = k[11], k[12], k[13]
    scratch = np.empty(4)
    bad = 0
    for i in range(obs.shape[0]):
        x_meas = np.float64(obs[i, OBS_X_MEAS]) * OBS_SCALES[OBS_X_MEAS]
        p_meas = np.float64(obs[i, OBS_P_MEAS]) * OBS_SCALES[OBS_P_MEAS]
        x_ref = np.float64(obs[i, OBS_X_REF]) * OBS_SCALES[OBS_X_REF]
        v_ref = np.float64(obs[i, OBS_V_REF]) * OBS_SCALES[OBS_V_REF]
        a_ref = np.float64(obs[i, OBS_A_REF]) * OBS_SCALES[OBS_A_REF]
        j_ref = np.float64(obs[i, OBS_J_REF]) * OBS_SCALES[OBS_J_REF]
        pressure = clip(p_meas + p[PATM], p[PATM], p[PS])  # measured, nominal Patm
        x, v, a, _ = observer_correct(z, i, x_meas, pressure, gain_matrix, p)
        e = x - x_ref
        de = v - v_ref
        dde = a - a_ref
        has_prev = st[i, _HAS_PREV] != 0.0
        jump = has_prev and abs(x_ref - st[i, _XREF_PREV] - v_ref * dt) > JUMP_M
        # the int e that puts the current state on the surface (s = 0)
        ie_surface = -(dde + lam_3 * de + lam2_3 * e) / lam_cube
        if not has_prev or (jump and reinit):
            st[i, _IE] = ie_surface - e * dt  # Slotine: start on the surface
        st[i, _XREF_PREV] = x_ref
        st[i, _HAS_PREV] = 1.0
        trial = integrator_peek(st[i, _IE], e, dt, -_INF, _INF)
        s = dde + lam_3 * de + lam2_3 * e + lam_cube * trial
        f, g_fill, g_vent = third_order_model(x, v, a, pressure, p)
        nu = j_ref - lam_3 * dde - lam2_3 * de - lam_cube * e
        nu -= k_switch * clip(s / phi, -1.0, 1.0)
        demand = nu - f  # sign of demand = sign of u: picks the valve branch
        g_u = g_fill if demand >= 0.0 else g_vent
        if G_FLOOR > g_u:
            g_u = G_FLOOR
        u_des = demand / g_u  # the opening the law wants over the next period
        # valve-lag inversion: the command that brings the spool to u_des in one period
        u_raw = (u_des - spool_d * z[i, _ZSPOOL]) / (1.0 - spool_d)
        if abs(u_raw) > u_max:  # anti-windup: move the surface through the state
            st[i, _IE] = ie_surface
        else:
            st[i, _IE] = integrator_peek(st[i, _IE], e, dt, -_INF, _INF)
        ie = st[i, _IE]
        u = clip(u_raw, -u_max, u_max)
        observer_predict(z, i, u, h, n_sub, spool_half, p, scratch)
        L = _COLUMNS
        st[i, L], st[i, L + 1], st[i, L + 2], st[i, L + 3], st[i, L + 4] = e, de, dde, ie, s
        st[i, L + 5], st[i, L + 6], st[i, L + 7], st[i, L + 8] = f, g_u, u_des, u
        bad += store_action(out, i, u, u_max, low, high)
    return bad


@dataclass(frozen=True)
class SMCGains:
    """Settings of the integral SMC (tuned as described in the module docstring)."""

    lam: float = gain(80.0, "1/s", doc="surface bandwidth lambda, NOT squared",
                      tune=(5.0, 500.0))
    k_switch: float = gain(200.0, "m/s^3", "nonnegative", doc="switching gain K",
                           tune=(1.0, 5e4))
    phi: float = gain(0.2, "m/s^2", doc="boundary layer of sat(s/phi)", tune=(1e-3, 20.0))
    observer_q_velocity_m_s: float = gain(
        1e-4, "m/s", doc="observer: velocity process noise per sample, 1 sigma",
        tune=(1e-6, 1e-2),
    )
    observer_q_pressure_pa: float = gain(
        5.0, "Pa", doc="observer: pressure process noise per sample, 1 sigma",
        tune=(0.1, 500.0),
    )
    observer_q_force_n: float = gain(
        0.05, "N", doc="observer: force-bias process noise per sample, 1 sigma",
        tune=(1e-5, 10.0),
    )
    observer_position_std_m: float = gain(
        4.5e-6, "m", doc="observer: position reading noise, 1 sigma (lab: noise + quantum)"
    )
    observer_pressure_std_pa: float = gain(
        300.0, "Pa", doc="observer: pressure reading noise, 1 sigma (lab)"
    )
    reinit_on_jump: bool = gain(
        True, "", "bool", doc="re-initialise int e so that s = 0 at a reference jump"
    )
    valve_bandwidth_hz: float = gain(
        109.0, "Hz", "positive_or_inf",
        doc="nominal spool lag, inverted by the law and modelled by the observer (math.inf: none)",
    )


class SMC(BaseBatchController):
    """Integral sliding-mode controller with model-based equivalent control, for one rig
    or a batch (:class:`pam_gym.controllers.base.BatchController`; every rig believes in
    the same nominal model).

    :param nominal_params: the model the controller believes in: a ``PAMParams``, a
        preset name or a dict of overrides on ``reconstructed`` (default: reconstructed).
    :param overrides: gains of :class:`SMCGains` (lam 1/s, k_switch m/s^3, phi m/s^2,
        observer settings).
    """

    name = "smc"
    Gains = SMCGains
    COLUMNS = _COLUMNS
    #: e m, de m/s, dde m/s^2, int e m s, s m/s^2, f m/s^3, g m/s^3 per V, u_des V, u V
    LAST = ("e", "de", "dde", "ie", "s", "f", "g", "u_des", "u")

    def __init__(
        self, nominal_params: PAMParams | str | Mapping[str, float] | None = None,
        **overrides: float,
    ) -> None:
        super().__init__(**overrides)
        self.nominal_params = resolve_params(nominal_params)
        self._p = self.nominal_params.as_array()
        self._obs: ModelObserver | None = None
        self._obs_dt = math.nan
        self._k = np.zeros(14)

    @property
    def observer(self) -> ModelObserver | None:
        """The observer of the last reset (its ``z`` holds every rig's estimate)."""
        return self._obs

    def _reset_state(self) -> None:
        g, dt, lam = self.gains, self.dt_s, self.gains.lam
        if self._obs is None or self._obs_dt != dt:  # the Kalman gain depends on dt only
            self._obs = ModelObserver(
                self._p, dt, g.observer_q_velocity_m_s, g.observer_q_pressure_pa,
                g.observer_q_force_n, g.observer_position_std_m, g.observer_pressure_std_pa,
                g.valve_bandwidth_hz, n=self.n,
            )
            self._obs_dt = dt
        else:
            self._obs.reset(self.n)
        obs = self._obs
        self._k = np.array([
            dt, 3.0 * lam, 3.0 * lam**2, lam**3,
            g.k_switch, g.phi, float(g.reinit_on_jump), spool_decay(dt, g.valve_bandwidth_hz),
            obs.h, float(obs.n_sub), obs.spool_half,
            self.u_max_v, self._low, self._high,
        ])

    def compiled_step(self) -> tuple[Callable[..., int], tuple[np.ndarray, ...]]:
        """``(_smc_step, (observer state, law state, Kalman gain, nominal plant,
        constants))``: the law and its observer as one numba kernel
        (:meth:`pam_gym.controllers.base.BaseBatchController.compiled_step`)."""
        o = self._obs
        return _smc_step, (o.z, self._st, o.gain, self._p, self._k)

    def _step(self, obs: np.ndarray, out: np.ndarray) -> int:
        # compiled_step's call written out: act() pays no tuple per sample
        o = self._obs
        return _smc_step(obs, o.z, self._st, o.gain, self._p, self._k, out)
