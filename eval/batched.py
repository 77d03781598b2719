"""Batched evaluation: many rigs in one native vector env, one ``act_batch`` per step.

:func:`run_jobs` is the engine behind :func:`pam_gym.eval.runner.run_episodes`, the
suite (:func:`pam_gym.eval.suite.run_suite`) and the robustness studies
(:func:`pam_gym.eval.cases.run_cases`). A :class:`Job` is one controller on a list of
rigs (:class:`Rig`: each its own experiment, seed, plant and lab); :func:`run_jobs` returns,
for every rig, the :class:`~pam_gym.eval.runner.Trace` that
:func:`~pam_gym.eval.runner.run_episode` gives for that rig, bit for bit, or the
exception it raises.

How. The rigs of batched controllers (:func:`pam_gym.controllers.base.is_batched`) are
packed into batches of at most ``batch_size`` rigs (:data:`DEFAULT_BATCH_SIZE`). A batch
is ONE :class:`pam_gym.vector_env.PAMTrackVectorEnv` (env i: rig i's plant, lab,
reference and ``reset`` seed) and, per controller in it, one instance reset with
``reset_batch`` for its rigs (a "lane": a job's rigs with one ``u_max``, since a
controller is reset for one valve range; its rigs longest first). Env i seeded ``s``
is a scalar env seeded ``s`` (the vector env's contract) and row i of ``act_batch`` is
what the rig gets alone (the batch protocol's), so the traces are the scalar ones. A
rig's episode ends at its own truncation (rigs of different experiments may share a
batch). The traces of one batch share one block of memory: each trace's arrays are
contiguous views of it. A batch runs in one of two loops:

- **compiled**, for controllers whose law is a numba kernel they offer through
  ``compiled_step()`` (:func:`pam_gym.eval.rollout.has_compiled_step`: ``pismc``,
  ``pismc_unsquared``, ``smc``, ``pid``): each lane runs to the end of its rigs'
  episodes in :class:`pam_gym.eval.rollout.LaneRollout`, the controller kernel, the
  plant kernel and the recording in one compiled loop that returns to Python every few
  thousand steps (progress, Ctrl-C) and to refill noise blocks; a rig that ended is no
  longer stepped. The lanes run on :func:`lane_threads` threads.
- **Python**, for any other batched controller (the RL policies, yours): each control
  step calls ``act_batch`` once per lane on its rows of the observation, then ``step``
  once for the whole batch, and records ``info`` and the measured contraction of every
  rig (an env that ended is reset by the vector env and its later samples are ignored).

Lanes of the two kinds never share a batch. ``run_jobs(..., batched=False)`` runs every
rig through ``run_episode`` instead, the path the batches reproduce.

Failures, per rig, as :func:`~pam_gym.eval.runner.run_episode` reports them:

- the plant leaves its range: that rig's outcome is the
  :class:`~pam_gym.eval.runner.EpisodeTerminatedError` the scalar loop raises, and the
  other rigs go on;
- a rig's command is not finite (:class:`pam_gym.controllers.base.NonFiniteCommandError`
  names the rigs; a non-finite action from a controller that does not say so, too; in
  the compiled loop a NaN action): those rigs leave the batch, the others go on;
- any other exception while making, resetting or calling a lane's controller (in the
  compiled loop: ``compiled_step()`` or its kernel): that lane's unfinished rigs leave
  the batch (other lanes go on); any exception from the vector env (a
  :class:`pam_gym.errors.SimulationError`, or building it): every unfinished rig of the
  batch leaves it. In the compiled loop the plant kernel flags a non-finite integration
  per rig, and only that rig leaves (the others' state is untouched).

A rig that left its batch is run again alone through ``run_episode`` once the batch is
done (the scalar path decides its outcome and message, exactly). This costs the scalar
path's time for those rigs only; none of the 3015 cases of the robustness study in
``docs/robustness/`` needs it. A controller that is not batched runs every rig through
``run_episode``, one after the other (a controller instance is reset for each), and so
do the rigs on PAM-Joint-v0 (a :class:`pam_gym.eval.joint_runner.JointPlant`: the
joint's runs are scalar, :func:`pam_gym.eval.joint_runner.run_joint_episode`).
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor, wait
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit

from pam_gym.controllers.base import NonFiniteCommandError, is_batched
from pam_gym.eval import rollout
from pam_gym.eval.experiments import Experiment
from pam_gym.eval.joint_runner import JointPlant
from pam_gym.eval.rollout import has_compiled_step
from pam_gym.eval.runner import (
    EpisodeTerminatedError,
    Trace,
    controller_label,
    make_controller,
    overrun_message,
    run_episode,
    terminated_message,
)
from pam_gym.joint_lab import JointLabConfig
from pam_gym.lab import LabConfig
from pam_gym.observation import OBS_SCALES, OBS_X_MEAS
from pam_gym.params import PAMParams
from pam_gym.references import Reference, make_reference

__all__ = ["DEFAULT_BATCH_SIZE", "Interrupted", "Job", "Outcome", "Rig", "check_batch_size",
           "lane_threads", "run_jobs"]

DEFAULT_BATCH_SIZE = 256
"""Rigs per vector env by default. A step's fixed Python cost (the vector env's
``step``, one ``act_batch`` per lane, the recording) is shared by the rigs of a batch,
and the trace memory grows with them: 8 float64 samples per rig and step, 418 MB for
256 rigs of the 25.5 s ``poly7_rest``."""

#: What a rig ends with: its trace, or the exception ``run_episode`` raises for it.
Outcome = Trace | Exception

_CHUNK = 64  # steps recorded time-major before they are copied into the rigs' rows
_ROWS = len(rollout.RECORD_KEYS)  # recorded rows per rig and sample
_PROGRESS_EVERY = 500  # steps between progress reports
_FORWARD_S = 0.05  # the compiled lanes' progress reaches the callback this often, s


@dataclass(frozen=True)
class Rig:
    """One episode to run: an experiment on one plant in one lab with one seed.

    :param experiment: the experiment
    :param seed: the ``env.reset`` seed, an integer in [0, 2**63)
    :param params: the plant; a :class:`pam_gym.eval.joint_runner.JointPlant` runs on
        PAM-Joint-v0 (through ``run_episode``, module docs)
    :param lab: the rig around it (a ``JointLabConfig`` on the joint)
    """

    experiment: Experiment
    seed: int
    params: PAMParams | JointPlant
    lab: LabConfig | JointLabConfig


@dataclass(frozen=True)
class Job:
    """One controller on some rigs.

    :param controller: a registered name, a ``(label, factory)`` pair or an instance (as
        for :func:`~pam_gym.eval.runner.run_episode`)
    :param rigs: the rigs it runs
    :param overrides: keyword overrides for ``controllers.make`` (a name only)
    """

    controller: Any
    rigs: tuple[Rig, ...]
    overrides: Mapping[str, Any] | None = None


class Interrupted(KeyboardInterrupt):
    """Ctrl-C stopped :func:`run_jobs`; ``results`` holds what finished before it
    (None for the rest).

    :param results: per job, per rig: its outcome, or None
    """

    def __init__(self, results: list[list[Outcome | None]]) -> None:
        super().__init__()
        self.results = results


def check_batch_size(batch_size: Any) -> int:
    """``batch_size`` as an int >= 1.

    :raises ValueError: not an integer >= 1 (bools and floats included).
    """
    if isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer)) or (
            batch_size < 1):
        raise ValueError(f"batch_size = {batch_size!r} must be an integer >= 1 (rigs per "
                         f"vector env; default {DEFAULT_BATCH_SIZE})")
    return int(batch_size)


@dataclass(eq=False)
class _Lane:
    """Some rigs of one job that share a controller instance in one batch."""

    job: int
    rigs: list[int]  # indices into the job's rigs
    u_max: float
    ctrl: Any = None  # the instance, when made before the batch (the job's probe)
    compiled: bool = False  # its controller has a compiled step (the compiled loop)
    start: int = 0  # its first env in the batch
    rows: slice = field(default_factory=lambda: slice(0))  # its rows in the batch
    alive: bool = True

    @property
    def stop(self) -> int:
        return self.start + len(self.rigs)



@dataclass(eq=False)
class _Plan:
    """The batches to run and the rigs that go through ``run_episode`` alone."""

    batches: list[list[_Lane]] = field(default_factory=list)
    alone: list[tuple[int, int]] = field(default_factory=list)  # (job, rig)
    #: the rigs of ``alone`` whose time no batch reported
    uncounted: set[tuple[int, int]] = field(default_factory=set)


def run_jobs(
    jobs: Sequence[Job],
    *,
    control_hz: float = 1000.0,
    batch_size: int = DEFAULT_BATCH_SIZE,
    on_progress: Callable[[float], None] | None = None,
    batched: bool = True,
) -> list[list[Outcome]]:
    """Run every job's rigs (module docs); a rig's failure is its outcome, not raised.

    :param jobs: the jobs
    :param control_hz: control rate of every rig, Hz
    :param batch_size: rigs per vector env, >= 1
    :param batched: False runs every rig alone through ``run_episode`` (the scalar path
        the batches reproduce: for comparisons and timings)
    :param on_progress: called now and then with the simulated seconds done since the
        last call, all rigs together (a rig counts its experiment's length in all)
    :return: per job, per rig: its Trace or the exception ``run_episode`` raises for it
    :raises ValueError: a bad ``batch_size``
    :raises Interrupted: Ctrl-C (a ``KeyboardInterrupt``), with what finished before it
    """
    size = check_batch_size(batch_size)
    hz = float(control_hz)
    report = on_progress or (lambda seconds: None)
    results: list[list[Outcome | None]] = [[None] * len(job.rigs) for job in jobs]
    try:
        if batched:
            plan = _plan(jobs, size, hz)
        else:
            plan = _Plan(alone=[(j, r) for j, job in enumerate(jobs)
                                for r in range(len(job.rigs))])
            plan.uncounted.update(plan.alone)
        for batch in plan.batches:
            plan.alone += _run_batch(batch, jobs, hz, results, report)
        for j, r in plan.alone:
            rig = jobs[j].rigs[r]
            results[j][r] = _run_alone(jobs[j], rig, hz)
            if (j, r) in plan.uncounted:
                report(rig.experiment.duration_s)
    except KeyboardInterrupt:
        raise Interrupted(results) from None
    return results  # type: ignore[return-value]  (every entry is set)


def _n_steps(exp: Experiment, hz: float, cache: dict[str, tuple[Reference, int]]
             ) -> tuple[Reference, int]:
    """The experiment's reference and its length in steps (as the scalar loop counts)."""
    if exp.reference_id not in cache:
        ref = make_reference(exp.reference_id)
        cache[exp.reference_id] = (ref, round(ref.duration_s * hz))
    return cache[exp.reference_id]


def _is_instance(spec: Any) -> bool:
    """A controller instance given by the caller (not a name or a factory pair)."""
    return not isinstance(spec, (str, tuple))


def _plan(jobs: Sequence[Job], size: int, hz: float) -> _Plan:
    """Lanes of at most ``size`` rigs, packed in job order into batches of at most
    ``size`` rigs; a controller instance given by the caller is in at most one lane of
    a batch, and the lanes of a batch all run in the compiled loop or all in the Python
    loop. A job whose controller cannot be made, or is not batched, runs alone."""
    plan = _Plan()
    refs: dict[str, tuple[Reference, int]] = {}
    lanes: list[_Lane] = []
    for j, job in enumerate(jobs):
        if not job.rigs:
            continue
        if any(isinstance(rig.params, JointPlant) for rig in job.rigs):
            alone = [(j, r) for r in range(len(job.rigs))]  # the joint: scalar runs
            plan.alone += alone
            plan.uncounted.update(alone)
            continue
        try:
            probe = make_controller(job.controller, job.overrides)
        except Exception:  # noqa: BLE001  (each rig reports it through run_episode)
            probe = None
        if probe is None or not is_batched(probe):
            alone = [(j, r) for r in range(len(job.rigs))]
            plan.alone += alone
            plan.uncounted.update(alone)
            continue
        by_umax: dict[float, list[int]] = {}
        for r, rig in enumerate(job.rigs):
            by_umax.setdefault(float(rig.params.u_max), []).append(r)
        first = len(lanes)
        compiled = has_compiled_step(probe)
        for u_max, members in by_umax.items():
            # longest first: a batch runs as long as its longest rig, and in the
            # compiled loop the rigs still running are a prefix of the lane
            members.sort(key=lambda r: -_n_steps(job.rigs[r].experiment, hz, refs)[1])
            for k in range(0, len(members), size):
                lanes.append(_Lane(j, members[k:k + size], u_max, compiled=compiled))
        lanes[first].ctrl = probe
    batch: list[_Lane] = []
    n = 0
    for lane in lanes:
        spec = jobs[lane.job].controller
        shared = _is_instance(spec) and any(jobs[x.job].controller is spec for x in batch)
        other_loop = bool(batch) and batch[0].compiled != lane.compiled
        if batch and (n + len(lane.rigs) > size or shared or other_loop):
            plan.batches.append(batch)
            batch, n = [], 0
        lane.start = n
        n += len(lane.rigs)
        lane.rows = slice(lane.start, n)
        batch.append(lane)
    if batch:
        plan.batches.append(batch)
    return plan


def _run_alone(job: Job, rig: Rig, hz: float) -> Outcome:
    """The scalar path for one rig: its Trace or the exception it raises."""
    try:
        return run_episode(job.controller, rig.experiment, rig.seed, fidelity=rig.lab,
                           params=rig.params, control_hz=hz,
                           controller_overrides=job.overrides)
    except Exception as err:  # noqa: BLE001  (the rig's outcome)
        return err


class _Batch:
    """The state of one batch while it runs: which rigs are still in it, and the
    simulated time credited to each (for progress)."""

    def __init__(self, owner: list[tuple[int, int]], durations: np.ndarray,
                 report: Callable[[float], None]) -> None:
        self.owner = owner  # env i -> (job, rig)
        self.durations = durations
        self.report = report
        self.running = np.ones(len(owner), dtype=bool)
        self.n_running = len(owner)
        self.credited = np.zeros(len(owner))
        self.alone: list[tuple[int, int]] = []

    def end(self, envs: Any) -> None:
        """The episodes of ``envs`` (indices) are over: credit what is left of them."""
        envs = np.asarray(envs, dtype=np.int64)
        self.running[envs] = False
        self.n_running = int(np.count_nonzero(self.running))
        left = float(np.sum(self.durations[envs] - self.credited[envs]))
        self.credited[envs] = self.durations[envs]
        if left > 0.0:
            self.report(left)

    def leave(self, envs: Any) -> None:
        """``envs`` (indices) that are still running leave the batch to run alone."""
        envs = np.asarray(envs, dtype=np.int64)
        envs = envs[self.running[envs]]
        self.alone += [self.owner[i] for i in envs]
        self.end(envs)

    def credit_envs(self, envs: np.ndarray, seconds: float) -> None:
        """The running rigs among ``envs`` (indices) advanced by ``seconds``."""
        envs = envs[self.running[envs]]
        if envs.size:
            self.credited[envs] += seconds
            self.report(envs.size * seconds)

    def credit(self, seconds: float) -> None:
        """Every running rig advanced by ``seconds``."""
        n = int(np.count_nonzero(self.running))
        if n:
            self.credited[self.running] += seconds
            self.report(n * seconds)


def _run_batch(lanes: list[_Lane], jobs: Sequence[Job], hz: float,
               results: list[list[Outcome | None]],
               report: Callable[[float], None]) -> list[tuple[int, int]]:
    """Run one batch in one vector env; write the outcomes of the rigs that ended in it
    into ``results`` and return the (job, rig) pairs that must run alone."""
    from pam_gym.vector_env import PAMTrackVectorEnv

    owner = [(lane.job, r) for lane in lanes for r in lane.rigs]
    rigs = [jobs[j].rigs[r] for j, r in owner]
    n = len(rigs)
    refs: dict[str, tuple[Reference, int]] = {}
    per_env = [_n_steps(rig.experiment, hz, refs) for rig in rigs]
    lengths = np.array([steps for _, steps in per_env], dtype=np.int64)
    state = _Batch(owner, np.array([rig.experiment.duration_s for rig in rigs]), report)
    dt_s = 1.0 / hz
    try:
        venv = PAMTrackVectorEnv(
            num_envs=n, reference=per_env[0][0], control_hz=hz,
            params=[rig.params for rig in rigs], fidelity=[rig.lab for rig in rigs])
    except Exception:  # noqa: BLE001  (every rig reports it through run_episode)
        state.leave(np.arange(n))
        return state.alone
    try:
        try:
            obs, info = venv.reset(seed=[rig.seed for rig in rigs], options=None if len(
                refs) == 1 else {"reference": [ref for ref, _ in per_env]})
        except Exception:  # noqa: BLE001  (every rig reports it through run_episode)
            state.leave(np.arange(n))
            return state.alone
        for lane in lanes:
            try:
                if lane.ctrl is None:
                    job = jobs[lane.job]
                    lane.ctrl = make_controller(job.controller, job.overrides)
                lane.ctrl.reset_batch(len(lane.rigs), dt_s=dt_s,
                                      observation_space=venv.single_observation_space,
                                      action_space=venv.single_action_space,
                                      u_max_v=lane.u_max)
            except Exception:  # noqa: BLE001  (its rigs report it through run_episode)
                lane.alive = False
                state.leave(np.arange(lane.start, lane.stop))
        rec = _Recorder(lengths)
        rec.record(info, obs)
        if lanes[0].compiled:
            rec.flush()
            _compiled_loop(venv, lanes, obs, lengths, rec, state, results, rigs, hz)
        else:
            _python_loop(venv, lanes, obs, lengths, rec, state, results, rigs, hz)
    finally:
        venv.close()
    for i, k in rec.finished.items():
        j, r = owner[i]
        results[j][r] = rec.trace(i, k, controller_label(jobs[j].controller), rigs[i], dt_s)
    return state.alone


def _python_loop(venv: Any, lanes: list[_Lane], obs: np.ndarray, lengths: np.ndarray,
                 rec: _Recorder, state: _Batch, results: list[list[Outcome | None]],
                 rigs: list[Rig], hz: float) -> None:
    """The batch's steps in Python: per step one ``act_batch`` per lane, one ``step``
    of the vector env, the recording."""
    n = len(rigs)
    dt_s = 1.0 / hz
    actions = np.zeros((n, 1))
    credited_k = 0
    next_end = int(lengths.min())
    live = _live(lanes)
    for k in range(1, int(lengths.max()) + 1):
        for lane, act_batch, rows, shape in live:  # the fast path of _act, inline
            try:
                out = act_batch(obs[rows])
            except Exception as err:  # noqa: BLE001  (_act decides)
                out = err
            if type(out) is np.ndarray and out.shape == shape and out.dtype.kind == "f":
                actions[rows] = out  # a non-finite action: the env refuses it (_step)
            else:
                _act(lane, out, actions, state)
                live = _live(lanes)
        if not state.n_running:
            break
        try:
            obs, _, terminated, truncated, info = _step(venv, actions, state)
        except Exception:  # noqa: BLE001  (a SimulationError: the env must be reset)
            state.leave(np.arange(n))
            break
        rec.record(info, obs)
        if k >= next_end or _any_of(terminated, truncated):
            over = np.flatnonzero(state.running & (terminated | truncated
                                                   | (lengths == k)))
            for i in over:
                j, r = state.owner[i]
                if terminated[i]:  # as the scalar loop: termination first
                    results[j][r] = EpisodeTerminatedError(
                        terminated_message(info["t"][i]))
                elif truncated[i]:
                    rec.finished[i] = k
                else:
                    results[j][r] = RuntimeError(
                        overrun_message(rigs[i].experiment, k, hz))
            if over.size:
                state.end(over)
            if state.n_running:
                next_end = int(lengths[state.running].min())
        if k % _PROGRESS_EVERY == 0:
            state.credit((k - credited_k) * dt_s)
            credited_k = k
    rec.flush()


def _compiled_loop(venv: Any, lanes: list[_Lane], obs: np.ndarray, lengths: np.ndarray,
                   rec: _Recorder, state: _Batch, results: list[list[Outcome | None]],
                   rigs: list[Rig], hz: float) -> None:
    """The batch's lanes, each through the compiled loop
    (:class:`pam_gym.eval.rollout.LaneRollout`) to the end of its rigs' episodes, on
    :func:`lane_threads` threads (each takes the next lane when it is done with one)."""
    todo = [lane for lane in lanes if lane.alive]
    lock = threading.Lock()
    stop = threading.Event()

    def run(lane: _Lane) -> None:
        _run_lane(lane, venv, obs, lengths, rec, state, results, rigs, hz, lock, stop)

    threads = lane_threads(len(todo))
    if threads <= 1:
        for lane in todo:
            run(lane)
        return
    # the lanes' threads queue their progress; the caller's callback runs in this thread
    report, queued = state.report, []
    state.report = queued.append  # called under ``lock`` only

    def forward() -> None:
        with lock:
            seconds, queued[:] = list(queued), []
        for s in seconds:
            report(s)

    pool = ThreadPoolExecutor(threads, thread_name_prefix="pam-eval-lane")
    try:
        running = {pool.submit(run, lane) for lane in todo}
        while running:
            done, running = wait(running, timeout=_FORWARD_S)
            forward()
            for future in done:
                future.result()  # a bug in a lane's thread: raised here
    except BaseException:
        stop.set()  # Ctrl-C or a bug: the other threads stop after their chunk
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)
        state.report = report
        forward()


def lane_threads(n_lanes: int) -> int:
    """Threads for the ``n_lanes`` lanes of a compiled batch: one per lane, at most one
    per core this process may use and numba's thread count (``numba.get_num_threads``;
    set ``NUMBA_NUM_THREADS=1`` for one).

    The lanes are independent (their own envs, controller and trace rows), so which
    thread runs a lane changes no number. Unlike the vector env's parallel step
    (:mod:`pam_gym.threads`), no thread waits for another at every step: a thread that
    shares its core with a busy process slows its own lane only.
    """
    import numba

    from pam_gym.threads import allowed_cores

    return max(1, min(n_lanes, len(allowed_cores()), numba.get_num_threads()))


def _run_lane(lane: _Lane, venv: Any, obs: np.ndarray, lengths: np.ndarray, rec: _Recorder,
              state: _Batch, results: list[list[Outcome | None]], rigs: list[Rig],
              hz: float, lock: threading.Lock, stop: threading.Event) -> None:
    """One lane through the compiled loop, chunk by chunk; its outcomes and progress go
    into the batch's bookkeeping under ``lock``; returns early once ``stop`` is set."""
    dt_s = 1.0 / hz
    envs = np.arange(lane.start, lane.stop)
    try:
        run = rollout.LaneRollout(lane.ctrl.compiled_step(), venv, lane.start, lane.stop,
                                  obs[lane.rows], lengths[lane.rows], rec.block[lane.rows])
    except Exception:  # noqa: BLE001  (its rigs report it through run_episode)
        with lock:
            state.leave(envs)
        return
    lane.ctrl._stepped = True  # its ``last`` internals are those of the last step
    failed = False
    try:
        while run.running and not stop.is_set():
            before = run.k
            run.advance()
            with lock:
                _settle(run, lane, state, results, rigs, rec, hz)
                state.credit_envs(envs, (run.k - before) * dt_s)
    except Exception:  # noqa: BLE001  (the controller's kernel raised: its rigs leave)
        failed = True
    with lock:
        _settle(run, lane, state, results, rigs, rec, hz)
        if failed:
            state.leave(envs)


def _settle(run: rollout.LaneRollout, lane: _Lane, state: _Batch,
            results: list[list[Outcome | None]], rigs: list[Rig], rec: _Recorder,
            hz: float) -> None:
    """The outcomes of the lane's rigs that ended since the last call (as the Python
    loop decides them)."""
    ended = [e for e in np.flatnonzero(run.fate != rollout.RUNNING)
             if state.running[lane.start + e]]
    for e in ended:
        i = lane.start + int(e)
        j, r = state.owner[i]
        fate, k = int(run.fate[e]), int(run.end[e])
        if fate == rollout.FINISHED:
            rec.finished[i] = k
        elif fate == rollout.TERMINATED:
            results[j][r] = EpisodeTerminatedError(terminated_message(
                run.end_time_s(int(e), rec.block[lane.rows])))
        elif fate == rollout.OVERRUN:
            results[j][r] = RuntimeError(overrun_message(rigs[i].experiment, k, hz))
        else:  # BAD_COMMAND, SIM_FAILED: the scalar path decides
            state.leave([i])
            continue
        state.end([i])


def _live(lanes: list[_Lane]) -> list[tuple[_Lane, Any, slice, tuple[int, int]]]:
    """The lanes still acting: (lane, its act_batch, its rows, its action shape)."""
    return [(lane, lane.ctrl.act_batch, lane.rows, (len(lane.rigs), 1)) for lane in lanes
            if lane.alive]


def _act(lane: _Lane, out: Any, actions: np.ndarray, state: _Batch) -> None:
    """A lane's ``act_batch`` gave ``out`` (or raised it) that is not a float array of
    shape (m, 1): write its rows of ``actions`` (n, 1) as far as they are valid; the
    rigs that failed leave the batch (their action is 0 from then on: the env ignores
    what follows), and a lane with no rig left stops acting."""
    rows = lane.rows
    m = len(lane.rigs)
    if isinstance(out, NonFiniteCommandError):
        failed = np.asarray(getattr(out, "rigs", ()), dtype=np.int64).reshape(-1)
        err, out = out, getattr(out, "actions", None)
        if not (_valid(out, m) and failed.size and 0 <= failed.min() and failed.max() < m):
            out = err  # not what the protocol promises: the whole lane leaves
        else:
            state.leave(lane.start + failed)
            out = np.where(np.isnan(out), 0.0, out)
    if _valid(out, m):
        actions[rows] = out.reshape(m, 1)
        if not state.running[rows].any():
            lane.alive = False
    else:  # an exception, or not an action batch: its rigs report it through run_episode
        lane.alive = False
        state.leave(np.arange(lane.start, lane.stop))
        actions[rows] = 0.0


def _step(venv: Any, actions: np.ndarray, state: _Batch) -> tuple:
    """``venv.step(actions)``; a non-finite action (the env refuses it and changes
    nothing) takes its rig out of the batch, as the scalar env would have refused it."""
    try:
        return venv.step(actions)
    except ValueError:
        bad = np.flatnonzero(~np.isfinite(actions[:, 0]))
        if not bad.size:
            raise
        state.leave(bad)
        actions[bad] = 0.0
        return venv.step(actions)


@njit(cache=True)
def _any_of(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether any element of two boolean arrays of one length is True."""
    for i in range(a.shape[0]):
        if a[i] or b[i]:
            return True
    return False


def _valid(out: Any, m: int) -> bool:
    """An action batch the scalar env takes the same way: a float array of m actions."""
    return (isinstance(out, np.ndarray) and out.dtype.kind == "f"
            and out.shape in ((m, 1), (m,)))


@njit(cache=True)
def _flush(chunk: np.ndarray, block: np.ndarray, lengths: np.ndarray, k0: int, m: int
           ) -> None:
    """Copy ``m`` recorded steps (chunk (C, R, n), time-major) into every rig's rows of
    ``block`` (n, R, K + 1) from sample ``k0``, up to the rig's last sample."""
    for i in range(chunk.shape[2]):
        last = min(m, lengths[i] + 1 - k0)
        for r in range(chunk.shape[1]):
            row = block[i, r]
            for t in range(last):
                row[k0 + t] = chunk[t, r, i]


class _Recorder:
    """Every rig's samples in one block (n, R, K + 1) (rows:
    :data:`pam_gym.eval.rollout.RECORD_KEYS`, t, x, x_ref, voltage, pressure, x_dot,
    x_meas as observed, spool_voltage): the Python loop writes each step into a row of a
    small time-major buffer of :data:`_CHUNK` steps, which one compiled loop copies into
    the block when full (rig-major: each rig's rows are contiguous, and so are its
    Trace's arrays); the compiled loop writes the block itself."""

    def __init__(self, lengths: np.ndarray) -> None:
        self.lengths = lengths
        self.block = np.empty((lengths.size, _ROWS, int(lengths.max()) + 1))
        # touch its pages in order now: the flushes write each rig's rows a piece at a
        # time, and faulting the pages in that scattered order costs 10x more
        self.block.fill(0.0)
        self.chunk = np.empty((_CHUNK, _ROWS, lengths.size))
        self.k0 = 0  # sample index of chunk row 0
        self.j = 0  # rows filled
        self.finished: dict[int, int] = {}  # env -> the step it truncated at

    def record(self, info: Mapping[str, np.ndarray], obs: np.ndarray) -> None:
        row = self.chunk[self.j]
        for r, key in enumerate(rollout.RECORD_KEYS):
            row[r] = obs[:, OBS_X_MEAS] if key is None else info[key]
        self.j += 1
        if self.j == _CHUNK:
            self.flush()

    def flush(self) -> None:
        if self.j:
            _flush(self.chunk, self.block, self.lengths, self.k0, self.j)
        self.k0 += self.j
        self.j = 0

    def trace(self, i: int, k: int, label: str, rig: Rig, dt_s: float) -> Trace:
        """Env i's trace, samples 0..k (it truncated after step k); its arrays are
        views of the block (the traces of one batch share it)."""
        b = dict(zip(rollout.RECORD_KEYS, self.block[i, :, :k + 1], strict=True))
        return Trace(label, rig.experiment.id, rig.seed, dt_s, b["t"], b["x"], b["x_ref"],
                     b[None] * OBS_SCALES[OBS_X_MEAS], b["voltage"], b["pressure"],
                     b["x_dot"], b["spool_voltage"])
