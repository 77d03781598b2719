"""The compiled per-step kernel that ``PAM-Track-v0`` and its native vector env share.

A step of one rig is three phases: :func:`_begin_step` checks and clips the action and
holds the valve command; :func:`_integrate` integrates the plant over the control
period (RK4, exactly :func:`pam_gym.dynamics.advance`); :func:`_end_step` advances the
time, evaluates the reference (:func:`pam_gym.references.evaluate_segment` on the
env's current segment, kept in its state), reads the sensors
(:func:`pam_gym.sensors.measure`), writes the observation
(:func:`pam_gym.observation.fill_observation`) and the reward
(:func:`pam_gym.observation.reward`) and checks the physical range. An env at
fidelity ``rig`` (a :class:`pam_gym.rig.RigConfig` with some element on) is integrated by
:func:`_integrate_rig` instead, one env at a time: the rig tier's state, RK4 with
sub-steps of at most 0.1 ms, the line's delay ring and the I/O latency
(:mod:`pam_gym.rig`). The scalar env's :func:`step_one` runs the three on one env;
:func:`step_batch` runs them on the envs of the vector env in blocks of :data:`LANES`,
integrating the envs of a block in lockstep so that the CPU overlaps their independent
chains of arithmetic. Every env goes through the same operations in the same order
either way, so the physics, the draw order of the noise and the floating-point results
are the same in both, bit for bit, and so are they whatever the block, the neighbours or
the number of threads.

The kernels are compiled with numba's ``error_model="numpy"`` (a division by zero
gives inf or NaN, which the finiteness check reports as :data:`NONFINITE`, as inside a
parallel loop) and the loops over envs without reference counting (``_nrt=False``:
they allocate nothing and keep no array, and counting the per-env views cost more
than the rest of a step outside the RK4).

Everything an env needs between steps lives in one float64 vector ``sim`` of length
:data:`N_SIM` (the slot names below), so that a step passes few arrays to numba:

====================  ========================================================  ========
slots                 meaning                                                   unit
====================  ========================================================  ========
TIME                  time of the current observation t_k = k / control_hz      s
X, V, P, U_SPOOL      true state: contraction, rate, absolute pressure, spool   m, m/s,
                      (``X:U_SPOOL + 1``, the state of ``advance``)             Pa, V
X_REF                 reference x_D(t_k)                                        m
VOLTAGE               valve command applied in the last period (after clipping) V
REWARD                reward of the last step                                   1
DT, H, N_SUB          control period, integration sub-step, sub-steps per period s, s, 1
SPOOL_HALF            exp(-H / (2 tau)) of the spool lag, 0 for none            1
SUBSTEPS              sub-steps the env integrates in this step (0: none)       1
POS_STD, POS_Q        position noise (1 sigma) and quantum                      m
PR_STD, PR_Q          pressure noise (1 sigma) and quantum                      Pa
W_U, W_DU             reward weights on a^2 and (a - a_prev)^2                  1
N_STEPS               episode length (truncation after this many steps)         steps
STEP                  steps taken since reset, k                                steps
NOISE_I               next unused row of the noise block                        row
X_MEAS_PREV           previous measured contraction (for v_meas)                m
ACTION_PREV           previous clipped action                                   1
PRE_X ... PRE_U       state before the last step (for error messages)           as X..U
RATE                  control rate (t_k = k / RATE exactly as documented)        Hz
SEGMENT               the reference segment that holds TIME                     index
RIG_ON                1: the rig tier's integrator (:func:`_integrate_rig`)     1
VALVE_CMD             the command the valve acts on this period (I/O latency)   V
LAT_Q0, LAT_Q1        commands 1 and 2 samples old, on their way to the valve   V
T_GAS                 chamber gas temperature (the rig's heat transfer)         K
F_H1 ... F_H4         the braid's four Maxwell-slip forces                      N
F_FRIC                the guide's friction force                                N
LINE_STAGES           the line's delay in RK4 stage steps (half a sub-step)     1
RING_POS              slot of RING holding the spool opening at TIME            index
SPOOL_STATE           the rig's spool (its lag's state; U_SPOOL: what the flow  V
                      sees, phi times the spool LINE_STAGES stage steps earlier)
ERR_INT               the running sum of the measured error (the optional       m s
                      observation field ``error_integral``), 0 at the reset
RIG_Q ...             the packed rig (:meth:`pam_gym.rig.RigConfig.as_array`)   SI
RING ...              the line's delay ring: the spool at every stage time      V
====================  ========================================================  ========

What an env reports after a reset or a step is read from these slots in one place:
:data:`INFO_SLOTS` names the ``info`` keys (:data:`INFO_KEYS`, in this order) and the slot
behind each, and :func:`read_report` returns ``(reward, info)`` from one ``sim``;
:func:`step_batch` writes the same slots, :data:`REPORT_SLOTS`, as the rows of its
``out`` array. The kernels return status bits: :data:`TERMINATED` and :data:`TRUNCATED`
end the episode, and any bit of :data:`NEEDS_HANDLING` (:data:`NOISE_EXHAUSTED`,
:data:`BAD_ACTION`, :data:`NONFINITE`) asks the env to act before the next step (the
bits are defined once for both tasks in :mod:`pam_gym.batch_kernel`, which also holds the
per-env report, the threads' shares and the serial/parallel dispatch that this kernel's
and the joint's batch loops share).

The noise block is a (:data:`NOISE_BLOCK`, 2) array of standard normals (column 0:
position, column 1: pressure) that the env refills from its ``np_random`` when
:data:`NOISE_EXHAUSTED` is reported, so that a step never calls a Generator.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from pam_gym._index import PATM, PS, U_MAX, T
from pam_gym._rig_index import N_Q, Q_FRIC, Q_FRIC_FC, Q_HYST, Q_LATENCY, Q_LINE, Q_LINE_PHI
from pam_gym.batch_kernel import (  # the status bits (TERMINATED: x left [X_MIN_M, X_MAX_M])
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
from pam_gym.dynamics import derivative, equilibrium_pressure, substeps_for
from pam_gym.errors import SimulationError
from pam_gym.lab import LabConfig
from pam_gym.observation import (
    error_integral_step,
    fill_error_integral,
    fill_observation,
    reward,
)
from pam_gym.references import evaluate_segment, find_segment, next_segment
from pam_gym.rig import DELAY_RING_SLOTS, RigConfig, line_delay_stages, rig_substeps
from pam_gym.rig_dynamics import hysteresis_bound, rig_derivative
from pam_gym.sensors import measure
from pam_gym.valve import spool_decay

__all__ = [
    "N_SIM",
    "LANES",
    "NOISE_BLOCK",
    "X_MIN_M",
    "X_MAX_M",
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
TIME, X, V, P, U_SPOOL, X_REF, VOLTAGE, REWARD = range(8)
DT, H, N_SUB, SPOOL_HALF, POS_STD, POS_Q, PR_STD, PR_Q, W_U, W_DU, N_STEPS = range(8, 19)
STEP, NOISE_I, X_MEAS_PREV, ACTION_PREV = range(19, 23)
PRE_X, PRE_V, PRE_P, PRE_U = range(23, 27)
RATE = 27
SEGMENT = 28
SUBSTEPS = 29
RIG_ON, VALVE_CMD, LAT_Q0, LAT_Q1, T_GAS = range(30, 35)
F_H1, F_H2, F_H3, F_H4, F_FRIC = range(35, 40)
LINE_STAGES, RING_POS, SPOOL_STATE = 40, 41, 42
ERR_INT = 43
# The slots above are all a lab env's step reads or writes: they come first, so that
# its step touches the first six cache lines of its row and none of the rig's.
RIG_Q = 44  # N_Q slots
RING = RIG_Q + N_Q  # DELAY_RING_SLOTS slots
N_SIM = RING + DELAY_RING_SLOTS

#: Envs integrated in lockstep by one block of :func:`step_batch` (:func:`_integrate`):
#: of 1, 2, 4 and 8, 4 was the fastest on the project's machine.
LANES = 4

#: ``info`` key -> the slot of ``sim`` it reports, at reset and after every step (SI).
INFO_SLOTS: dict[str, int] = {
    "t": TIME,
    "x": X,
    "x_dot": V,
    "pressure": P,
    "x_ref": X_REF,
    "voltage": VOLTAGE,
    "spool_voltage": U_SPOOL,  # the spool opening the flow goes through (as a command, V) at t
}
#: The keys of ``info``, in order.
INFO_KEYS: tuple[str, ...] = tuple(INFO_SLOTS)
#: The slots a step reports, in the order of :func:`step_batch`'s ``out`` rows: the
#: ``info`` values (:data:`INFO_KEYS`), then the reward.
REPORT_SLOTS: tuple[int, ...] = (*INFO_SLOTS.values(), REWARD)
_REPORT_SLOTS = np.array(REPORT_SLOTS, dtype=np.int64)  # numba compiles it in
# sim[:_N_REPORTED] holds every reported slot: read_report converts only those.
_N_REPORTED = max(REPORT_SLOTS) + 1

#: Rows of standard normals drawn at once from the env's Generator (2 columns).
NOISE_BLOCK = 512

#: Physical range of the contraction, m: an episode terminates when x leaves it.
X_MIN_M = -5e-3
X_MAX_M = 60e-3



def read_report(sim: np.ndarray) -> tuple[float, dict[str, float]]:
    """``(reward, info)`` of one env from its ``sim`` vector, as Python floats.

    The reward of the last step (0 after a reset) and ``info`` with the keys and slots
    of :data:`INFO_SLOTS`. Written out rather than looped over the table: the scalar env
    calls it on every step (a test holds it to the table).
    """
    s = sim[:_N_REPORTED].tolist()  # Python floats: their repr is plain "nan", "1.25"
    return s[REWARD], {"t": s[TIME], "x": s[X], "x_dot": s[V], "pressure": s[P],
                       "x_ref": s[X_REF], "voltage": s[VOLTAGE],
                       "spool_voltage": s[U_SPOOL]}


def read_batch_report(out: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """``(rewards, info)`` of a batch from :func:`step_batch`'s ``out`` array.

    ``info`` maps each key of :data:`INFO_KEYS` to its row of ``out`` (a view), the
    rewards are the last row. Written out rather than looped over the table: the vector
    env calls it on every step (a test holds it to the table).
    """
    return out[7], {"t": out[0], "x": out[1], "x_dot": out[2], "pressure": out[3],
                    "x_ref": out[4], "voltage": out[5], "spool_voltage": out[6]}


def simulation_error(sim: np.ndarray, where: str = "") -> SimulationError:
    """A :class:`SimulationError` describing the failed step of one env's ``sim`` vector.

    :param where: appended to "non-finite", e.g. ``" in env 3"``.
    """
    s = sim.tolist()  # Python floats: their repr is plain "nan", "1.25"
    return SimulationError(
        f"the plant's integration became non-finite{where} at step {int(s[STEP]) + 1} "
        f"(t = {s[TIME]:.6g} s): from state x = {s[PRE_X]!r} m, v = {s[PRE_V]!r} m/s, "
        f"P = {s[PRE_P]!r} Pa, u_spool = {s[PRE_U]!r} V with command "
        f"u = {s[VOLTAGE]!r} V it reached x = {s[X]!r} m, v = {s[V]!r} m/s, "
        f"P = {s[P]!r} Pa. Reset the env; if the plant was overridden, check its "
        "parameters (a very light or very soft plant needs a higher control_hz)"
    )


def configure(
    sim: np.ndarray,
    p: np.ndarray,
    lab: LabConfig,
    control_hz: float,
    reward_weights: tuple[float, float],
    n_steps: int,
) -> None:
    """Write the per-episode constants of one env into its ``sim`` vector.

    A :class:`pam_gym.rig.RigConfig` with some element on switches the env to the rig
    tier's integrator and sub-steps (:func:`pam_gym.rig.rig_substeps`); any other
    :class:`LabConfig` (a RigConfig with every element off included) is integrated as
    fidelity ``lab``.

    :param sim: the env's state vector (N_SIM,), float64, written in place.
    :param p: packed parameters of this episode's plant (they set the sub-step).
    :param lab: the lab elements of this episode (and the rig's, if a RigConfig).
    :param control_hz: control rate, Hz.
    :param reward_weights: (w_u, w_du), dimensionless.
    :param n_steps: episode length, steps.
    """
    dt = 1.0 / control_hz
    rig = isinstance(lab, RigConfig) and lab.any_on
    n_sub, h = rig_substeps(dt, p) if rig else substeps_for(dt, p)
    sim[DT] = dt
    sim[RATE] = control_hz
    sim[H] = h
    sim[N_SUB] = n_sub
    # The spool lag over half a sub-step, as advance() wants it (RK4 mid-stage).
    sim[SPOOL_HALF] = spool_decay(0.5 * h, lab.valve_bandwidth_hz)
    sim[POS_STD] = lab.position_noise_m
    sim[POS_Q] = lab.position_quantum_m
    sim[PR_STD] = lab.pressure_noise_pa
    sim[PR_Q] = lab.pressure_quantum_pa
    sim[W_U] = reward_weights[0]
    sim[W_DU] = reward_weights[1]
    sim[N_STEPS] = n_steps
    sim[RIG_ON] = 1.0 if rig else 0.0
    if rig:
        sim[RIG_Q:RIG_Q + N_Q] = lab.as_array(p)
        stages = line_delay_stages(lab.line_delay_s, h)
        if stages + 3 > DELAY_RING_SLOTS:  # RigConfig's limits keep it inside: never capped
            raise ValueError(
                f"the line's delay of {lab.line_delay_s * 1e3:.4g} ms is {stages} stage steps "
                f"of {h * 5e5:.3g} us, more than the delay ring's {DELAY_RING_SLOTS - 3}; "
                "shorten the line or raise the sub-step"
            )
        sim[LINE_STAGES] = stages


@njit(cache=True, error_model="numpy", _nrt=False)
def reset_one(sim, p, breaks, coefs, sines, noise, obs):
    """Start an episode: at rest in static equilibrium at x_D(0), spool at 0 V.

    P = Patm + k x_D(0) / A(x_D(0)) (eq 4 at rest), clamped to [Patm, Ps]. Measures
    the initial state with noise row 0 and writes the first observation (v_meas = 0,
    u_prev = 0) into ``obs``.

    :param sim: the env's vector (N_SIM,), configured by :func:`configure`.
    :param p: packed plant parameters. :param breaks, coefs, sines: the reference.
    :param noise: (NOISE_BLOCK, 2) standard normals, freshly drawn.
    :param obs: (9,) float32 observation ((10,) with the error integral), written.
    """
    _reset(sim, p, breaks, coefs, sines, noise, obs)


@njit(cache=True, error_model="numpy")
def step_one(sim, p, breaks, coefs, sines, noise, obs, action):
    """One control period of one env (module docs); returns the status bits.

    The one-env case of :func:`step_batch`: the same three phases
    (:func:`_begin_step`, :func:`_integrate`, :func:`_end_step`) on a batch of one.

    :param sim: the env's vector (N_SIM,), updated in place (state, time, reward, ...).
    :param p: packed plant parameters (PAMParams.as_array()).
    :param breaks, coefs, sines: the reference (pam_gym.references layout).
    :param noise: (NOISE_BLOCK, 2) standard normals; row NOISE_I is used.
    :param obs: (9,) float32 observation at t_{k+1} ((10,) with the error integral), written.
    :param action: the raw action, in [-1, 1] after clipping (dimensionless).
    :return: OR of TERMINATED, TRUNCATED, NOISE_EXHAUSTED, BAD_ACTION, NONFINITE.
    """
    return _step_one(sim, p, breaks, coefs, sines, noise, obs, action, np.empty((_N_SCRATCH, 1)))


@njit(cache=True, error_model="numpy", _nrt=False)
def _step_one(sim, p, breaks, coefs, sines, noise, obs, action, w):
    status = _begin_step(sim, p, action)
    if status:
        return status
    if sim[RIG_ON] != 0.0:
        _integrate_rig(sim, p)
    else:
        _integrate(sim.reshape((1, N_SIM)), p.reshape((1, p.shape[0])), 0, 1, w)
    return _end_step(sim, p, breaks, coefs, sines, noise, obs, action)


def step_batch(sims, params, breaks, coefs, sines, sizes, noise, obs, actions, done, out,
               terminated, truncated, status, threads=1, numba_threads=None):
    """:func:`step_one` (or :func:`reset_one` for envs that ended) for every env.

    NEXT_STEP autoreset: an env whose ``done`` flag is set on entry is reset instead of
    stepped (its new episode must already be configured) and reports reward 0. The envs
    are taken in blocks of :data:`LANES`, integrated in lockstep (:func:`_integrate`);
    ``threads`` > 1 spreads the blocks over that many numba threads (at most
    ``numba.config.NUMBA_NUM_THREADS``), 1 runs them in the calling thread. Each env's
    numbers are the same bit for bit whatever ``threads`` and whatever its neighbours:
    every env is computed by its own operations in a fixed order.

    :param sims: (n, N_SIM) env vectors. :param params: (n, n_params) packed plants.
    :param breaks: (n, B) padded breaks. :param coefs: (n, K, 8) padded coefficients.
    :param sines: (n, S, 3) padded sine terms. :param sizes: (n, 3) int64 rows used of
        breaks, coefs and sines.
    :param noise: (n, NOISE_BLOCK, 2) noise blocks. :param obs: (n, 9) or (n, 10) float32, written.
    :param actions: (n,) float64 actions. :param done: (n,) bool; on entry the envs to
        reset, on exit whether each env terminated or truncated.
    :param out: (len(REPORT_SLOTS), n) float64, written: row r is slot REPORT_SLOTS[r]
        (t, x, x_dot, pressure, x_ref, voltage, spool_voltage, reward).
    :param terminated, truncated: (n,) bool, written.
    :param status: (n,) int64, written: each env's status bits (0 for a reset).
    :param threads: numba threads to use, >= 1.
    :param numba_threads: ``numba.get_num_threads()`` of the calling thread if the caller
        knows it (None: looked up); numba is set to ``threads`` for this call if it differs.
    :return: (envs whose status has a bit of NEEDS_HANDLING, envs done).
    """
    args = (sims, params, breaks, coefs, sines, sizes, noise, obs, actions, done, out,
            terminated, truncated, status)
    return run_batch(_step_serial, _step_parallel, args, threads, numba_threads)


# --- the three phases of a step, and the drivers --------------------------------------
@njit(cache=True, inline="always")
def _reset(sim, p, breaks, coefs, sines, noise, obs):
    k = find_segment(breaks, 0.0)
    xr, vr, ar, jr = evaluate_segment(breaks, coefs, sines, k, 0.0)
    pressure = min(max(equilibrium_pressure(xr, p), p[PATM]), p[PS])  # clamp to [Patm, Ps]
    sim[TIME] = 0.0
    sim[X] = xr
    sim[V] = 0.0
    sim[P] = pressure
    sim[U_SPOOL] = 0.0
    sim[X_REF] = xr
    sim[VOLTAGE] = 0.0
    sim[REWARD] = 0.0
    sim[STEP] = 0.0
    sim[SEGMENT] = k
    sim[SUBSTEPS] = 0.0  # nothing to integrate in this call
    xm = measure(xr, sim[POS_STD], sim[POS_Q], noise[0, 0])
    pm = measure(pressure - p[PATM], sim[PR_STD], sim[PR_Q], noise[0, 1])
    sim[NOISE_I] = 1.0
    sim[X_MEAS_PREV] = xm
    sim[ACTION_PREV] = 0.0
    sim[PRE_X] = xr
    sim[PRE_V] = 0.0
    sim[PRE_P] = pressure
    sim[PRE_U] = 0.0
    if sim[RIG_ON] != 0.0:  # the rig's elements at rest, nothing on its way to the valve
        sim[VALVE_CMD] = 0.0
        sim[LAT_Q0] = 0.0
        sim[LAT_Q1] = 0.0
        sim[T_GAS] = p[T]
        sim[F_H1] = 0.0
        sim[F_H2] = 0.0
        sim[F_H3] = 0.0
        sim[F_H4] = 0.0
        sim[F_FRIC] = 0.0
        sim[RING_POS] = 0.0
        sim[SPOOL_STATE] = 0.0
        for i in range(DELAY_RING_SLOTS):
            sim[RING + i] = 0.0
    sim[ERR_INT] = 0.0
    fill_observation(obs, xm, pm, xr, vr, ar, jr, 0.0, 0.0)
    fill_error_integral(obs, 0.0)


@njit(cache=True, inline="always")
def _begin_step(sim, p, action):
    """Phase 1 of a step: check and clip the action, hold the valve command; 0 or BAD_ACTION.

    Sets SUBSTEPS to the sub-steps :func:`_integrate` takes for this env (0: none).
    """
    if not math.isfinite(action):
        sim[SUBSTEPS] = 0.0
        return BAD_ACTION
    a = min(max(action, -1.0), 1.0)
    u = a * p[U_MAX]  # action space [-1, 1] -> valve command +-u_max, V
    sim[PRE_X] = sim[X]
    sim[PRE_V] = sim[V]
    sim[PRE_P] = sim[P]
    sim[PRE_U] = sim[U_SPOOL]
    sim[VOLTAGE] = u
    if sim[RIG_ON] != 0.0:  # I/O latency: the valve acts on the command of LATENCY samples ago
        latency = sim[RIG_Q + Q_LATENCY]
        if latency == 0.0:
            c = u
        elif latency == 1.0:
            c = sim[LAT_Q0]
            sim[LAT_Q0] = u
        else:
            c = sim[LAT_Q1]
            sim[LAT_Q1] = sim[LAT_Q0]
            sim[LAT_Q0] = u
        sim[VALVE_CMD] = c
        if sim[SPOOL_HALF] == 0.0:
            sim[SPOOL_STATE] = c  # no lag: the spool is the command
    elif sim[SPOOL_HALF] == 0.0:
        sim[U_SPOOL] = u  # no lag: the spool is the command (as in advance())
    sim[SUBSTEPS] = sim[N_SUB]
    return 0


# Rows of the integrator's scratch array (one column per env of a block).
_SX, _SV, _SP, _SU, _SCMD, _SH, _SHALF, _SN, _S1, _S2, _S3 = 0, 1, 2, 3, 4, 5, 6, 7, 8, 11, 14
_N_SCRATCH = 17


@njit(cache=True, inline="always")
def _integrate(sims, params, e0, e1, w):
    """Phase 2: ``advance`` the plant of envs e0 .. e1 - 1 over one period, in lockstep.

    Each env takes its SUBSTEPS RK4 sub-steps of H seconds with its command VOLTAGE held
    and its spool lag SPOOL_HALF, exactly the operations of
    :func:`pam_gym.dynamics.advance` in the same order (``accel_bias`` = 0; a test holds
    them equal bit for bit). Stage s of every env is computed before stage s + 1 of
    any: the envs are independent, so the CPU overlaps their long chains of divisions,
    roots and powers, which one env's RK4 must wait through one after the other. The
    state and the stage slopes live in ``w`` (_N_SCRATCH, >= e1 - e0), one column per env.
    """
    m = e1 - e0
    n_max = 0
    for j in range(m):
        sim = sims[e0 + j]
        w[_SX, j] = sim[X]
        w[_SV, j] = sim[V]
        w[_SP, j] = sim[P]
        w[_SU, j] = sim[U_SPOOL]
        w[_SCMD, j] = sim[VOLTAGE]
        w[_SH, j] = sim[H]
        w[_SHALF, j] = sim[SPOOL_HALF]
        w[_SN, j] = sim[SUBSTEPS] if sim[RIG_ON] == 0.0 else 0.0  # rig: _integrate_rig
        n_max = max(n_max, int(w[_SN, j]))
    for step in range(n_max):
        for j in range(m):  # k1 at the start of the sub-step
            if step < w[_SN, j]:
                dx, dv, dp = derivative(w[_SX, j], w[_SV, j], w[_SP, j], w[_SU, j], params[e0 + j])
                w[_S1, j] = dx
                w[_S1 + 1, j] = dv + 0.0  # advance()'s accel_bias = 0
                w[_S1 + 2, j] = dp
        for j in range(m):  # k2 at the mid-point, from k1
            if step < w[_SN, j]:
                h = w[_SH, j]
                u = w[_SCMD, j]
                um = u + (w[_SU, j] - u) * w[_SHALF, j]
                dx, dv, dp = derivative(w[_SX, j] + 0.5 * h * w[_S1, j],
                                        w[_SV, j] + 0.5 * h * w[_S1 + 1, j],
                                        w[_SP, j] + 0.5 * h * w[_S1 + 2, j], um, params[e0 + j])
                w[_S2, j] = dx
                w[_S2 + 1, j] = dv + 0.0
                w[_S2 + 2, j] = dp
        for j in range(m):  # k3 at the mid-point, from k2
            if step < w[_SN, j]:
                h = w[_SH, j]
                u = w[_SCMD, j]
                um = u + (w[_SU, j] - u) * w[_SHALF, j]
                dx, dv, dp = derivative(w[_SX, j] + 0.5 * h * w[_S2, j],
                                        w[_SV, j] + 0.5 * h * w[_S2 + 1, j],
                                        w[_SP, j] + 0.5 * h * w[_S2 + 2, j], um, params[e0 + j])
                w[_S3, j] = dx
                w[_S3 + 1, j] = dv + 0.0
                w[_S3 + 2, j] = dp
        for j in range(m):  # k4 at the end, from k3; then the RK4 update
            if step < w[_SN, j]:
                p = params[e0 + j]
                h = w[_SH, j]
                u = w[_SCMD, j]
                half = w[_SHALF, j]
                ub = u + (w[_SU, j] - u) * (half * half)
                k4x, k4v, k4p = derivative(w[_SX, j] + h * w[_S3, j], w[_SV, j] + h * w[_S3 + 1, j],
                                           w[_SP, j] + h * w[_S3 + 2, j], ub, p)
                k4v += 0.0
                sixth = h / 6.0
                w[_SX, j] = w[_SX, j] + sixth * (w[_S1, j] + 2.0 * w[_S2, j]
                                                 + 2.0 * w[_S3, j] + k4x)
                w[_SV, j] = w[_SV, j] + sixth * (w[_S1 + 1, j] + 2.0 * w[_S2 + 1, j]
                                                 + 2.0 * w[_S3 + 1, j] + k4v)
                pr = w[_SP, j] + sixth * (w[_S1 + 2, j] + 2.0 * w[_S2 + 2, j]
                                          + 2.0 * w[_S3 + 2, j] + k4p)
                w[_SP, j] = min(max(pr, p[PATM]), p[PS])  # the valve can do neither
                w[_SU, j] = ub
    for j in range(m):
        sim = sims[e0 + j]
        if w[_SN, j] > 0.0:
            sim[X] = w[_SX, j]
            sim[V] = w[_SV, j]
            sim[P] = w[_SP, j]
            sim[U_SPOOL] = w[_SU, j]


@njit(cache=True, inline="always")
def _integrate_rig(sim, p):
    """Phase 2 at fidelity ``rig``: SUBSTEPS RK4 sub-steps of H seconds of one env.

    The state is :mod:`pam_gym.rig_dynamics`'s (x, v, P, T_g, four Maxwell-slip forces and
    the friction force), the right-hand side :func:`pam_gym.rig_dynamics.rig_derivative`.
    The valve acts on VALVE_CMD (the command after the I/O latency) through the spool lag
    (its state SPOOL_STATE), integrated exactly as in :func:`_integrate`. With the line
    on, the spool opening at each RK4 stage time (half a sub-step apart) is written into
    the ring, and the flow sees ``phi`` times the one LINE_STAGES stage steps earlier;
    U_SPOOL (``info["spool_voltage"]``) is left at the opening the flow sees at the end.
    After each sub-step P is clamped to [Patm, Ps] and each elastoplastic force to its
    bound (exact for them).
    """
    q = sim[RIG_Q:RIG_Q + N_Q]
    x, v, pr, tg = sim[X], sim[V], sim[P], sim[T_GAS]
    f1, f2, f3, f4, ff = sim[F_H1], sim[F_H2], sim[F_H3], sim[F_H4], sim[F_FRIC]
    us = sim[SPOOL_STATE]
    c = sim[VALVE_CMD]
    h = sim[H]
    half = sim[SPOOL_HALF]
    full = half * half
    n = int(sim[SUBSTEPS])
    line = q[Q_LINE] != 0.0
    phi = q[Q_LINE_PHI]
    lag = int(sim[LINE_STAGES])
    pos = int(sim[RING_POS])
    size = DELAY_RING_SLOTS
    h2 = 0.5 * h
    sixth = h / 6.0
    for _ in range(n):
        um = c + (us - c) * half
        ub = c + (us - c) * full
        if line:  # the spool at t + h/2 and t + h enter the ring; the flow sees it lag late
            sim[RING + (pos + 1) % size] = um
            sim[RING + (pos + 2) % size] = ub
            sa = phi * sim[RING + (pos - lag + size) % size]
            sm = phi * sim[RING + (pos + 1 - lag + size) % size]
            sb = phi * sim[RING + (pos + 2 - lag + size) % size]
            pos = (pos + 2) % size
        else:
            sa, sm, sb = us, um, ub
        a0, a1, a2, a3, a4, a5, a6, a7, a8 = rig_derivative(x, v, pr, tg, f1, f2, f3, f4, ff,
                                                            sa, p, q)
        a1 += 0.0  # as _integrate (advance()'s accel_bias = 0)
        b0, b1, b2, b3, b4, b5, b6, b7, b8 = rig_derivative(
            x + h2 * a0, v + h2 * a1, pr + h2 * a2, tg + h2 * a3, f1 + h2 * a4, f2 + h2 * a5,
            f3 + h2 * a6, f4 + h2 * a7, ff + h2 * a8, sm, p, q)
        b1 += 0.0
        c0, c1, c2, c3, c4, c5, c6, c7, c8 = rig_derivative(
            x + h2 * b0, v + h2 * b1, pr + h2 * b2, tg + h2 * b3, f1 + h2 * b4, f2 + h2 * b5,
            f3 + h2 * b6, f4 + h2 * b7, ff + h2 * b8, sm, p, q)
        c1 += 0.0
        d0, d1, d2, d3, d4, d5, d6, d7, d8 = rig_derivative(
            x + h * c0, v + h * c1, pr + h * c2, tg + h * c3, f1 + h * c4, f2 + h * c5,
            f3 + h * c6, f4 + h * c7, ff + h * c8, sb, p, q)
        d1 += 0.0
        x = x + sixth * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
        v = v + sixth * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
        pr = pr + sixth * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
        pr = min(max(pr, p[PATM]), p[PS])  # the valve can do neither
        tg = tg + sixth * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
        if q[Q_HYST] != 0.0:
            bound = hysteresis_bound(pr, p, q)
            f1 = min(max(f1 + sixth * (a4 + 2.0 * b4 + 2.0 * c4 + d4), -bound), bound)
            f2 = min(max(f2 + sixth * (a5 + 2.0 * b5 + 2.0 * c5 + d5), -bound), bound)
            f3 = min(max(f3 + sixth * (a6 + 2.0 * b6 + 2.0 * c6 + d6), -bound), bound)
            f4 = min(max(f4 + sixth * (a7 + 2.0 * b7 + 2.0 * c7 + d7), -bound), bound)
        if q[Q_FRIC] != 0.0:
            fc = q[Q_FRIC_FC]
            ff = min(max(ff + sixth * (a8 + 2.0 * b8 + 2.0 * c8 + d8), -fc), fc)
        us = ub
    sim[X], sim[V], sim[P], sim[T_GAS] = x, v, pr, tg
    sim[F_H1], sim[F_H2], sim[F_H3], sim[F_H4], sim[F_FRIC] = f1, f2, f3, f4, ff
    sim[SPOOL_STATE] = us
    sim[RING_POS] = pos
    # what info reports: the opening the flow goes through at the step's end
    sim[U_SPOOL] = phi * sim[RING + (pos - lag + size) % size] if line else us


@njit(cache=True, inline="always")
def _end_step(sim, p, breaks, coefs, sines, noise, obs, action):
    """Phase 3: time, reference, sensors, observation, reward and status of one env.

    Everything is read before anything is written, which lets the compiler keep the
    values in registers (it cannot tell that ``sim`` and the other arrays are distinct).
    """
    x = sim[X]
    pressure = sim[P]
    if not (math.isfinite(x) and math.isfinite(sim[V]) and math.isfinite(pressure)):
        return NONFINITE
    a = min(max(action, -1.0), 1.0)
    k = sim[STEP] + 1.0
    t = k / sim[RATE]
    seg = next_segment(breaks, int(sim[SEGMENT]), t)
    xr, vr, ar, jr = evaluate_segment(breaks, coefs, sines, seg, t)
    i = int(sim[NOISE_I])
    xm = measure(x, sim[POS_STD], sim[POS_Q], noise[i, 0])
    pm = measure(pressure - p[PATM], sim[PR_STD], sim[PR_Q], noise[i, 1])
    vm = (xm - sim[X_MEAS_PREV]) / sim[DT]  # backward difference of the measurement
    e_int = error_integral_step(sim[ERR_INT], xm - xr, sim[DT])
    rew = reward(x, xr, a, sim[ACTION_PREV], sim[W_U], sim[W_DU])
    status = 0
    if x < X_MIN_M or x > X_MAX_M:
        status |= TERMINATED
    if k >= sim[N_STEPS]:
        status |= TRUNCATED
    i += 1
    if i >= noise.shape[0]:
        status |= NOISE_EXHAUSTED
    sim[STEP] = k
    sim[TIME] = t
    sim[SEGMENT] = seg
    sim[NOISE_I] = i
    sim[X_MEAS_PREV] = xm
    sim[REWARD] = rew
    sim[ACTION_PREV] = a
    sim[X_REF] = xr
    sim[ERR_INT] = e_int
    fill_observation(obs, xm, pm, xr, vr, ar, jr, vm, a)
    fill_error_integral(obs, e_int)
    return status


@njit(cache=True, error_model="numpy", _nrt=False)
def _step_range(e0, e1, sims, params, breaks, coefs, sines, sizes, noise, obs, actions, done,
                out, terminated, truncated, status, w):
    """Envs e0 .. e1 - 1 of :func:`step_batch`, :data:`LANES` at a time; returns
    (flagged, done) among them. ``w`` is the integrator's scratch (_N_SCRATCH, LANES).

    Compiled without numba's reference counting (``_nrt=False``): it allocates nothing
    and keeps no array, and the per-env views it takes would otherwise each cost an
    atomic increment and decrement, more than half of this loop's time outside the RK4.
    """
    n_flag = 0
    n_done = 0
    for b0 in range(e0, e1, LANES):
        b1 = min(b0 + LANES, e1)
        for e in range(b0, b1):
            sim = sims[e]
            if done[e]:
                _reset(sim, params[e], breaks[e][: sizes[e, 0]], coefs[e][: sizes[e, 1]],
                       sines[e][: sizes[e, 2]], noise[e], obs[e])
                status[e] = 0
            else:
                status[e] = _begin_step(sim, params[e], actions[e])
        _integrate(sims, params, b0, b1, w)
        for e in range(b0, b1):
            sim = sims[e]
            if sim[RIG_ON] != 0.0 and sim[SUBSTEPS] > 0.0:
                _integrate_rig(sim, params[e])
            if sim[SUBSTEPS] > 0.0:  # stepped: finish the step
                status[e] = _end_step(sim, params[e], breaks[e][: sizes[e, 0]],
                                      coefs[e][: sizes[e, 1]], sines[e][: sizes[e, 2]],
                                      noise[e], obs[e], actions[e])
            f, d = report_env(sim, status[e], e, _REPORT_SLOTS, out, terminated, truncated,
                              done)
            n_flag += f
            n_done += d
    return n_flag, n_done


@njit(cache=True, error_model="numpy")
def _step_serial(sims, params, breaks, coefs, sines, sizes, noise, obs, actions, done, out,
                 terminated, truncated, status):
    return _step_range(0, sims.shape[0], sims, params, breaks, coefs, sines, sizes, noise, obs,
                       actions, done, out, terminated, truncated, status,
                       np.empty((_N_SCRATCH, LANES)))


@njit(cache=True, parallel=True, error_model="numpy")
def _step_parallel(threads, sims, params, breaks, coefs, sines, sizes, noise, obs, actions,
                   done, out, terminated, truncated, status):
    # One contiguous share of whole blocks per thread (static: which thread steps which env
    # changes nothing in the numbers).
    n = sims.shape[0]
    n_flag = 0
    n_done = 0
    for c in prange(threads):
        e0, e1 = thread_share(c, threads, n, LANES)
        f, d = _step_range(e0, e1, sims, params, breaks, coefs, sines, sizes, noise, obs,
                           actions, done, out, terminated, truncated, status,
                           np.empty((_N_SCRATCH, LANES)))
        n_flag += f
        n_done += d
    return n_flag, n_done
