"""What both compiled kernels' batch loops share: the report of an env, the threads' shares.

:mod:`pam_gym.kernel` (``PAM-Track-v0``) and :mod:`pam_gym.joint_kernel`
(``PAM-Joint-v0``) step a batch the same way: envs in blocks of ``LANES``, each block's
plants integrated in lockstep, then each env's report written into the rows of the
batch's ``out`` array and its status bits counted (:func:`report_env`); the blocks are
split into one contiguous share per numba thread (:func:`thread_share`), and
:func:`run_batch` runs the serial or the parallel loop on the thread count asked for.
The status bits the kernels return are defined here once (:data:`TERMINATED` ...
:data:`NEEDS_HANDLING`; each kernel re-exports them). The plant-specific parts (the
phases of a step, the integrator) stay in each kernel.
These helpers touch no floating-point value of the plant: the numbers are those of
each kernel's phases, bit for bit.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numba
import numpy as np
from numba import njit

__all__ = [
    "TERMINATED",
    "TRUNCATED",
    "NOISE_EXHAUSTED",
    "BAD_ACTION",
    "NONFINITE",
    "NEEDS_HANDLING",
    "report_env",
    "thread_share",
    "run_batch",
]

# --- status bits returned by both kernels (one definition for both tasks) -------------
TERMINATED = 1  #: the plant left its physical range
TRUNCATED = 2  #: the reference's end was reached (N_STEPS steps)
NOISE_EXHAUSTED = 4  #: the noise block is used up: refill before the next step
BAD_ACTION = 8  #: the action was NaN or inf; nothing was changed
NONFINITE = 16  #: the integration produced a non-finite state
#: The bits the env must act on before the next step (refill the noise, raise).
NEEDS_HANDLING = NOISE_EXHAUSTED | BAD_ACTION | NONFINITE


@njit(cache=True, inline="always")
def report_env(sim: np.ndarray, st: int, e: int, report_slots: np.ndarray, out: np.ndarray,
               terminated: np.ndarray, truncated: np.ndarray, done: np.ndarray
               ) -> tuple[int, int]:
    """Write env e's report after its step or reset; return (flagged, done) as 0 or 1.

    Column e of ``out`` gets the slots ``report_slots`` of ``sim``; ``terminated``,
    ``truncated`` and ``done`` get its status bits ``st`` (:data:`TERMINATED`,
    :data:`TRUNCATED`); flagged is whether ``st`` has a bit of :data:`NEEDS_HANDLING`.
    """
    for r in range(report_slots.shape[0]):
        out[r, e] = sim[report_slots[r]]
    term = (st & TERMINATED) != 0
    trunc = (st & TRUNCATED) != 0
    terminated[e] = term
    truncated[e] = trunc
    done[e] = term or trunc
    return (1 if st & NEEDS_HANDLING else 0), (1 if term or trunc else 0)


@njit(cache=True, inline="always")
def thread_share(c: int, threads: int, n: int, lanes: int) -> tuple[int, int]:
    """The envs (e0, e1) thread c of ``threads`` steps: a contiguous share of whole blocks
    of ``lanes`` envs out of ``n`` (static: which thread steps which env changes nothing in
    the numbers)."""
    n_blocks = (n + lanes - 1) // lanes
    e0 = min(n, (c * n_blocks // threads) * lanes)
    e1 = min(n, ((c + 1) * n_blocks // threads) * lanes)
    return e0, e1


def run_batch(serial: Callable[..., tuple[int, int]], parallel: Callable[..., tuple[int, int]],
              args: tuple[Any, ...], threads: int, numba_threads: int | None
              ) -> tuple[int, int]:
    """``serial(*args)`` on the calling thread, or ``parallel(threads, *args)`` on ``threads``
    numba threads (numba set to that count for the call if it differs; restored after).

    :param threads: >= 1. :param numba_threads: the calling thread's
        ``numba.get_num_threads()`` if known (None: looked up).
    :return: what the loop returns, (envs flagged, envs done).
    """
    if threads <= 1:
        return serial(*args)
    before = numba.get_num_threads() if numba_threads is None else numba_threads
    if threads == before:  # the calling thread's setting, kept for later calls
        return parallel(threads, *args)
    numba.set_num_threads(threads)
    try:
        return parallel(threads, *args)
    finally:
        numba.set_num_threads(before)
