"""The compiled per-step kernel that ``PAM-Track-v0`` and its native vector env share.

One call of :func:`step_one` is one control period of one rig: clip the action, map it
to the valve command, integrate the plant (:func:`pam_gym.dynamics.advance`), read the
sensors (:func:`pam_gym.sensors.measure`), evaluate the reference at the new time
(:func:`pam_gym.references.evaluate_reference`), write the observation
(:func:`pam_gym.observation.fill_observation`) and the reward
(:func:`pam_gym.observation.reward`) and check the physical range. The scalar env calls
it once per ``step``; :func:`step_batch` calls the very same function for every env of
the vector env inside one parallel loop, so the physics, the draw order of the noise and
the floating-point operations are the same in both, bit for bit.

Everything an env needs between steps lives in one float64 vector ``sim`` of length
:data:`N_SIM` (the slot names below), so that a step passes few arrays to numba:

====================  ========================================================  ========
slots                 meaning                                                   unit
====================  ========================================================  ========
TIME                  time of the current observation t_k = k / control_hz      s
X, V, P, U_SPOOL      true state: contraction, rate, absolute pressure, spool   m, m/s,
                      (``X:U_SPOOL + 1`` is the state of ``advance``)           Pa, V
X_REF                 reference x_D(t_k)                                        m
VOLTAGE               valve command applied in the last period (after clipping) V
REWARD                reward of the last step                                   1
DT, H, N_SUB          control period, integration sub-step, sub-steps per period s, s, 1
SPOOL_HALF            exp(-H / (2 tau)) of the spool lag, 0 for none            1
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
====================  ========================================================  ========

What an env reports after a reset or a step is read from these slots in one place:
:data:`INFO_SLOTS` names the ``info`` keys (:data:`INFO_KEYS`, in this order) and the slot
behind each, and :func:`read_report` returns ``(reward, info)`` from one ``sim``;
:func:`step_batch` writes the same slots, :data:`REPORT_SLOTS`, as the rows of its
``out`` array. The kernels return status bits: :data:`TERMINATED` and :data:`TRUNCATED`
end the episode, and any bit of :data:`NEEDS_HANDLING` (:data:`NOISE_EXHAUSTED`,
:data:`BAD_ACTION`, :data:`NONFINITE`) asks the env to act before the next step.

The noise block is a (:data:`NOISE_BLOCK`, 2) array of standard normals (column 0:
position, column 1: pressure) that the env refills from its ``np_random`` when
:data:`NOISE_EXHAUSTED` is reported, so that a step never calls a Generator.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from pam_gym._index import PATM, PS, U_MAX
from pam_gym.dynamics import advance, equilibrium_pressure, substeps_for
from pam_gym.errors import SimulationError
from pam_gym.lab import LabConfig
from pam_gym.observation import fill_observation, reward
from pam_gym.references import evaluate_reference
from pam_gym.sensors import measure
from pam_gym.valve import spool_decay

__all__ = [
    "N_SIM",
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
N_SIM = 28

#: ``info`` key -> the slot of ``sim`` it reports, at reset and after every step (SI).
INFO_SLOTS: dict[str, int] = {
    "t": TIME,
    "x": X,
    "x_dot": V,
    "pressure": P,
    "x_ref": X_REF,
    "voltage": VOLTAGE,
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

# --- status bits returned by the kernels ----------------------------------------------
TERMINATED = 1  #: x left [X_MIN_M, X_MAX_M]
TRUNCATED = 2  #: the reference's end was reached (N_STEPS steps)
NOISE_EXHAUSTED = 4  #: the noise block is used up: refill before the next step
BAD_ACTION = 8  #: the action was NaN or inf; nothing was changed
NONFINITE = 16  #: the integration produced a non-finite state
#: The bits the env must act on before the next step (refill the noise, raise).
NEEDS_HANDLING = NOISE_EXHAUSTED | BAD_ACTION | NONFINITE


def read_report(sim: np.ndarray) -> tuple[float, dict[str, float]]:
    """``(reward, info)`` of one env from its ``sim`` vector, as Python floats.

    The reward of the last step (0 after a reset) and ``info`` with the keys and slots
    of :data:`INFO_SLOTS`. Written out rather than looped over the table: the scalar env
    calls it on every step (a test holds it to the table).
    """
    s = sim[:_N_REPORTED].tolist()  # Python floats: their repr is plain "nan", "1.25"
    return s[REWARD], {"t": s[TIME], "x": s[X], "x_dot": s[V], "pressure": s[P],
                       "x_ref": s[X_REF], "voltage": s[VOLTAGE]}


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

    :param sim: the env's state vector (N_SIM,), float64, written in place.
    :param p: packed parameters of this episode's plant (they set the sub-step).
    :param lab: the lab elements of this episode.
    :param control_hz: control rate, Hz.
    :param reward_weights: (w_u, w_du), dimensionless.
    :param n_steps: episode length, steps.
    """
    dt = 1.0 / control_hz
    n_sub, h = substeps_for(dt, p)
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


@njit(cache=True)
def reset_one(sim, p, breaks, coefs, sines, noise, obs):
    """Start an episode: at rest in static equilibrium at x_D(0), spool at 0 V.

    P = Patm + k x_D(0) / A(x_D(0)) (eq 4 at rest), clamped to [Patm, Ps]. Measures
    the initial state with noise row 0 and writes the first observation (v_meas = 0,
    u_prev = 0) into ``obs``.

    :param sim: the env's vector (N_SIM,), configured by :func:`configure`.
    :param p: packed plant parameters. :param breaks, coefs, sines: the reference.
    :param noise: (NOISE_BLOCK, 2) standard normals, freshly drawn.
    :param obs: (9,) float32 observation, written.
    """
    xr, vr, ar, jr = evaluate_reference(breaks, coefs, sines, 0.0)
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
    xm = measure(xr, sim[POS_STD], sim[POS_Q], noise[0, 0])
    pm = measure(pressure - p[PATM], sim[PR_STD], sim[PR_Q], noise[0, 1])
    sim[NOISE_I] = 1.0
    sim[X_MEAS_PREV] = xm
    sim[ACTION_PREV] = 0.0
    sim[PRE_X] = xr
    sim[PRE_V] = 0.0
    sim[PRE_P] = pressure
    sim[PRE_U] = 0.0
    fill_observation(obs, xm, pm, xr, vr, ar, jr, 0.0, 0.0)


@njit(cache=True)
def step_one(sim, p, breaks, coefs, sines, noise, obs, action):
    """One control period of one env (module docs); returns the status bits.

    :param sim: the env's vector (N_SIM,), updated in place (state, time, reward, ...).
    :param p: packed plant parameters (PAMParams.as_array()).
    :param breaks, coefs, sines: the reference (pam_gym.references layout).
    :param noise: (NOISE_BLOCK, 2) standard normals; row NOISE_I is used.
    :param obs: (9,) float32 observation at t_{k+1}, written.
    :param action: the raw action, in [-1, 1] after clipping (dimensionless).
    :return: OR of TERMINATED, TRUNCATED, NOISE_EXHAUSTED, BAD_ACTION, NONFINITE.
    """
    if not math.isfinite(action):
        return BAD_ACTION
    a = min(max(action, -1.0), 1.0)
    u = a * p[U_MAX]  # action space [-1, 1] -> valve command +-u_max, V
    sim[PRE_X] = sim[X]
    sim[PRE_V] = sim[V]
    sim[PRE_P] = sim[P]
    sim[PRE_U] = sim[U_SPOOL]
    sim[VOLTAGE] = u
    ok = advance(sim[X:U_SPOOL + 1], u, sim[H], int(sim[N_SUB]), sim[SPOOL_HALF], p)
    if not ok:
        return NONFINITE
    k = sim[STEP] + 1.0
    sim[STEP] = k
    t = k / sim[RATE]
    sim[TIME] = t
    xr, vr, ar, jr = evaluate_reference(breaks, coefs, sines, t)
    x = sim[X]
    i = int(sim[NOISE_I])
    xm = measure(x, sim[POS_STD], sim[POS_Q], noise[i, 0])
    pm = measure(sim[P] - p[PATM], sim[PR_STD], sim[PR_Q], noise[i, 1])
    i += 1
    sim[NOISE_I] = i
    vm = (xm - sim[X_MEAS_PREV]) / sim[DT]  # backward difference of the measurement
    sim[X_MEAS_PREV] = xm
    fill_observation(obs, xm, pm, xr, vr, ar, jr, vm, a)
    sim[REWARD] = reward(x, xr, a, sim[ACTION_PREV], sim[W_U], sim[W_DU])
    sim[ACTION_PREV] = a
    sim[X_REF] = xr
    status = 0
    if x < X_MIN_M or x > X_MAX_M:
        status |= TERMINATED
    if k >= sim[N_STEPS]:
        status |= TRUNCATED
    if i >= noise.shape[0]:
        status |= NOISE_EXHAUSTED
    return status


@njit(cache=True, parallel=True)
def step_batch(sims, params, breaks, coefs, sines, sizes, noise, obs, actions, done, out,
               terminated, truncated, status):
    """:func:`step_one` (or :func:`reset_one` for envs that ended) for every env, in parallel.

    NEXT_STEP autoreset: an env whose ``done`` flag is set on entry is reset instead of
    stepped (its new episode must already be configured) and reports reward 0.

    :param sims: (n, N_SIM) env vectors. :param params: (n, n_params) packed plants.
    :param breaks: (n, B) padded breaks. :param coefs: (n, K, 8) padded coefficients.
    :param sines: (n, S, 3) padded sine terms. :param sizes: (n, 3) int64 rows used of
        breaks, coefs and sines.
    :param noise: (n, NOISE_BLOCK, 2) noise blocks. :param obs: (n, 9) float32, written.
    :param actions: (n,) float64 actions. :param done: (n,) bool; on entry the envs to
        reset, on exit whether each env terminated or truncated.
    :param out: (len(REPORT_SLOTS), n) float64, written: row r is slot REPORT_SLOTS[r]
        (t, x, x_dot, pressure, x_ref, voltage, reward). :param terminated, truncated:
        (n,) bool, written.
    :param status: (n,) int64, written: each env's status bits (0 for a reset).
    :return: (envs whose status has a bit of NEEDS_HANDLING, envs done).
    """
    n_flag = 0
    n_done = 0
    for i in prange(sims.shape[0]):
        sim = sims[i]
        b = breaks[i][: sizes[i, 0]]
        c = coefs[i][: sizes[i, 1]]
        s = sines[i][: sizes[i, 2]]
        st = 0
        if done[i]:
            reset_one(sim, params[i], b, c, s, noise[i], obs[i])
        else:
            st = step_one(sim, params[i], b, c, s, noise[i], obs[i], actions[i])
        status[i] = st
        for r in range(_REPORT_SLOTS.shape[0]):
            out[r, i] = sim[_REPORT_SLOTS[r]]
        term = (st & TERMINATED) != 0
        trunc = (st & TRUNCATED) != 0
        terminated[i] = term
        truncated[i] = trunc
        done[i] = term or trunc
        if st & NEEDS_HANDLING:
            n_flag += 1
        if term or trunc:
            n_done += 1
    return n_flag, n_done
