"""How many threads one step of the native vector env uses: only as many as pay.

A parallel step splits the envs evenly between numba's threads and returns when the
slowest share is done, so a thread that has to share its core with another busy process
holds the whole step back (below: up to 200x slower than one thread). And on idle cores
a small batch is done before the threads are. :class:`ThreadPolicy` therefore chooses
the thread count before every step (:meth:`ThreadPolicy.threads_for`):

- one thread (the calling thread, no thread pool at all) below
  :data:`PARALLEL_MIN_ENVS` envs, where waking the pool costs more than it saves;
- otherwise one thread per core that other processes leave idle, measured by
  :class:`IdleCores` over the last :data:`SAMPLE_S` seconds from ``/proc/stat`` (Linux),
  within the cores this process may run on (``os.sched_getaffinity``), numba's thread
  count (``NUMBA_NUM_THREADS``, ``numba.set_num_threads``) and the env's ``num_threads``.

Why not share the cores anyway: numba's OpenMP threads (GNU OpenMP, the ``omp``
threading layer) spin for milliseconds after every parallel loop, so between steps they
stay runnable, and on a core shared with a busy process the spinning thread is
descheduled and the next step waits a whole time slice for it. Measured with
``python -m pam_gym.threads`` and one busy process: 2 threads took 7.7-10.8 ms per step
at 64-4096 envs, 1 thread 0.05-1.0 ms. With ``OMP_WAIT_POLICY=PASSIVE`` the threads
sleep instead and 2 threads ran at 0.81-0.96 of 1 thread's speed under that load, but
on an idle core waking them cost about 90 us per step on this project's (virtual)
machine, so 2 threads were slower than 1 up to 256 envs and only 1.15x faster at 1024
(spinning: 1.24x at 64, 1.61x at 1024). pam-gym therefore leaves OpenMP's default and
keeps a step on one thread while the cores are busy; set ``OMP_WAIT_POLICY=PASSIVE``
yourself where waking threads is cheap and loads come and go faster than
:data:`SAMPLE_S`.

A core counts as idle when other processes use less than :data:`BUSY_CORE_FRACTION` of
it. A load that starts between two measurements shows first as a stalled parallel step:
one more than :data:`STALL_FACTOR` times slower per env than the env's one-thread steps
sends the env back to one thread for :data:`STALL_HOLD_S` (:meth:`ThreadPolicy.record`).
Until the first measurement is complete (the first :data:`SAMPLE_S` seconds after
the first parallel-sized step), and where ``/proc/stat`` does not exist, a step runs on
one thread: never slower than that. The choice changes only how fast a step is, never
its numbers (:func:`pam_gym.kernel.step_batch`).

``python -m pam_gym.threads`` measures serial against parallel steps at a range of batch
sizes on this machine; :data:`PARALLEL_MIN_ENVS` comes from it.
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import threading
import time
from collections.abc import Sequence

import numba
import numpy as np

__all__ = [
    "PARALLEL_MIN_ENVS",
    "SAMPLE_S",
    "BUSY_CORE_FRACTION",
    "REFRESH_S",
    "STALL_FACTOR",
    "STALL_HOLD_S",
    "IdleCores",
    "ThreadPolicy",
    "allowed_cores",
    "compute_ceiling",
    "main",
]

#: Smallest batch that is stepped on more than one thread (when cores are idle): below it
#: waking numba's threads costs more than the split saves. Measured with
#: ``python -m pam_gym.threads`` (the figures: docs/speed.md).
PARALLEL_MIN_ENVS = 64

#: Length of one load measurement, s: the busy time of every core (``/proc/stat``,
#: 1/100 s ticks) less this process's own CPU time, over this window.
SAMPLE_S = 0.25

#: A core another process keeps busy more than this fraction of the time is not idle.
BUSY_CORE_FRACTION = 0.25

#: How long a step's choice of thread count stands before the load is looked up again, s.
REFRESH_S = 0.01

#: A parallel step this many times slower per env than the env's one-thread steps was
#: stalled by a thread without a core (:meth:`ThreadPolicy.record`) ...
STALL_FACTOR = 2.0
#: ... and the env steps on one thread for this long, s: until the load measurement
#: has seen a load that stays, without giving up the threads for a passing one.
STALL_HOLD_S = 0.05


def allowed_cores() -> list[int]:
    """The CPU numbers this process may run on (``os.sched_getaffinity``; else all)."""
    try:
        return sorted(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return list(range(os.cpu_count() or 1))


def _busy_seconds(cores: set[int]) -> float | None:
    """Total non-idle time of ``cores`` since boot, s, from ``/proc/stat``; None if unknown.

    Busy is user + nice + system + irq + softirq + steal (time the hypervisor gave to
    others is not ours to use); idle and iowait are idle.
    """
    try:
        with open("/proc/stat", encoding="ascii") as stat:
            lines = stat.readlines()
    except OSError:
        return None
    ticks = 0
    seen = 0
    for line in lines:
        if not line.startswith("cpu") or line[3] == " ":
            continue
        fields = line.split()
        if int(fields[0][3:]) not in cores:
            continue
        user, nice, system, _idle, _iowait, irq, softirq, steal = map(int, fields[1:9])
        ticks += user + nice + system + irq + softirq + steal
        seen += 1
    if seen == 0:
        return None
    return ticks / os.sysconf("SC_CLK_TCK")


class IdleCores:
    """How many of this process's cores other processes leave idle, measured as it runs.

    :meth:`others` is the CPU time that processes other than this one used per wall
    second (cores' worth) over the last complete window of :data:`SAMPLE_S` seconds:
    the busy time of the allowed cores (``/proc/stat``) minus this process's CPU time
    (``time.process_time``, all its threads, including numba's waiting ones). A new
    window starts when a caller asks after the last one ended, so an idle program
    reads nothing. Busy threads of this process that are not stepping envs count as
    this process's, so they are not seen. Shared by every env of the process and safe
    to call from several threads.
    """

    def __init__(self, window_s: float = SAMPLE_S) -> None:
        self.window_s = window_s
        self.cores = allowed_cores()
        self._lock = threading.Lock()
        self._start: tuple[float, float, float] | None = None
        self._others: float | None = None

    def sample(self) -> tuple[float, float, float] | None:
        """(monotonic time s, busy seconds of the allowed cores, this process's CPU
        seconds) now; None where ``/proc/stat`` cannot be read."""
        busy = _busy_seconds(set(self.cores))
        if busy is None:
            return None
        return time.monotonic(), busy, time.process_time()

    @staticmethod
    def between(start: tuple[float, float, float], end: tuple[float, float, float]) -> float:
        """Cores' worth of CPU that other processes used from one :meth:`sample` to another."""
        wall = end[0] - start[0]
        if wall <= 0.0:
            return 0.0
        return max(0.0, (end[1] - start[1] - (end[2] - start[2])) / wall)

    def others(self) -> float | None:
        """Cores' worth of CPU that other processes used in the last window; None before
        the first window is complete or where ``/proc/stat`` cannot be read."""
        with self._lock:
            now = time.monotonic()
            if self._start is None:
                self._start = self.sample()
            elif now - self._start[0] >= self.window_s:
                end = self.sample()
                if end is not None:
                    self._others = self.between(self._start, end)
                    if now - self._start[0] > 4.0 * self.window_s:
                        self._others = None  # a long pause says nothing about now
                self._start = end
            return self._others

    def idle(self) -> int:
        """Allowed cores that other processes leave idle (0 when unknown)."""
        others = self.others()
        if others is None:
            return 0
        busy = max(0, math.ceil(others - BUSY_CORE_FRACTION))
        return max(0, len(self.cores) - busy)


_IDLE = IdleCores()


class ThreadPolicy:
    """The thread count of each step of one vector env (module docs).

    :param num_threads: None to choose before every step (:meth:`threads_for`), or a
        fixed count: 1 steps in the calling thread, k > 1 always on k threads (at most
        ``numba.config.NUMBA_NUM_THREADS``), whatever the batch size and the load.
    :raises TypeError: ``num_threads`` not an integer or None.
    :raises ValueError: ``num_threads`` < 1 or above ``NUMBA_NUM_THREADS``.
    """

    def __init__(self, num_threads: int | None = None, idle: IdleCores | None = None) -> None:
        if num_threads is not None:
            if isinstance(num_threads, bool) or not isinstance(num_threads, (int, np.integer)):
                raise TypeError(
                    f"num_threads = {num_threads!r} must be an integer >= 1, or None to "
                    "choose the thread count before every step"
                )
            top = numba.config.NUMBA_NUM_THREADS
            if not 1 <= num_threads <= top:
                raise ValueError(
                    f"num_threads = {num_threads} must be between 1 and numba's thread "
                    f"count NUMBA_NUM_THREADS = {top} (raise it with the environment "
                    "variable), or None to choose before every step"
                )
            num_threads = int(num_threads)
        self.num_threads = num_threads
        self._idle = _IDLE if idle is None else idle
        self._until = -math.inf
        self._parallel = 1
        #: Threads used by the last step.
        self.last = 1
        #: numba's thread count for the calling thread (``numba.get_num_threads``), as
        #: last looked up.
        self.numba_threads = 1
        self._serial_s: float | None = None  # one-thread wall time per env-step, s
        self._hold = -math.inf  # one thread until then (a stalled parallel step)

    def timed(self, n_envs: int) -> bool:
        """Whether steps of ``n_envs`` envs should be :meth:`record`-ed (the choice is
        automatic and may be parallel)."""
        return self.num_threads is None and n_envs >= PARALLEL_MIN_ENVS

    def threads_for(self, n_envs: int) -> int:
        """Threads for a step of ``n_envs`` envs now (module docs).

        The load and numba's thread count are looked up at most every
        :data:`REFRESH_S` seconds (:attr:`numba_threads` holds the count), so a step
        pays well under a microsecond for the choice.
        """
        fixed = self.num_threads
        if fixed == 1 or (fixed is None and n_envs < PARALLEL_MIN_ENVS):
            threads = 1  # numba's thread pool is not even started
        else:
            now = time.monotonic()
            if now >= self._until:
                self._until = now + REFRESH_S
                self.numba_threads = numba.get_num_threads()
                if fixed is None:
                    limit = min(self.numba_threads, len(self._idle.cores))
                    self._parallel = max(1, min(limit, self._idle.idle())) if limit > 1 else 1
            if fixed is not None:
                threads = fixed
            else:
                threads = 1 if now < self._hold else self._parallel
        self.last = threads
        return threads

    def record(self, threads: int, n_envs: int, seconds: float) -> None:
        """Tell the policy how long a step of ``n_envs`` envs on ``threads`` threads took.

        One-thread steps keep a running mean of the time per env-step; a parallel step
        more than :data:`STALL_FACTOR` times slower than that was held back by a thread
        without a core (a load that came after the last measurement), and the next
        :data:`STALL_HOLD_S` seconds of steps run on one thread.

        :param seconds: wall time of the step, s.
        """
        per_env = seconds / n_envs
        if threads == 1:
            old = self._serial_s
            self._serial_s = per_env if old is None else 0.9 * old + 0.1 * per_env
        elif self._serial_s is not None and per_env > STALL_FACTOR * self._serial_s:
            self._hold = time.monotonic() + STALL_HOLD_S


# --- the measurement behind PARALLEL_MIN_ENVS -----------------------------------------
def measure(sizes: Sequence[int], rounds: int, threads: int, seconds: float = 0.05
            ) -> list[tuple[int, float, float]]:
    """Median wall seconds per step at each batch size: (n, one thread, ``threads``).

    Two native vector envs of n envs, one on 1 thread and one always on ``threads``,
    step in alternating bursts of about ``seconds``, ``rounds`` times, so both see the
    same machine.
    """
    from pam_gym.vector_env import PAMTrackVectorEnv

    rows = []
    for n in sizes:
        envs = {k: PAMTrackVectorEnv(num_envs=n, num_threads=k) for k in (1, threads)}
        actions = np.full((n, 1), 0.1, np.float32)
        times: dict[int, list[float]] = {k: [] for k in envs}
        for env in envs.values():
            env.reset(seed=0)
            env.step(actions)  # compiled, and the thread pool started
        for _ in range(rounds):
            for k, env in envs.items():
                reps = 0
                start = time.perf_counter()
                while time.perf_counter() - start < seconds:
                    env.step(actions)
                    reps += 1
                times[k].append((time.perf_counter() - start) / reps)
        rows.append((n, statistics.median(times[1]), statistics.median(times[threads])))
        for env in envs.values():
            env.close()
    return rows


@numba.njit(parallel=True, cache=True)
def _powers(shares: int, n: int) -> float:
    # n powers split into ``shares`` chains, each on its own thread: arithmetic only (no
    # array is read or written), the kind of work that dominates an env-step.
    sums = np.zeros(shares)
    for c in numba.prange(shares):
        s = 0.0
        for i in range(n // shares):
            s += (0.6 + (i & 255) * 0.001 + c * 1e-6) ** 0.7142857142857143
        sums[c] = s
    return sums.sum()


def compute_ceiling(threads: int, rounds: int, n: int = 2_000_000) -> tuple[float, float]:
    """Median wall seconds of ``n`` powers on one thread and split over ``threads``
    (interleaved, ``rounds`` times): how much a second thread can give this machine's
    arithmetic at all, with no memory traffic and no env around it."""
    before = numba.get_num_threads()
    times: dict[int, list[float]] = {1: [], threads: []}
    try:
        for k in times:
            numba.set_num_threads(k)
            _powers(k, 1000)  # compiled, the pool started
        for _ in range(rounds):
            for k, values in times.items():
                numba.set_num_threads(k)
                start = time.perf_counter()
                _powers(k, n)
                values.append(time.perf_counter() - start)
    finally:
        numba.set_num_threads(before)
    return statistics.median(times[1]), statistics.median(times[threads])


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m pam_gym.threads``: serial against parallel steps per batch size."""
    parser = argparse.ArgumentParser(prog="python -m pam_gym.threads",
                                     description=main.__doc__)
    parser.add_argument("--sizes", default="8,16,32,64,128,256,1024",
                        help="batch sizes, comma-separated")
    parser.add_argument("--rounds", type=int, default=7, help="interleaved rounds (median)")
    args = parser.parse_args(argv)
    try:
        sizes = [int(s) for s in args.sizes.split(",")]
    except ValueError:
        print(f"--sizes {args.sizes!r}: pass integers separated by commas, e.g. 16,64,256",
              file=sys.stderr)
        return 2
    if not sizes or min(sizes) < 1 or args.rounds < 1:
        print("--sizes must be integers >= 1 and --rounds >= 1", file=sys.stderr)
        return 2
    threads = min(numba.config.NUMBA_NUM_THREADS, len(allowed_cores()))
    if threads < 2:
        print("only one thread is available here (NUMBA_NUM_THREADS or the CPU affinity): "
              "nothing to compare", file=sys.stderr)
        return 2
    before = _IDLE.sample()
    rows = measure(sizes, args.rounds, threads)
    after = _IDLE.sample()
    load = "unknown" if before is None or after is None else (
        f"{IdleCores.between(before, after):.2f} cores")
    wait = os.environ.get("OMP_WAIT_POLICY", "unset")
    print(f"threading layer {numba.threading_layer()} (OMP_WAIT_POLICY {wait}), {threads} "
          f"threads; other processes used {load} meanwhile")
    print(f"{'envs':>6} {'1 thread us':>12} {f'{threads} threads us':>12} {'speed-up':>9}")
    for n, serial, parallel in rows:
        print(f"{n:6d} {serial * 1e6:12.1f} {parallel * 1e6:12.1f} {serial / parallel:9.2f}")
    serial, parallel = compute_ceiling(threads, args.rounds)
    print(f"arithmetic only (powers, no memory traffic): 1 thread {serial * 1e3:.1f} ms, "
          f"{threads} threads {parallel * 1e3:.1f} ms, speed-up {serial / parallel:.2f} "
          "(what a second thread can give at most)")
    print(f"PARALLEL_MIN_ENVS = {PARALLEL_MIN_ENVS}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
