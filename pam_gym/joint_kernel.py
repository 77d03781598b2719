"""The compiled per-step kernel that ``PAM-Joint-v0`` and its native vector env share.

The joint's counterpart of :mod:`pam_gym.kernel`, on the same design. A step of one joint
is three phases: :func:`_begin_step` checks and clips both actions and holds the two
valve commands; :func:`_integrate` advances the joint over the control period by
exactly the operations of :func:`pam_gym.joint_dynamics.advance_joint` on its right-hand
side :func:`pam_gym.joint_dynamics.joint_derivative` (the muscles' physics is called,
not copied; the RK4 loop is written out so that the envs of a block of :data:`LANES`
integrate in lockstep, as :func:`pam_gym.kernel._integrate` does for the linear rig, and
a test holds it to ``advance_joint`` bit for bit); :func:`_end_step` advances the time,
evaluates the reference (:func:`pam_gym.references.evaluate_segment`), reads the encoder
and both pressure sensors (:func:`pam_gym.sensors.measure`), writes the observation
(:func:`pam_gym.joint_observation.fill_joint_observation`) and the reward
(:func:`pam_gym.joint_observation.joint_reward`, less
:func:`pam_gym.joint_observation.termination_penalty` on the step that leaves the
range) and checks the range
(:func:`pam_gym.joint_dynamics.in_range`). The scalar env's :func:`step_one` runs them
on one env, :func:`step_batch` on every env of the vector env, serially or spread over
numba threads (:class:`pam_gym.threads.ThreadPolicy` chooses how many). Every env goes
through the same operations in the same order either way, so the numbers are the same
bit for bit whatever the path, the neighbours and the thread count.

Everything an env needs between steps lives in one float64 vector ``sim`` of length
:data:`N_SIM`:

==========================  ================================================  ============
slots                       meaning                                           unit
==========================  ================================================  ============
TIME                        time of the current observation t_k = k / RATE    s
THETA ... U_SPOOL2          the joint's state: angle, rate, P1, P2, both      rad, rad/s,
                            spools (``THETA:U_SPOOL2 + 1`` is the state of    Pa, Pa, V, V
                            ``advance_joint``, in its order)
THETA_REF                   reference theta_D(t_k)                            rad
VOLTAGE1, VOLTAGE2          the valve commands of the last period (clipped)   V
REWARD                      reward of the last step                           1
DT, H, N_SUB                control period, sub-step, sub-steps per period    s, s, 1
SPOOL_HALF                  exp(-H / (2 tau)) of the spools' lag, 0: none     1
SUBSTEPS                    sub-steps the env integrates this step (0: none)  1
ANG_STD, ANG_Q              angle noise (1 sigma) and quantum                 rad
PR_STD, PR_Q                pressure noise (1 sigma) and quantum              Pa
W_U, W_DU                   reward weights                                    1
N_STEPS, STEP               episode length, steps taken since reset           steps
NOISE_I                     next unused row of the noise block                row
THETA_MEAS_PREV             previous measured angle (for omega_meas)          rad
ACTION1_PREV, ACTION2_PREV  previous clipped actions                          1
PRE_THETA ... PRE_U2        the state before the last step (error messages)   as THETA ...
RATE                        control rate                                      Hz
SEGMENT                     the reference segment that holds TIME             index
REST_THETA, REST_P1, _P2    the state a reset starts from: at rest at         rad, Pa, Pa
                            theta_D(0) (:func:`pam_gym.joint_settings.
                            rest_state`)
==========================  ================================================  ============

:data:`INFO_SLOTS` names the ``info`` keys and their slots, :func:`read_report` reads
``(reward, info)`` from one ``sim``, :func:`step_batch` writes the :data:`REPORT_SLOTS`
as the rows of its ``out`` array. Status bits: :data:`TERMINATED` (a contraction left
[0, workspace at supply]) and :data:`TRUNCATED` (the reference's end) end the episode;
:data:`NEEDS_HANDLING` (:data:`NOISE_EXHAUSTED`, :data:`BAD_ACTION`, :data:`NONFINITE`)
asks the env to act before the next step (the bits, the per-env report, the threads'
shares and the dispatch: :mod:`pam_gym.batch_kernel`, shared with the linear rig's
kernel). The noise block is a (:data:`NOISE_BLOCK`, 3)
array of standard normals (columns: angle, pressure 1, pressure 2) that the env refills
from its ``np_random`` when :data:`NOISE_EXHAUSTED` is reported.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from pam_gym._index import PATM, PS, U_MAX
from pam_gym.batch_kernel import (  # the status bits: one definition for both tasks
    BAD_ACTION,
    NEEDS_HANDLING,
    NOISE_EXHAUSTED,
    NONFINITE,
    TERMINATED,
    TRUNCATED,
    report_env,
    run_batch,
    thread_share,
)
from pam_gym.errors import SimulationError
from pam_gym.joint_dynamics import in_range, joint_derivative, joint_substeps, range_limit
from pam_gym.joint_lab import JointLabConfig
from pam_gym.joint_observation import (
    fill_joint_observation,
    joint_reward,
    termination_penalty,
)
from pam_gym.references import evaluate_segment, find_segment, next_segment
from pam_gym.sensors import measure
from pam_gym.valve import spool_decay

__all__ = [
    "N_SIM",
    "LANES",
    "NOISE_BLOCK",
    "NOISE_COLUMNS",
    "INFO_SLOTS",
    "INFO_KEYS",
    "REPORT_SLOTS",
    "TERMINATED",
    "TRUNCATED",
    "NOISE_EXHAUSTED",
    "BAD_ACTION",
    "NONFINITE",
    "NEEDS_HANDLING",
    "configure",
    "read_report",
    "read_batch_report",
    "simulation_error",
    "reset_one",
    "step_one",
    "step_batch",
]

# --- slots of ``sim`` (see the module table) ------------------------------------------
TIME, THETA, OMEGA, P1, P2, U_SPOOL1, U_SPOOL2 = range(7)
THETA_REF, VOLTAGE1, VOLTAGE2, REWARD = range(7, 11)
DT, H, N_SUB, SPOOL_HALF, SUBSTEPS = range(11, 16)
ANG_STD, ANG_Q, PR_STD, PR_Q, W_U, W_DU = range(16, 22)
N_STEPS, STEP, NOISE_I, THETA_MEAS_PREV, ACTION1_PREV, ACTION2_PREV = range(22, 28)
PRE_THETA, PRE_OMEGA, PRE_P1, PRE_P2, PRE_U1, PRE_U2 = range(28, 34)
RATE, SEGMENT, REST_THETA, REST_P1, REST_P2 = range(34, 39)
N_SIM = 39

#: ``info`` key -> the slot of ``sim`` it reports, at reset and after every step (SI).
INFO_SLOTS: dict[str, int] = {
    "t": TIME,
    "theta": THETA,
    "theta_dot": OMEGA,
    "pressure1": P1,
    "pressure2": P2,
    "theta_ref": THETA_REF,
    "voltage1": VOLTAGE1,
    "voltage2": VOLTAGE2,
    "spool_voltage1": U_SPOOL1,
    "spool_voltage2": U_SPOOL2,
}
#: The keys of ``info``, in order.
INFO_KEYS: tuple[str, ...] = tuple(INFO_SLOTS)
#: The slots a step reports, in the order of :func:`step_batch`'s ``out`` rows: the
#: ``info`` values (:data:`INFO_KEYS`), then the reward.
REPORT_SLOTS: tuple[int, ...] = (*INFO_SLOTS.values(), REWARD)
_REPORT_SLOTS = np.array(REPORT_SLOTS, dtype=np.int64)
_N_REPORTED = max(REPORT_SLOTS) + 1

#: Envs integrated in lockstep by one block of :func:`step_batch` (:func:`_integrate`):
#: the linear rig's :data:`pam_gym.kernel.LANES`. Timed at 1, 2, 4 and 8 on 256 envs (one
#: thread, best of 7 rounds of 400 steps, two passes) on a machine loaded by other jobs
#: (load 5-6 on 2 cores), every count fell within 433k .. 650k env-steps/s and no count
#: won both passes: to be chosen again on a quiet machine.
LANES = 4

#: Rows of standard normals drawn at once from the env's Generator.
NOISE_BLOCK = 512
#: Columns of the noise block: angle, pressure 1, pressure 2.
NOISE_COLUMNS = 3


def read_report(sim: np.ndarray) -> tuple[float, dict[str, float]]:
    """``(reward, info)`` of one env from its ``sim`` vector, as Python floats (the reward
    of the last step, 0 after a reset; ``info`` with the keys of :data:`INFO_SLOTS`)."""
    s = sim[:_N_REPORTED].tolist()
    return s[REWARD], {"t": s[TIME], "theta": s[THETA], "theta_dot": s[OMEGA],
                       "pressure1": s[P1], "pressure2": s[P2], "theta_ref": s[THETA_REF],
                       "voltage1": s[VOLTAGE1], "voltage2": s[VOLTAGE2],
                       "spool_voltage1": s[U_SPOOL1], "spool_voltage2": s[U_SPOOL2]}


def read_batch_report(out: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """``(rewards, info)`` of a batch from :func:`step_batch`'s ``out`` array (views)."""
    return out[len(INFO_KEYS)], {key: out[r] for r, key in enumerate(INFO_KEYS)}


def simulation_error(sim: np.ndarray, where: str = "") -> SimulationError:
    """A :class:`SimulationError` describing the failed step of one env's ``sim`` vector.

    :param where: appended to "non-finite", e.g. ``" in env 3"``.
    """
    s = sim.tolist()
    return SimulationError(
        f"the joint's integration became non-finite{where} at step {int(s[STEP]) + 1} "
        f"(t = {s[TIME]:.6g} s): from theta = {s[PRE_THETA]!r} rad, theta_dot = "
        f"{s[PRE_OMEGA]!r} rad/s, P1 = {s[PRE_P1]!r} Pa, P2 = {s[PRE_P2]!r} Pa with commands "
        f"u1 = {s[VOLTAGE1]!r} V, u2 = {s[VOLTAGE2]!r} V it reached theta = {s[THETA]!r} rad, "
        f"P1 = {s[P1]!r} Pa, P2 = {s[P2]!r} Pa. Reset the env; if the joint was overridden, "
        "check its parameters (a very light link needs a higher control_hz)"
    )


def configure(sim: np.ndarray, p: np.ndarray, q: np.ndarray, lab: JointLabConfig,
              control_hz: float, reward_weights: tuple[float, float], n_steps: int,
              rest: tuple[float, float, float]) -> None:
    """Write the per-episode constants of one env into its ``sim`` vector.

    :param sim: the env's vector (N_SIM,), written in place.
    :param p: packed muscle parameters. :param q: packed joint parameters (they set the
        sub-step, :func:`pam_gym.joint_dynamics.joint_substeps`).
    :param lab: the lab elements of this episode. :param control_hz: control rate, Hz.
    :param reward_weights: (w_u, w_du). :param n_steps: episode length, steps.
    :param rest: (theta rad, P1 Pa, P2 Pa) the reset starts from.
    """
    dt = 1.0 / control_hz
    n_sub, h = joint_substeps(dt, p, q)
    sim[DT] = dt
    sim[RATE] = control_hz
    sim[H] = h
    sim[N_SUB] = n_sub
    sim[SPOOL_HALF] = spool_decay(0.5 * h, lab.valve_bandwidth_hz)
    sim[ANG_STD] = lab.angle_noise_rad
    sim[ANG_Q] = lab.angle_quantum_rad
    sim[PR_STD] = lab.pressure_noise_pa
    sim[PR_Q] = lab.pressure_quantum_pa
    sim[W_U] = reward_weights[0]
    sim[W_DU] = reward_weights[1]
    sim[N_STEPS] = n_steps
    sim[REST_THETA], sim[REST_P1], sim[REST_P2] = rest


@njit(cache=True, error_model="numpy", _nrt=False)
def reset_one(sim, p, q, breaks, coefs, sines, noise, obs):
    """Start an episode at rest at REST_THETA with the holding pressures, spools at 0 V.

    Measures the initial state with noise row 0 and writes the first observation
    (omega_meas = 0, previous actions 0) into ``obs``.

    :param sim: the env's vector, configured by :func:`configure`.
    :param p, q: packed muscle and joint parameters. :param breaks, coefs, sines: the
        reference (rad). :param noise: (NOISE_BLOCK, 3) standard normals, freshly drawn.
    :param obs: (11,) float32 observation, written.
    """
    _reset(sim, p, q, breaks, coefs, sines, noise, obs)


@njit(cache=True, error_model="numpy")
def step_one(sim, p, q, breaks, coefs, sines, noise, obs, a1, a2):
    """One control period of one env (module docs); returns the status bits.

    :param sim: the env's vector, updated in place. :param p, q: packed muscle and joint
        parameters. :param breaks, coefs, sines: the reference (rad).
    :param noise: (NOISE_BLOCK, 3) standard normals; row NOISE_I is used.
    :param obs: (11,) float32 observation at t_{k+1}, written.
    :param a1, a2: the raw actions on valves 1 and 2 (clipped to [-1, 1]).
    :return: OR of TERMINATED, TRUNCATED, NOISE_EXHAUSTED, BAD_ACTION, NONFINITE.
    """
    return _step_one(sim, p, q, breaks, coefs, sines, noise, obs, a1, a2,
                     np.empty((_N_SCRATCH, 1)))


@njit(cache=True, error_model="numpy", _nrt=False)
def _step_one(sim, p, q, breaks, coefs, sines, noise, obs, a1, a2, w):
    status = _begin_step(sim, p, a1, a2)
    if status:
        return status
    _integrate(sim.reshape((1, N_SIM)), p.reshape((1, p.shape[0])),
               q.reshape((1, q.shape[0])), 0, 1, w)
    return _end_step(sim, p, q, breaks, coefs, sines, noise, obs, a1, a2)


def step_batch(sims, params, joints, breaks, coefs, sines, sizes, noise, obs, actions, done,
               out, terminated, truncated, status, threads=1, numba_threads=None):
    """:func:`step_one` (or :func:`reset_one` for envs that ended) for every env.

    NEXT_STEP autoreset: an env whose ``done`` flag is set on entry is reset instead of
    stepped (its new episode already configured) and reports reward 0. ``threads`` > 1
    spreads the envs over that many numba threads; the numbers are the same bit for bit
    whatever ``threads``.

    :param sims: (n, N_SIM). :param params: (n, n_params) packed muscles.
    :param joints: (n, N_JOINT) packed joints. :param breaks: (n, B) padded breaks.
    :param coefs: (n, K, 8) padded coefficients. :param sines: (n, S, 3) padded sines.
    :param sizes: (n, 3) int64 rows used of breaks, coefs and sines.
    :param noise: (n, NOISE_BLOCK, 3). :param obs: (n, 11) float32, written.
    :param actions: (n, 2) float64. :param done: (n,) bool; on entry the envs to reset,
        on exit whether each env terminated or truncated.
    :param out: (len(REPORT_SLOTS), n) float64, written (row r: slot REPORT_SLOTS[r]).
    :param terminated, truncated: (n,) bool, written. :param status: (n,) int64, written.
    :param threads: numba threads, >= 1. :param numba_threads: the calling thread's
        ``numba.get_num_threads()`` if known (None: looked up).
    :return: (envs whose status has a bit of NEEDS_HANDLING, envs done).
    """
    args = (sims, params, joints, breaks, coefs, sines, sizes, noise, obs, actions, done, out,
            terminated, truncated, status)
    return run_batch(_step_serial, _step_parallel, args, threads, numba_threads)


# --- the three phases of a step, and the drivers --------------------------------------
@njit(cache=True, inline="always")
def _reset(sim, p, q, breaks, coefs, sines, noise, obs):
    k = find_segment(breaks, 0.0)
    tr, wr, ar, jr = evaluate_segment(breaks, coefs, sines, k, 0.0)
    theta = sim[REST_THETA]
    p1 = sim[REST_P1]
    p2 = sim[REST_P2]
    sim[TIME] = 0.0
    sim[THETA] = theta
    sim[OMEGA] = 0.0
    sim[P1] = p1
    sim[P2] = p2
    sim[U_SPOOL1] = 0.0
    sim[U_SPOOL2] = 0.0
    sim[THETA_REF] = tr
    sim[VOLTAGE1] = 0.0
    sim[VOLTAGE2] = 0.0
    sim[REWARD] = 0.0
    sim[STEP] = 0.0
    sim[SEGMENT] = k
    sim[SUBSTEPS] = 0.0
    tm = measure(theta, sim[ANG_STD], sim[ANG_Q], noise[0, 0])
    pm1 = measure(p1 - p[PATM], sim[PR_STD], sim[PR_Q], noise[0, 1])
    pm2 = measure(p2 - p[PATM], sim[PR_STD], sim[PR_Q], noise[0, 2])
    sim[NOISE_I] = 1.0
    sim[THETA_MEAS_PREV] = tm
    sim[ACTION1_PREV] = 0.0
    sim[ACTION2_PREV] = 0.0
    sim[PRE_THETA] = theta
    sim[PRE_OMEGA] = 0.0
    sim[PRE_P1] = p1
    sim[PRE_P2] = p2
    sim[PRE_U1] = 0.0
    sim[PRE_U2] = 0.0
    fill_joint_observation(obs, tm, pm1, pm2, tr, wr, ar, jr, 0.0, 0.0, 0.0)


@njit(cache=True, inline="always")
def _begin_step(sim, p, a1, a2):
    """Phase 1: check and clip both actions, hold the commands; 0 or BAD_ACTION."""
    if not (math.isfinite(a1) and math.isfinite(a2)):
        sim[SUBSTEPS] = 0.0
        return BAD_ACTION
    c1 = min(max(a1, -1.0), 1.0)
    c2 = min(max(a2, -1.0), 1.0)
    sim[PRE_THETA] = sim[THETA]
    sim[PRE_OMEGA] = sim[OMEGA]
    sim[PRE_P1] = sim[P1]
    sim[PRE_P2] = sim[P2]
    sim[PRE_U1] = sim[U_SPOOL1]
    sim[PRE_U2] = sim[U_SPOOL2]
    sim[VOLTAGE1] = c1 * p[U_MAX]  # action space [-1, 1] -> valve command +-u_max, V
    sim[VOLTAGE2] = c2 * p[U_MAX]
    sim[SUBSTEPS] = sim[N_SUB]
    return 0


# Rows of the integrator's scratch array (one column per env of a block).
_STH, _SOM, _SPA, _SPB, _SS1, _SS2, _SU1, _SU2, _SH, _SHALF, _SN = range(11)
_SK1, _SK2, _SK3 = 11, 15, 19  # four rows each: theta, omega, P1, P2 slopes
_N_SCRATCH = 23


@njit(cache=True, inline="always")
def _integrate(sims, params, joints, e0, e1, w):
    """Phase 2: advance the joints of envs e0 .. e1 - 1 over one period, in lockstep.

    Each env takes its SUBSTEPS RK4 sub-steps of H seconds with its commands VOLTAGE1,
    VOLTAGE2 held and its spools' lag SPOOL_HALF: exactly the operations of
    :func:`pam_gym.joint_dynamics.advance_joint` in the same order, on the same
    right-hand side :func:`pam_gym.joint_dynamics.joint_derivative` (a test holds them
    equal bit for bit). Stage s of every env is computed before stage s + 1 of any, so
    that the CPU overlaps the envs' independent chains of arithmetic, as
    :func:`pam_gym.kernel._integrate` does for the linear rig. The state and the stage
    slopes live in ``w`` (_N_SCRATCH, >= e1 - e0), one column per env.
    """
    m = e1 - e0
    n_max = 0
    for j in range(m):
        sim = sims[e0 + j]
        half = sim[SPOOL_HALF]
        w[_STH, j] = sim[THETA]
        w[_SOM, j] = sim[OMEGA]
        w[_SPA, j] = sim[P1]
        w[_SPB, j] = sim[P2]
        w[_SU1, j] = sim[VOLTAGE1]
        w[_SU2, j] = sim[VOLTAGE2]
        # no lag: the spool is the command (as advance_joint sets it)
        w[_SS1, j] = sim[U_SPOOL1] if half != 0.0 else sim[VOLTAGE1]
        w[_SS2, j] = sim[U_SPOOL2] if half != 0.0 else sim[VOLTAGE2]
        w[_SH, j] = sim[H]
        w[_SHALF, j] = half
        w[_SN, j] = sim[SUBSTEPS]
        n_max = max(n_max, int(sim[SUBSTEPS]))
    for step in range(n_max):
        for j in range(m):  # k1 at the start of the sub-step, on the spools s
            if step < w[_SN, j]:
                e = e0 + j
                a, b, c, d = joint_derivative(w[_STH, j], w[_SOM, j], w[_SPA, j], w[_SPB, j],
                                              w[_SS1, j], w[_SS2, j], params[e], joints[e])
                w[_SK1, j] = a
                w[_SK1 + 1, j] = b
                w[_SK1 + 2, j] = c
                w[_SK1 + 3, j] = d
        for j in range(m):  # k2 at the mid-point from k1, on the spools' mid-point values
            if step < w[_SN, j]:
                e = e0 + j
                h = w[_SH, j]
                u1 = w[_SU1, j]
                u2 = w[_SU2, j]
                m1 = u1 + (w[_SS1, j] - u1) * w[_SHALF, j]
                m2 = u2 + (w[_SS2, j] - u2) * w[_SHALF, j]
                a, b, c, d = joint_derivative(w[_STH, j] + 0.5 * h * w[_SK1, j],
                                              w[_SOM, j] + 0.5 * h * w[_SK1 + 1, j],
                                              w[_SPA, j] + 0.5 * h * w[_SK1 + 2, j],
                                              w[_SPB, j] + 0.5 * h * w[_SK1 + 3, j],
                                              m1, m2, params[e], joints[e])
                w[_SK2, j] = a
                w[_SK2 + 1, j] = b
                w[_SK2 + 2, j] = c
                w[_SK2 + 3, j] = d
        for j in range(m):  # k3 at the mid-point from k2
            if step < w[_SN, j]:
                e = e0 + j
                h = w[_SH, j]
                u1 = w[_SU1, j]
                u2 = w[_SU2, j]
                m1 = u1 + (w[_SS1, j] - u1) * w[_SHALF, j]
                m2 = u2 + (w[_SS2, j] - u2) * w[_SHALF, j]
                a, b, c, d = joint_derivative(w[_STH, j] + 0.5 * h * w[_SK2, j],
                                              w[_SOM, j] + 0.5 * h * w[_SK2 + 1, j],
                                              w[_SPA, j] + 0.5 * h * w[_SK2 + 2, j],
                                              w[_SPB, j] + 0.5 * h * w[_SK2 + 3, j],
                                              m1, m2, params[e], joints[e])
                w[_SK3, j] = a
                w[_SK3 + 1, j] = b
                w[_SK3 + 2, j] = c
                w[_SK3 + 3, j] = d
        for j in range(m):  # k4 at the end from k3, on the spools' end values; the update
            if step < w[_SN, j]:
                e = e0 + j
                p = params[e]
                h = w[_SH, j]
                u1 = w[_SU1, j]
                u2 = w[_SU2, j]
                half = w[_SHALF, j]
                full = half * half
                b1 = u1 + (w[_SS1, j] - u1) * full
                b2 = u2 + (w[_SS2, j] - u2) * full
                th, om, pa, pb = w[_STH, j], w[_SOM, j], w[_SPA, j], w[_SPB, j]
                k4t, k4o, k4a, k4b = joint_derivative(th + h * w[_SK3, j],
                                                      om + h * w[_SK3 + 1, j],
                                                      pa + h * w[_SK3 + 2, j],
                                                      pb + h * w[_SK3 + 3, j], b1, b2, p,
                                                      joints[e])
                sixth = h / 6.0
                w[_STH, j] = th + sixth * (w[_SK1, j] + 2.0 * w[_SK2, j] + 2.0 * w[_SK3, j]
                                           + k4t)
                w[_SOM, j] = om + sixth * (w[_SK1 + 1, j] + 2.0 * w[_SK2 + 1, j]
                                           + 2.0 * w[_SK3 + 1, j] + k4o)
                pa = pa + sixth * (w[_SK1 + 2, j] + 2.0 * w[_SK2 + 2, j]
                                   + 2.0 * w[_SK3 + 2, j] + k4a)
                pb = pb + sixth * (w[_SK1 + 3, j] + 2.0 * w[_SK2 + 3, j]
                                   + 2.0 * w[_SK3 + 3, j] + k4b)
                # clamp to [Patm, Ps]: neither valve can push below atmosphere or above supply
                w[_SPA, j] = min(max(pa, p[PATM]), p[PS])
                w[_SPB, j] = min(max(pb, p[PATM]), p[PS])
                w[_SS1, j] = b1
                w[_SS2, j] = b2
    for j in range(m):
        if w[_SN, j] > 0.0:
            sim = sims[e0 + j]
            sim[THETA] = w[_STH, j]
            sim[OMEGA] = w[_SOM, j]
            sim[P1] = w[_SPA, j]
            sim[P2] = w[_SPB, j]
            sim[U_SPOOL1] = w[_SS1, j]
            sim[U_SPOOL2] = w[_SS2, j]


@njit(cache=True, inline="always")
def _end_step(sim, p, q, breaks, coefs, sines, noise, obs, a1, a2):
    """Phase 3: time, reference, sensors, observation, reward and status of one env."""
    theta = sim[THETA]
    p1 = sim[P1]
    p2 = sim[P2]
    if not (math.isfinite(theta) and math.isfinite(sim[OMEGA]) and math.isfinite(p1)
            and math.isfinite(p2)):
        return NONFINITE
    c1 = min(max(a1, -1.0), 1.0)
    c2 = min(max(a2, -1.0), 1.0)
    k = sim[STEP] + 1.0
    t = k / sim[RATE]
    seg = next_segment(breaks, int(sim[SEGMENT]), t)
    tr, wr, ar, jr = evaluate_segment(breaks, coefs, sines, seg, t)
    i = int(sim[NOISE_I])
    tm = measure(theta, sim[ANG_STD], sim[ANG_Q], noise[i, 0])
    pm1 = measure(p1 - p[PATM], sim[PR_STD], sim[PR_Q], noise[i, 1])
    pm2 = measure(p2 - p[PATM], sim[PR_STD], sim[PR_Q], noise[i, 2])
    wm = (tm - sim[THETA_MEAS_PREV]) / sim[DT]  # backward difference of the measurement
    rew = joint_reward(theta, tr, c1, c2, sim[ACTION1_PREV], sim[ACTION2_PREV], sim[W_U],
                       sim[W_DU])
    status = 0
    if not in_range(theta, q):
        status |= TERMINATED
        rew -= termination_penalty(sim[N_STEPS] - k + 1.0, range_limit(q), sim[W_U],
                                   sim[W_DU])
    if k >= sim[N_STEPS]:
        status |= TRUNCATED
    i += 1
    if i >= noise.shape[0]:
        status |= NOISE_EXHAUSTED
    sim[STEP] = k
    sim[TIME] = t
    sim[SEGMENT] = seg
    sim[NOISE_I] = i
    sim[THETA_MEAS_PREV] = tm
    sim[REWARD] = rew
    sim[ACTION1_PREV] = c1
    sim[ACTION2_PREV] = c2
    sim[THETA_REF] = tr
    fill_joint_observation(obs, tm, pm1, pm2, tr, wr, ar, jr, wm, c1, c2)
    return status


@njit(cache=True, error_model="numpy", _nrt=False)
def _step_range(e0, e1, sims, params, joints, breaks, coefs, sines, sizes, noise, obs, actions,
                done, out, terminated, truncated, status, w):
    """Envs e0 .. e1 - 1 of :func:`step_batch`, :data:`LANES` at a time; returns
    (flagged, done) among them. ``w`` is the integrator's scratch (_N_SCRATCH, LANES)."""
    n_flag = 0
    n_done = 0
    for b0 in range(e0, e1, LANES):
        b1 = min(b0 + LANES, e1)
        for e in range(b0, b1):
            sim = sims[e]
            if done[e]:
                _reset(sim, params[e], joints[e], breaks[e][: sizes[e, 0]],
                       coefs[e][: sizes[e, 1]], sines[e][: sizes[e, 2]], noise[e], obs[e])
                status[e] = 0
            else:
                status[e] = _begin_step(sim, params[e], actions[e, 0], actions[e, 1])
        _integrate(sims, params, joints, b0, b1, w)
        for e in range(b0, b1):
            sim = sims[e]
            if sim[SUBSTEPS] > 0.0:  # stepped: finish the step
                status[e] = _end_step(sim, params[e], joints[e], breaks[e][: sizes[e, 0]],
                                      coefs[e][: sizes[e, 1]], sines[e][: sizes[e, 2]],
                                      noise[e], obs[e], actions[e, 0], actions[e, 1])
            f, d = report_env(sim, status[e], e, _REPORT_SLOTS, out, terminated, truncated,
                              done)
            n_flag += f
            n_done += d
    return n_flag, n_done


@njit(cache=True, error_model="numpy")
def _step_serial(sims, params, joints, breaks, coefs, sines, sizes, noise, obs, actions, done,
                 out, terminated, truncated, status):
    return _step_range(0, sims.shape[0], sims, params, joints, breaks, coefs, sines, sizes,
                       noise, obs, actions, done, out, terminated, truncated, status,
                       np.empty((_N_SCRATCH, LANES)))


@njit(cache=True, parallel=True, error_model="numpy")
def _step_parallel(threads, sims, params, joints, breaks, coefs, sines, sizes, noise, obs,
                   actions, done, out, terminated, truncated, status):
    # One contiguous share of whole blocks per thread (static: which thread steps which env
    # changes nothing in the numbers).
    n = sims.shape[0]
    n_flag = 0
    n_done = 0
    for c in prange(threads):
        e0, e1 = thread_share(c, threads, n, LANES)
        f, d = _step_range(e0, e1, sims, params, joints, breaks, coefs, sines, sizes, noise,
                           obs, actions, done, out, terminated, truncated, status,
                           np.empty((_N_SCRATCH, LANES)))
        n_flag += f
        n_done += d
    return n_flag, n_done
