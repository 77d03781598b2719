"""The compiled episode loop: a controller's numba kernel and the plant's, stepped together.

A batch controller whose law is one numba kernel says so with one method,
``compiled_step()`` (:func:`has_compiled_step`; the built-in classical controllers
have it, :class:`pam_gym.controllers.base.BaseBatchController`). After ``reset_batch(m,
...)`` it returns ``(kernel, args)``: ``kernel(obs, *args, out)`` is one sample of the
law for the rows of ``obs`` ((r, 9) observations, r <= m) into ``out`` ((r, 1) float32
actions, NaN for a non-finite command), reading and writing row i of its per-rig arrays
for row i only, exactly what ``act_batch`` computes; ``args`` are the controller's own
arrays (its state, updated in place, and its constants).

:class:`LaneRollout` runs such a controller on m rigs of a native vector env (a lane of
:mod:`pam_gym.eval.batched`: the envs ``start .. stop - 1``) to the end of their
episodes without going back to Python at every step: one compiled loop takes each step
as the controller kernel on the observation rows of the rigs still running -> the
plant kernel (:func:`pam_gym.kernel._step_range`, the loop :func:`pam_gym.kernel.step_batch`
runs) on those rigs -> the rigs' samples written into the batch's trace block. The
controller and the plant do, per rig, the operations ``act_batch`` and the vector env's
``step`` do, in the same order, so every trace is bit for bit the one the Python loop
(and :func:`pam_gym.eval.runner.run_episode`) gives.

A rig stops being stepped when its episode ends, each at its own length: it truncated
(its trace is complete), terminated, its command was not finite, or its integration
became non-finite (the kernel's NONFINITE status: that rig only, the others' state is
untouched); its fate (:data:`FATES`) and the step it ended at are written in place as
they happen. The rigs are kept longest first by the caller, so the rigs still running
are (nearly) a prefix of the lane and the controller kernel is called on that prefix.
The loop returns to Python every :data:`CHUNK_STEPS` steps (progress, Ctrl-C: Python
handles a ``KeyboardInterrupt`` between chunks) and when a running rig has used up its
noise block (refilled from the rig's own generator, as the vector env's ``step`` does).
An exception from the controller kernel leaves the fates of the rigs that ended before
it in place.

The loop is generic in the controller kernel (numba compiles one specialisation per
kernel). For the built-in kernels it is compiled once and cached on disk
(:data:`_CACHED`), afresh whenever a source of the plant or of the controllers changes
(:func:`_cached_chunks`); for any other kernel it is compiled on first use in each
process (a function passed as an argument keeps numba from caching).
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from pam_gym import kernel as plant
from pam_gym.controllers.pid import _pid_step
from pam_gym.controllers.pismc import _pismc_step
from pam_gym.controllers.smc import _smc_step
from pam_gym.episode import fill_noise
from pam_gym.observation import OBS_X_MEAS

__all__ = ["CHUNK_STEPS", "FATES", "RECORD_KEYS", "LaneRollout", "has_compiled_step"]

#: Steps the compiled loop takes before it returns to Python (at most), so that progress
#: and Ctrl-C come through while a lane runs. It returns more often anyway: whenever a
#: running rig has used up its noise block, every 512 steps.
CHUNK_STEPS = 2048

# A rig's fate (``LaneRollout.fate``), and what the batch does with it.
RUNNING = 0  #: still being stepped
FINISHED = 1  #: truncated at the end of its reference: its trace is complete
TERMINATED = 2  #: the plant left its range (EpisodeTerminatedError)
BAD_COMMAND = 3  #: the controller's command was not finite: the rig runs alone
SIM_FAILED = 4  #: the integration became non-finite (SimulationError): runs alone
OVERRUN = 5  #: reached its length without truncating (the scalar loop's RuntimeError)
#: Name of each fate, by its number.
FATES: tuple[str, ...] = ("running", "finished", "terminated", "bad_command", "sim_failed",
                          "overrun")

#: The rows of a batch's trace block (n, len(RECORD_KEYS), K + 1), the ``info`` key each
#: comes from; None is the observation's ``x_meas`` field (as observed, scaled).
RECORD_KEYS: tuple[str | None, ...] = ("t", "x", "x_ref", "voltage", "pressure", "x_dot",
                                       None, "spool_voltage")
# Row of the kernel's report (``out``) behind each record row; -1: the observation.
_REPORT_ROWS = np.array([-1 if key is None else plant.INFO_KEYS.index(key)
                         for key in RECORD_KEYS], dtype=np.int64)
_T_ROW = RECORD_KEYS.index("t")

# Why a chunk returned.
_CHUNK_END = 0
_NEEDS_NOISE = 1
_ALL_ENDED = 2


def has_compiled_step(ctrl: Any) -> bool:
    """Whether ``ctrl`` offers ``compiled_step()`` (module docs): its rigs can run in the
    compiled loop. Any other batch controller runs in the Python loop."""
    return callable(getattr(ctrl, "compiled_step", None))


@njit(inline="always")
def _chunk(step, args, k, k_stop, state):
    """Steps k + 1 .. at most k_stop of a lane (module docs); returns (k, why)."""
    (sims, params, breaks, coefs, sines, sizes, noise, obs, act, actions, done, out,
     terminated, truncated, status, w, block, lengths, fate, end, report_rows) = state
    hi = obs.shape[0]
    while k < k_stop:
        while hi > 0 and fate[hi - 1] != RUNNING:
            hi -= 1
        if hi == 0:
            return k, _ALL_ENDED
        step(obs[:hi], *args, act[:hi])
        k += 1
        for e in range(hi):
            if fate[e] == RUNNING:
                a = np.float64(act[e, 0])
                if math.isfinite(a):
                    actions[e] = a
                else:
                    fate[e] = BAD_COMMAND
                    end[e] = k
        e = 0
        while e < hi:  # the plant, on each run of consecutive running rigs
            if fate[e] != RUNNING:
                e += 1
                continue
            e1 = e + 1
            while e1 < hi and fate[e1] == RUNNING:
                e1 += 1
            plant._step_range(e, e1, sims, params, breaks, coefs, sines, sizes, noise, obs,
                              actions, done, out, terminated, truncated, status, w)
            e = e1
        why = _CHUNK_END
        for e in range(hi):
            if fate[e] != RUNNING:
                continue
            st = status[e]
            if st & plant.NONFINITE:
                fate[e] = SIM_FAILED
                end[e] = k
                continue
            for r in range(report_rows.shape[0]):  # indexed, not through a view of the row:
                src = report_rows[r]               # a view per rig and step costs its refcount
                block[e, r, k] = np.float64(obs[e, OBS_X_MEAS]) if src < 0 else out[src, e]
            if st & plant.TERMINATED:  # as the scalar loop: termination first
                fate[e] = TERMINATED
                end[e] = k
            elif st & plant.TRUNCATED:
                fate[e] = FINISHED
                end[e] = k
            elif k >= lengths[e]:
                fate[e] = OVERRUN
                end[e] = k
            elif st & plant.NOISE_EXHAUSTED:
                why = _NEEDS_NOISE
        if why == _NEEDS_NOISE:
            return k, why
    return k, _CHUNK_END


@njit(nogil=True)
def _any_chunk(step, args, k, k_stop, state):
    return _chunk(step, args, k, k_stop, state)


def _source_stamp() -> str:
    """A hash of the sources the built-in loops are compiled from: every module of
    ``pam_gym`` (the plant's kernel and what it calls), of ``pam_gym.controllers`` (the
    controller kernels) and this one."""
    digest = hashlib.sha256()
    for folder in (Path(plant.__file__).parent, Path(_pid_step.py_func.__code__.co_filename
                                                        ).parent):
        for path in sorted(folder.glob("*.py")):
            digest.update(path.name.encode() + b"\0" + path.read_bytes())
    digest.update(Path(__file__).read_bytes())
    return digest.hexdigest()


def _cached_chunks(stamp: str) -> dict[Any, Callable[..., tuple[int, int]]]:
    """The loop for each built-in controller kernel, compiled once and cached on disk.

    numba's disk cache notices a change of the file that defines a function but not of
    the files of the functions it calls, and these loops compile in the plant's and the
    controllers' kernels: a cache compiled before those changed would run the old
    physics. ``stamp`` (:func:`_source_stamp`) is read by each loop, which makes it part
    of numba's cache key (numba hashes a closure's variables into it), so a change of
    any of those sources compiles the loops afresh.
    """

    @njit(cache=True, nogil=True)
    def pismc_chunk(args, k, k_stop, state):
        stamp  # noqa: B018  (in the cache key: the docstring)
        return _chunk(_pismc_step, args, k, k_stop, state)

    @njit(cache=True, nogil=True)
    def pid_chunk(args, k, k_stop, state):
        stamp  # noqa: B018
        return _chunk(_pid_step, args, k, k_stop, state)

    @njit(cache=True, nogil=True)
    def smc_chunk(args, k, k_stop, state):
        stamp  # noqa: B018
        return _chunk(_smc_step, args, k, k_stop, state)

    return {_pismc_step: pismc_chunk, _pid_step: pid_chunk, _smc_step: smc_chunk}


#: The loop compiled and cached for each built-in controller kernel.
_CACHED: dict[Any, Callable[..., tuple[int, int]]] = _cached_chunks(_source_stamp())


class LaneRollout:
    """The compiled loop for one controller on the envs ``start .. stop - 1`` of a
    native vector env that has just been reset (module docs).

    :param hook: the controller's ``compiled_step()``, ``(kernel, args)``
    :param venv: the :class:`pam_gym.vector_env.PAMTrackVectorEnv`, reset
    :param start, stop: the lane's envs
    :param obs: the lane's observations after the reset, (m, 9) float32 (copied)
    :param lengths: each of the lane's rigs' length, steps (m,), longest first
    :param block: the lane's rows of the trace block, (m, len(RECORD_KEYS), K + 1),
        written from sample 1 on
    """

    def __init__(self, hook: tuple[Callable[..., int], tuple], venv: Any, start: int,
                 stop: int, obs: np.ndarray, lengths: np.ndarray, block: np.ndarray) -> None:
        kernel, args = hook
        self.args = tuple(args)
        if kernel in _CACHED:
            self._run = _CACHED[kernel]
        else:
            def run(args: tuple, k: int, k_stop: int, state: tuple) -> tuple[int, int]:
                return _any_chunk(kernel, args, k, k_stop, state)
            self._run = run
        m = stop - start
        self.venv = venv
        self.start = start
        #: each rig's fate (:data:`FATES`), written as the rigs end
        self.fate = np.zeros(m, dtype=np.int64)
        #: the step each rig ended at (0 while running)
        self.end = np.zeros(m, dtype=np.int64)
        self.k = 0  #: steps taken
        self._sims, *kernel_arrays = _plant_arrays(venv, start, stop)
        self._state = (self._sims, *kernel_arrays, np.array(obs, dtype=np.float32),
                       np.empty((m, 1), np.float32), np.zeros(m), np.zeros(m, dtype=bool),
                       np.empty((len(plant.REPORT_SLOTS), m)), np.zeros(m, dtype=bool),
                       np.zeros(m, dtype=bool), np.zeros(m, dtype=np.int64),
                       np.empty((plant._N_SCRATCH, plant.LANES)), block,
                       np.ascontiguousarray(lengths, dtype=np.int64), self.fate, self.end,
                       _REPORT_ROWS)

    @property
    def running(self) -> int:
        """Rigs still being stepped."""
        return int(np.count_nonzero(self.fate == RUNNING))

    def advance(self, steps: int | None = None) -> None:
        """Step the running rigs by up to ``steps`` steps (None: :data:`CHUNK_STEPS`;
        fewer when they end, or when one needs its noise block refilled: refilled here,
        before returning)."""
        k_stop = self.k + (CHUNK_STEPS if steps is None else steps)
        k, why = self._run(self.args, self.k, k_stop, self._state)
        self.k = int(k)
        if why == _NEEDS_NOISE:
            _refill_noise(self.venv, self.start, self._sims, self.fate)

    def end_time_s(self, i: int, block: np.ndarray) -> float:
        """Time stamp of rig i's last recorded sample, s (``block``: the lane's rows)."""
        return float(block[i, _T_ROW, self.end[i]])


def _plant_arrays(venv: Any, start: int, stop: int) -> tuple[np.ndarray, ...]:
    """The kernel's per-env arrays of the vector env's envs start .. stop - 1 (views):
    sims, params, breaks, coefs, sines, sizes, noise (the arguments of the kernel's
    step, :func:`pam_gym.kernel.step_batch`, that hold the envs' state and setup)."""
    return tuple(a[start:stop] for a in (venv._sims, venv._params, venv._breaks, venv._coefs,
                                         venv._sines, venv._sizes, venv._noise))


def _refill_noise(venv: Any, start: int, sims: np.ndarray, fate: np.ndarray) -> None:
    """Refill the noise block of every running rig that used its block up, from the
    env's own generator (what the vector env's ``step`` does before the next step)."""
    for e in np.flatnonzero((sims[:, plant.NOISE_I] >= plant.NOISE_BLOCK) & (fate == RUNNING)):
        i = start + int(e)
        fill_noise(venv._rngs[i], venv._noise[i], bool(venv._has_noise[i]))
        sims[e, plant.NOISE_I] = 0.0
