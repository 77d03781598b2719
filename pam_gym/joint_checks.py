"""The antagonistic joint's check figures (docs/joint.md), computed from its physics.

``python -m pam_gym.joint_checks`` prints every figure of the docs' joint page:

- the joint's constants (inertia, contraction range, fastest mode and sub-steps);
- the gauge pressures that hold theta = 0 and +-0.3 rad at rest at a pressure sum of
  :data:`HOLD_SUM_PA` (:func:`hold_table`);
- the joint's stiffness, damping and natural frequency at the co-contraction levels
  :data:`COCONTRACTION_SUMS_PA`, by the analytic linearisation (:func:`linearise`) and
  by a finite-difference Jacobian of the compiled right-hand side
  (:func:`linearise_numerically`);
- the agreement of the fixed-step integrator (:func:`pam_gym.joint_dynamics.advance_joint`)
  with ``scipy.integrate.solve_ivp`` (LSODA, rtol 1e-10) on 3 s of closed-loop valve
  voltages, with and without the spool lag (:func:`integrator_agreement`), against the
  tolerances :data:`ANGLE_TOLERANCE_RAD` and :data:`PRESSURE_TOLERANCE_PA` (and, across
  a lagged valve's reversal, :data:`ANGLE_TOLERANCE_REVERSAL_RAD` and
  :data:`PRESSURE_TOLERANCE_REVERSAL_PA`), and the lagged run's errors with 2 to 16
  sub-steps per sample (:func:`substep_convergence`).

tests/test_joint_physics.py and tests/test_joint_integrator.py hold the same figures.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from pam_gym.dynamics import fastest_rate
from pam_gym.joint import CO_CONTRACTION_PA, GRAVITY_M_S2, JointParams, holding_pressures
from pam_gym.joint_dynamics import (
    N_STATE,
    P1,
    P2,
    THETA,
    U_SPOOL1,
    U_SPOOL2,
    advance_joint,
    contractions,
    joint_derivative,
    joint_mechanical_rate,
    joint_rhs,
    joint_substeps,
    range_limit,
    valve_rate_bound,
)
from pam_gym.muscle import force_area, force_area_slope, volume
from pam_gym.valve import spool_decay

__all__ = [
    "HOLD_SUM_PA",
    "HOLD_ANGLES_RAD",
    "COCONTRACTION_SUMS_PA",
    "ANGLE_TOLERANCE_RAD",
    "PRESSURE_TOLERANCE_PA",
    "ANGLE_TOLERANCE_REVERSAL_RAD",
    "PRESSURE_TOLERANCE_REVERSAL_PA",
    "STEP_TIME_S",
    "Linearisation",
    "Agreement",
    "hold_table",
    "linearise",
    "linearise_numerically",
    "agreement_voltages",
    "integrator_agreement",
    "substep_convergence",
    "THROUGHPUT_SIZES",
    "THROUGHPUT_STEPS",
    "vector_throughputs",
    "main",
]

#: Pressure sum (both GAUGE pressures) of the holding-pressure table, Pa.
HOLD_SUM_PA = CO_CONTRACTION_PA
#: Angles of the holding-pressure table, rad.
HOLD_ANGLES_RAD = (-0.3, 0.0, 0.3)
#: The two co-contraction levels (sums of both gauge pressures) of the stiffness table, Pa.
COCONTRACTION_SUMS_PA = (100e3, 300e3)

#: Largest difference of the fixed-step angle from LSODA's at any sample, rad (20 nm of
#: cable at the pulley, the linear rig's tolerance): without the spool lag over the whole
#: run, with it until a valve reverses within a sub-step.
ANGLE_TOLERANCE_RAD = 1e-6
#: Largest difference of either fixed-step pressure from LSODA's at any sample, Pa (as
#: :data:`ANGLE_TOLERANCE_RAD`).
PRESSURE_TOLERANCE_PA = 0.1
#: The same over a run in which a lagged spool reverses through 0 V within a sub-step, rad
#: (1 um of cable): eq 13 switches from venting to filling there, the flow has a kink in
#: time, and RK4 across a kink converges at second order, not fourth (docs/joint.md).
ANGLE_TOLERANCE_REVERSAL_RAD = 5e-5
#: Pressure tolerance over such a run, Pa.
PRESSURE_TOLERANCE_REVERSAL_PA = 10.0
#: The agreement runs' voltages steer a 1 Hz sine until this time and a step after it, s.
STEP_TIME_S = 2.0

_PERIOD_S = 1e-3  # the paper's 1 kHz loop
_AGREEMENT_S = 3.0
_RTOL = 1e-10
_ATOL = np.array([1e-12, 1e-10, 1e-6, 1e-6, 1e-12, 1e-12])  # rad, rad/s, Pa, Pa, V, V
# The closed loop that makes the voltages (agreement_voltages).
_KQ_V_PER_PA = 3e-5  # pressure feedback to the holding pressures: 1 V per 33 kPa
_KTH_V_PER_RAD = 20.0  # angle feedback: 1 V per mm of cable at r = 20 mm


@dataclass(frozen=True)
class Linearisation:
    """The joint linearised at rest at an angle with both valves closed.

    ``J theta'' + B theta' + K theta = 0`` about the hold, K the stiffness with the air
    trapped (valves closed, isothermal) = ``stiffness_pressure`` (pressures held) +
    ``stiffness_air`` (the trapped air's compression).

    :param pressure_sum_pa: the co-contraction, sum of both gauge pressures, Pa.
    :param stiffness_pressure: -d(torque)/d(theta) at the pressures held, N m/rad.
    :param stiffness_air: the air columns' share, N m/rad.
    :param stiffness: K, valves closed, N m/rad.
    :param damping: B, N m s/rad.
    :param natural_hz: undamped natural frequency sqrt(K / J) / (2 pi), Hz.
    :param damping_ratio: B / (2 sqrt(K J)), dimensionless.
    :param eigenvalues: the non-zero pair of J s^2 + B s + K = 0, 1/s, slower first (real
        when the joint is overdamped, damping_ratio > 1).
    """

    pressure_sum_pa: float
    stiffness_pressure: float
    stiffness_air: float
    stiffness: float
    damping: float
    natural_hz: float
    damping_ratio: float
    eigenvalues: tuple[complex, complex]


@dataclass(frozen=True)
class Agreement:
    """The fixed-step integrator against LSODA on one run of voltages.

    :param angle_error_rad: largest |theta_fixed - theta_lsoda| over the samples, rad.
    :param pressure_error_pa: largest |P_fixed - P_lsoda| of either muscle, Pa.
    :param angle_error_sine_rad: the same over the sine, t <= STEP_TIME_S, rad.
    :param pressure_error_sine_pa: the same over the sine, Pa.
    :param samples: number of 1 ms samples compared.
    :param spool_bandwidth_hz: the spools' lag (inf: none).
    :param u_min, u_max: the lowest and highest voltage applied to either valve, V.
    """

    angle_error_rad: float
    pressure_error_pa: float
    angle_error_sine_rad: float
    pressure_error_sine_pa: float
    samples: int
    spool_bandwidth_hz: float
    u_min: float
    u_max: float


def hold_table(joint: JointParams | None = None, pressure_sum_pa: float = HOLD_SUM_PA,
               angles_rad: Sequence[float] = HOLD_ANGLES_RAD) -> list[tuple[float, float, float]]:
    """(theta rad, Pg1 Pa, Pg2 Pa) that hold each angle at rest
    (:func:`pam_gym.joint.holding_pressures`)."""
    joint = joint or JointParams()
    return [(th, *holding_pressures(joint, th, pressure_sum_pa)) for th in angles_rad]


def linearise(joint: JointParams | None = None, pressure_sum_pa: float = HOLD_SUM_PA,
              theta: float = 0.0) -> Linearisation:
    """The analytic linearisation at rest at ``theta`` (valves closed).

    With the pressures held, ``-d(torque)/d(theta) = r^2 (Pg1 |A'(x1)| + Pg2 |A'(x2)|)
    + m g l cos(theta)`` (eq 3's area shrinking as a muscle contracts, and the weight).
    With the valves closed each chamber's air is trapped: ``dP_i = -P_i A_i dx_i / V_i``
    (eqs 6, 14 with no flow), adding ``r^2 (P1 A1^2 / V1 + P2 A2^2 / V2)``. The damping is
    ``B = b_j + r^2 (2 c + mu (Pg1 + Pg2))`` (eq 4 on each muscle's rate +-r theta').
    """
    joint = joint or JointParams()
    p = joint.muscle.as_array()
    q = joint.as_array()
    g1, g2 = holding_pressures(joint, theta, pressure_sum_pa)
    x1, x2 = contractions(theta, q)
    r2 = joint.r**2
    patm = joint.muscle.Patm
    k_p = (r2 * (-g1 * force_area_slope(x1, p) - g2 * force_area_slope(x2, p))
           + joint.m * GRAVITY_M_S2 * joint.l * math.cos(theta))
    k_air = r2 * sum((g + patm) * force_area(x, p) ** 2 / volume(x, p)
                     for g, x in ((g1, x1), (g2, x2)))
    b = joint.b_j + r2 * (2.0 * joint.muscle.c + joint.muscle.mu * (g1 + g2))
    return _linearisation(joint, pressure_sum_pa, k_p, k_air, b)


def _linearisation(joint: JointParams, s: float, k_p: float, k_air: float, b: float,
                   pair: tuple[complex, complex] | None = None) -> Linearisation:
    k = k_p + k_air
    if pair is None:  # the roots of J s^2 + B s + K
        root = np.sqrt(complex(b * b - 4.0 * joint.J * k))
        pair = ((-b + root) / (2.0 * joint.J), (-b - root) / (2.0 * joint.J))
    return Linearisation(s, k_p, k_air, k, b, math.sqrt(k / joint.J) / (2.0 * math.pi),
                         b / (2.0 * math.sqrt(k * joint.J)), pair)


def _jacobian(joint: JointParams, y: np.ndarray) -> np.ndarray:
    """Central-difference Jacobian of the compiled right-hand side in (theta, omega, P1, P2),
    valves closed."""
    p = joint.muscle.as_array()
    q = joint.as_array()
    steps = np.array([1e-6, 1e-5, 1.0, 1.0])  # rad, rad/s, Pa, Pa
    jac = np.empty((4, 4))
    for j in range(4):
        yp, ym = y.copy(), y.copy()
        yp[j] += steps[j]
        ym[j] -= steps[j]
        jac[:, j] = (np.array(joint_derivative(*yp, 0.0, 0.0, p, q))
                     - np.array(joint_derivative(*ym, 0.0, 0.0, p, q))) / (2.0 * steps[j])
    return jac


def linearise_numerically(joint: JointParams | None = None,
                          pressure_sum_pa: float = HOLD_SUM_PA,
                          theta: float = 0.0) -> Linearisation:
    """The linearisation from a finite-difference Jacobian of the compiled RHS.

    At rest with the valves closed the Jacobian's characteristic polynomial is
    ``lambda^2 (lambda^2 + (B / J) lambda + K / J)`` (each chamber's mass of air is
    conserved: two zero eigenvalues), so the non-zero pair gives ``K = J lambda1 lambda2``
    and ``B = -J (lambda1 + lambda2)``; the stiffness at the pressures held is
    ``-J d(omega')/d(theta)``.
    """
    joint = joint or JointParams()
    g1, g2 = holding_pressures(joint, theta, pressure_sum_pa)
    patm = joint.muscle.Patm
    jac = _jacobian(joint, np.array([theta, 0.0, g1 + patm, g2 + patm]))
    eig = np.linalg.eigvals(jac)
    pair = eig[np.argsort(-np.abs(eig))[:2]]  # the other two are zero to rounding
    k = float((pair[0] * pair[1]).real) * joint.J
    b = -float((pair[0] + pair[1]).real) * joint.J
    k_p = -jac[1, 0] * joint.J
    slow, fast = sorted(pair, key=abs)
    return _linearisation(joint, pressure_sum_pa, k_p, k - k_p, b,
                          (complex(slow), complex(fast)))


def _reference(t: float) -> float:
    """The angle the voltages of :func:`agreement_voltages` steer to, rad: a 1 Hz sine of
    0.4 rad for 2 s, then a step to -0.3 rad."""
    return 0.4 * math.sin(2.0 * math.pi * t) if t < STEP_TIME_S else -0.3


def agreement_voltages(state: np.ndarray, t: float, joint: JointParams,
                       pressure_sum_pa: float = HOLD_SUM_PA) -> tuple[float, float]:
    """The valve voltages (u1, u2), V, of the agreement runs at time ``t`` from the state.

    ``u_i = clip(KQ (Pg_hold,i(theta_D) - Pg_i) +- KTH (theta_D - theta), +-u_max)``: each
    valve steers its chamber to the pressure that holds the reference angle
    (:func:`pam_gym.joint.holding_pressures`), the angle term corrects what that misses
    (+ on muscle 1, - on muscle 2). It tracks to a few hundredths of a rad and drives
    both valves through fill and vent; accuracy is not the point.
    """
    th_d = _reference(t)
    g1, g2 = holding_pressures(joint, th_d, pressure_sum_pa)
    patm = joint.muscle.Patm
    corr = _KTH_V_PER_RAD * (th_d - state[THETA])
    u_max = joint.muscle.u_max
    u1 = _KQ_V_PER_PA * (g1 + patm - state[P1]) + corr
    u2 = _KQ_V_PER_PA * (g2 + patm - state[P2]) - corr
    return min(max(u1, -u_max), u_max), min(max(u2, -u_max), u_max)


def integrator_agreement(joint: JointParams | None = None,
                         spool_bandwidth_hz: float = math.inf,
                         duration_s: float = _AGREEMENT_S) -> tuple[Agreement, np.ndarray,
                                                                    np.ndarray]:
    """Run the joint at 1 kHz by ``advance_joint`` and again by LSODA on the same voltages.

    Every 1 ms the voltages are computed from the fixed-step solution's TRUE state
    (:func:`agreement_voltages`), starting at rest at theta = 0 held at
    :data:`HOLD_SUM_PA`; the same voltages then drive ``solve_ivp`` (LSODA, rtol 1e-10),
    one call per zero-order-hold interval from its own previous state.

    :return: the agreement and both state histories ((n + 1, 6) each: fixed, LSODA).
    """
    joint = joint or JointParams()
    p = joint.muscle.as_array()
    q = joint.as_array()
    n_sub, h = joint_substeps(_PERIOD_S, p, q)
    lag = math.isfinite(spool_bandwidth_hz)
    spool_half = spool_decay(0.5 * h, spool_bandwidth_hz)
    tau = 1.0 / (2.0 * math.pi * spool_bandwidth_hz) if lag else 0.0
    g1, g2 = holding_pressures(joint, 0.0, HOLD_SUM_PA)
    state = np.zeros(N_STATE)
    state[P1], state[P2] = g1 + joint.muscle.Patm, g2 + joint.muscle.Patm
    n = round(duration_s / _PERIOD_S)
    fixed = np.empty((n + 1, N_STATE))
    exact = np.empty((n + 1, N_STATE))
    volts = np.empty((n, 2))
    fixed[0] = exact[0] = state
    for k in range(n):
        volts[k] = agreement_voltages(state, k * _PERIOD_S, joint)
        if not advance_joint(state, volts[k, 0], volts[k, 1], h, n_sub, spool_half, p, q):
            raise RuntimeError(f"the fixed-step solution became non-finite at step {k + 1}")
        fixed[k + 1] = state
    y = exact[0].copy()
    for k, (u1, u2) in enumerate(volts):
        sol = solve_ivp(lambda _t, yy, u1=u1, u2=u2: joint_rhs(yy, u1, u2, p, q, tau),
                        (0.0, _PERIOD_S), y, method="LSODA", rtol=_RTOL, atol=_ATOL)
        if not sol.success:
            raise RuntimeError(f"LSODA failed at step {k + 1}: {sol.message}")
        y = sol.y[:, -1]
        exact[k + 1] = y
    if not lag:  # the spool is the command: what LSODA's constant spool states stand for
        exact[1:, U_SPOOL1], exact[1:, U_SPOOL2] = volts[:, 0], volts[:, 1]
    angle = np.abs(fixed[:, THETA] - exact[:, THETA])
    pressure = np.abs(fixed[:, P1:P2 + 1] - exact[:, P1:P2 + 1]).max(axis=1)
    sine = round(STEP_TIME_S / _PERIOD_S) + 1  # samples t_k <= STEP_TIME_S
    agreement = Agreement(float(angle.max()), float(pressure.max()),
                          float(angle[:sine].max()), float(pressure[:sine].max()),
                          n, spool_bandwidth_hz, float(volts.min()), float(volts.max()))
    return agreement, fixed, exact


def substep_convergence(joint: JointParams, fixed: np.ndarray, exact: np.ndarray,
                        spool_bandwidth_hz: float,
                        substeps: Sequence[int] = (2, 4, 8, 16)) -> list[tuple[int, float, float]]:
    """Replay a run of :func:`integrator_agreement` with other sub-step counts.

    The voltages are recomputed from ``fixed`` (:func:`agreement_voltages`, as the run
    computed them) and drive ``advance_joint`` with ``n`` sub-steps of 1 ms / n; each
    replay is compared with the run's LSODA solution ``exact``.

    :return: (n, largest angle error rad, largest pressure error Pa) for each n.
    """
    p = joint.muscle.as_array()
    q = joint.as_array()
    volts = [agreement_voltages(fixed[k], k * _PERIOD_S, joint) for k in range(len(fixed) - 1)]
    rows = []
    for n in substeps:
        h = _PERIOD_S / n
        half = spool_decay(0.5 * h, spool_bandwidth_hz)
        state = fixed[0].copy()
        replay = np.empty_like(fixed)
        replay[0] = state
        for k, (u1, u2) in enumerate(volts):
            advance_joint(state, u1, u2, h, n, half, p, q)
            replay[k + 1] = state
        rows.append((n, float(np.abs(replay[:, THETA] - exact[:, THETA]).max()),
                     float(np.abs(replay[:, P1:P2 + 1] - exact[:, P1:P2 + 1]).max())))
    return rows


def main(argv: Sequence[str] | None = None) -> int:
    """Print the joint's check figures (the module docs). Exit 0."""
    parser = argparse.ArgumentParser(
        prog="python -m pam_gym.joint_checks",
        description="Print the antagonistic joint's check figures (docs/joint.md).")
    parser.add_argument("--skip-integrator", action="store_true",
                        help="leave out the LSODA agreement runs (about 20 s)")
    parser.add_argument("--throughput", action="store_true",
                        help="print only the native vector env's throughput beside "
                             "PAM-Track-v0's (one thread, best of 3 rounds each)")
    parser.add_argument("--envs", type=int, nargs="+", default=list(THROUGHPUT_SIZES),
                        metavar="N", help="batch sizes for --throughput (default: "
                        + " ".join(map(str, THROUGHPUT_SIZES)) + ")")
    parser.add_argument("--steps", type=int, default=THROUGHPUT_STEPS,
                        help=f"timed steps per round for --throughput (default "
                             f"{THROUGHPUT_STEPS})")
    args = parser.parse_args(argv)
    if min(args.envs) < 1 or args.steps < 1:
        parser.error(f"--envs {args.envs} and --steps {args.steps} must be integers >= 1")
    if args.throughput:
        print("Native vector envs, one thread, env-steps/s (best of 3 alternating rounds of "
              f"{args.steps} steps; random references, lab fidelity)")
        print("  num_envs   PAM-Joint-v0   PAM-Track-v0   joint / track")
        for n, joint_rate, track_rate in vector_throughputs(args.envs, args.steps):
            print(f"  {n:8d}   {joint_rate:12.4g}   {track_rate:12.4g}   "
                  f"{joint_rate / track_rate:13.3f}")
        return 0
    joint = JointParams()
    p, q = joint.muscle.as_array(), joint.as_array()
    lo, hi = joint.contraction_range_m
    n_sub, h = joint_substeps(_PERIOD_S, p, q)
    print("PAM-Joint-v0 plant (JointParams() on the reconstructed muscles)")
    print(f"  J = m l^2 + J_add = {joint.J:.4g} kg m^2")
    print(f"  theta_max = {joint.theta_max:.4g} rad: contractions {lo * 1e3:.4g} .. "
          f"{hi * 1e3:.4g} mm in the workspace 0 .. {joint.workspace_m * 1e3:.4g} mm")
    print(f"  weight m g l = {joint.m * GRAVITY_M_S2 * joint.l:.4g} N m; J / r^2 = "
          f"{joint.J / joint.r**2:.3g} kg at the cable")
    print(f"  in range (both contractions in [0, workspace]) while |theta| <= "
          f"{range_limit(q):.4g} rad")
    print(f"  fastest mode bounds: mechanical {joint_mechanical_rate(p, q):.4g} 1/s, valves "
          f"{valve_rate_bound(p):.4g} 1/s (the linear rig's: {fastest_rate(p):.4g} 1/s): "
          f"{n_sub} RK4 sub-steps of {h * 1e3:.4g} ms per 1 ms sample")
    print(f"\nHolding pressures at rest, Pg1 + Pg2 = {HOLD_SUM_PA / 1e3:g} kPa gauge")
    print("  theta (rad)   Pg1 (kPa)   Pg2 (kPa)")
    for th, g1, g2 in hold_table(joint):
        print(f"  {th:+11.2f}   {g1 / 1e3:9.2f}   {g2 / 1e3:9.2f}")
    th = max(HOLD_ANGLES_RAD)
    x1, x2 = contractions(th, q)
    a1, a2 = force_area(x1, p), force_area(x2, p)
    weight = joint.m * GRAVITY_M_S2 * joint.l * math.sin(th)
    print(f"  at {th:+.2f} rad: A(x1) / A(x2) = {a1 / a2:.3f}; the weight "
          f"{weight:.4g} N m accounts for {weight / joint.r / (a1 + a2) / 1e3:.3g} kPa of Pg1")
    print("\nStiffness at theta = 0, valves closed (analytic | finite-difference Jacobian)")
    print("  sum (kPa)   K_P (N m/rad)     K_air (N m/rad)   K (N m/rad)       "
          "B (N m s/rad)     f_n (Hz)          zeta")
    for s in COCONTRACTION_SUMS_PA:
        a, f = linearise(joint, s), linearise_numerically(joint, s)
        cells = [(a.stiffness_pressure, f.stiffness_pressure), (a.stiffness_air, f.stiffness_air),
                 (a.stiffness, f.stiffness), (a.damping, f.damping),
                 (a.natural_hz, f.natural_hz), (a.damping_ratio, f.damping_ratio)]
        print(f"  {s / 1e3:9g}   " + "   ".join(f"{x:6.4g} | {y:<6.4g}" for x, y in cells))
    low = linearise(joint, COCONTRACTION_SUMS_PA[0])
    print(f"  the muscles' viscous damping 2 c r^2 = {2 * joint.muscle.c * joint.r**2:.4g} "
          f"N m s/rad is {2 * joint.muscle.c * joint.r**2 / low.damping:.1%} of B at "
          f"{COCONTRACTION_SUMS_PA[0] / 1e3:g} kPa")
    print("  eigenvalues, valves closed (1/s; and two at 0: each chamber's air is conserved)")
    for s in COCONTRACTION_SUMS_PA:
        a, f = linearise(joint, s), linearise_numerically(joint, s)
        print(f"  {s / 1e3:9g}   " + " | ".join(
            ", ".join(f"{e.real:.4g}" if e.imag == 0 else f"{e:.4g}" for e in lin.eigenvalues)
            for lin in (a, f)))
    if not args.skip_integrator:
        print(f"\nFixed-step RK4 against LSODA (rtol {_RTOL:g}), {_AGREEMENT_S:g} s at 1 kHz "
              f"(1 Hz sine of 0.4 rad, step to -0.3 rad at {STEP_TIME_S:g} s)")
        print(f"  tolerance: {ANGLE_TOLERANCE_RAD:g} rad, {PRESSURE_TOLERANCE_PA:g} Pa; across "
              f"a lagged valve reversal {ANGLE_TOLERANCE_REVERSAL_RAD:g} rad, "
              f"{PRESSURE_TOLERANCE_REVERSAL_PA:g} Pa")
        print("  run                window        angle (rad)  cable (nm)  pressure (Pa)")
        for bw in (math.inf, joint_lab_bandwidth()):
            a, fixed, exact = integrator_agreement(joint, bw)
            lag = "no spool lag" if math.isinf(bw) else f"spool lag {bw:g} Hz"
            for window, th, pr in (
                    (f"t <= {STEP_TIME_S:g} s", a.angle_error_sine_rad, a.pressure_error_sine_pa),
                    (f"0 .. {_AGREEMENT_S:g} s", a.angle_error_rad, a.pressure_error_pa)):
                print(f"  {lag:18s} {window:12s}  {th:11.3g}  {th * joint.r * 1e9:10.3g}  "
                      f"{pr:13.3g}")
            print(f"  {'':18s} voltages {a.u_min:+.2f} .. {a.u_max:+.2f} V")
        print(f"  the lagged run replayed with finer sub-steps (0 .. {_AGREEMENT_S:g} s):")
        print("  sub-steps per ms   angle (rad)   pressure (Pa)")
        for n, th, pr in substep_convergence(joint, fixed, exact, bw):
            print(f"  {n:16d}   {th:11.3g}   {pr:13.3g}")
    return 0


#: Batch sizes and timed steps of :func:`vector_throughputs`.
THROUGHPUT_SIZES = (16, 256, 1024)
THROUGHPUT_STEPS = 400


def vector_throughputs(sizes: Sequence[int] = THROUGHPUT_SIZES, steps: int = THROUGHPUT_STEPS,
                       rounds: int = 3) -> list[tuple[int, float, float]]:
    """Env-steps per second of the native vector envs of PAM-Joint-v0 and PAM-Track-v0.

    Each rate is :func:`pam_gym.joint_vector_env.throughput` (and the same protocol on
    :class:`pam_gym.vector_env.PAMTrackVectorEnv`) on one thread, the best of ``rounds``
    rounds that alternate between the two envs, so that a load on the machine falls on
    both alike.

    :return: rows (num_envs, joint env-steps/s, track env-steps/s).
    """
    from pam_gym.joint_vector_env import throughput

    rows = []
    for n in sizes:
        joint_best = track_best = 0.0
        for r in range(rounds):
            joint_best = max(joint_best, throughput(n, steps, num_threads=1, seed=r))
            track_best = max(track_best, _track_throughput(n, steps, seed=r))
        rows.append((n, joint_best, track_best))
    return rows


def _track_throughput(num_envs: int, steps: int, seed: int) -> float:
    """:func:`pam_gym.joint_vector_env.throughput`'s protocol on PAM-Track-v0's vector env."""
    import time

    from pam_gym.vector_env import PAMTrackVectorEnv

    env = PAMTrackVectorEnv(num_envs, num_threads=1)
    env.reset(seed=seed)
    actions = np.random.default_rng(seed).uniform(-0.2, 0.2, (num_envs, 1))
    for _ in range(20):
        env.step(actions)
    start = time.perf_counter()
    for _ in range(steps):
        env.step(actions)
    return num_envs * steps / (time.perf_counter() - start)


def joint_lab_bandwidth() -> float:
    """The lab's spool bandwidth, Hz (:class:`pam_gym.joint_lab.JointLabConfig`)."""
    from pam_gym.joint_lab import JointLabConfig

    return JointLabConfig.lab().valve_bandwidth_hz


if __name__ == "__main__":
    sys.exit(main())
