"""Where a study's cases run: this process, local worker processes, or Ray.

Every executor does one thing: call a picklable, module-level function on each item of a
list and yield ``(index, outcome)`` pairs as they finish (in completion order, not input
order). ``outcome`` is the function's return value, or a :class:`LostCase` when the
machinery (not the function) failed: a worker process died, a Ray task was lost. The
function is expected to catch its own exceptions (:func:`pam_gym.eval.cases.run_case`
does and returns a row with the error), so a :class:`LostCase` always means "not
computed".

=============  ==============================================================================
executor       what runs where
=============  ==============================================================================
``local``      ``workers = 1``: this process, one item after the other (no subprocess;
               tracebacks and debuggers work). ``workers >= 2``:
               ``concurrent.futures.ProcessPoolExecutor`` with that many processes, started
               with the ``spawn`` method (a child forked from a parent that runs threads,
               as numba, tqdm or torch may, can deadlock; spawned workers load the
               compiled kernels from numba's on-disk cache). Workers ignore Ctrl-C
               from their start (the parent cancels what has not started) and exit
               within a second if the parent is killed
``ray``        Ray tasks (``num_cpus=1``, one retry if a worker dies): on a local Ray
               started for the run (``ray.init(num_cpus=workers)``, shut down at the end)
               or, with ``address``, an existing cluster (``ray.init(address=...)``, left
               running). The cluster's nodes need pam-gym installed (the same version) so
               that the tasks can import it. Optional: ``pip install "pam-gym[ray]"``
=============  ==============================================================================

An ``address`` of the form ``HOST:PORT`` or ``ray://HOST:PORT`` is probed when the
executor is made, before anything runs: it must accept a TCP connection and answer the
opening of an HTTP/2 connection (Ray's GCS and Ray Client both speak gRPC, which runs on
HTTP/2), each within :data:`RAY_CONNECT_TIMEOUT_S`. ``ray.init`` itself retries an
address that does not answer for many minutes, so an unreachable or mistyped address
(nothing listening, a firewall that drops the packets, another kind of server) is a
``ValueError`` within seconds instead. Other forms (``auto``, another ``scheme://``) are
Ray's to resolve, and any failure of ``ray.init`` is a ``ValueError`` too.

Work is kept at two items per worker in flight, so results stream back as they finish
and an interrupted run has little queued work to cancel. A function registered at run
time (e.g. a controller registered in a script) exists only in this process: worker
processes and Ray tasks import the packages afresh, so register it in an importable
module or an entry point, or run with one local worker.

Every executor gives the same results for the same items: an item is a pure function of its
inputs (the tests hold the robustness study to that).
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import socket
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

__all__ = [
    "EXECUTORS",
    "Executor",
    "InlineExecutor",
    "LostCase",
    "ProcessExecutor",
    "RAY_CONNECT_TIMEOUT_S",
    "RayExecutor",
    "default_workers",
    "make_executor",
    "probe_ray_address",
    "ray_available",
]

#: Names accepted by :func:`make_executor`.
EXECUTORS: tuple[str, ...] = ("local", "ray")

#: Object store of a local Ray started for a run, bytes: results are small rows, and the
#: machine is shared (Ray's default is 30 % of the RAM).
_RAY_OBJECT_STORE_BYTES = 200 * 1024**2

RAY_CONNECT_TIMEOUT_S = 10.0
"""Seconds a Ray ``address`` gets to accept a connection, and again to answer it (module
docs): at most twice this before an unreachable cluster is an error."""

#: The client's opening of an HTTP/2 connection (RFC 9113 section 3.4): the preface and
#: an empty SETTINGS frame. A server answers with a SETTINGS frame (type 4).
_H2_PREFACE = b"PRI * HTTP/2.0\r\n\r\nSM\r\n\r\n" + b"\x00\x00\x00\x04\x00\x00\x00\x00\x00"
_H2_SETTINGS = 0x04


@dataclass(frozen=True)
class LostCase:
    """An item that was not computed because the executor failed (not the function).

    :param message: one line: what happened (e.g. "a worker process died")
    """

    message: str


def default_workers() -> int:
    """All the cores this process may run on (``os.sched_getaffinity``, else ``cpu_count``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def ray_available() -> bool:
    """True when ``import ray`` works."""
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


class Executor:
    """Base class: ``with make_executor(...) as ex: for i, out in ex.map_unordered(f, xs)``."""

    name = "executor"
    workers = 1

    def map_unordered(self, fn: Callable[[Any], Any],
                      items: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        """Yield ``(index into items, fn(item) or LostCase)`` as each item finishes."""
        raise NotImplementedError

    def close(self) -> None:
        """Release workers (idempotent)."""

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def describe(self) -> str:
        """One line for logs and reports, e.g. ``local, 2 worker processes``."""
        return self.name


class InlineExecutor(Executor):
    """Run every item in this process, in order."""

    name = "inline"

    def map_unordered(self, fn, items):
        for i, item in enumerate(items):
            yield i, fn(item)

    def describe(self) -> str:
        return "local, in this process (1 worker)"


def _exit_with_parent(parent: int) -> None:
    while True:
        time.sleep(1.0)
        if os.getppid() != parent:  # the parent was killed: nobody wants our results
            os._exit(1)


@contextmanager
def _starting_workers() -> Iterator[None]:
    """Hold a Ctrl-C back while this thread may start a worker process.

    In this process it is deferred to the end of the block: a Ctrl-C in the middle of
    handing a spawned child its start-up data leaves the child to die with an
    ``EOFError`` traceback. In the child it is blocked (the mask is inherited) until
    :func:`_worker_init` ignores it, so it cannot raise while the child imports.
    """
    caught: list[int] = []
    old = None
    if threading.current_thread() is threading.main_thread():
        old = signal.signal(signal.SIGINT, lambda signum, frame: caught.append(signum))
    mask = (signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
            if hasattr(signal, "pthread_sigmask") else None)
    try:
        yield
    finally:
        if mask is not None:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        if old is not None:
            signal.signal(signal.SIGINT, old)
            if caught and callable(old):  # Python's default raises KeyboardInterrupt
                old(signal.SIGINT, None)
            elif caught and old == signal.SIG_DFL:
                os.kill(os.getpid(), signal.SIGINT)


def _worker_init() -> None:
    # Ctrl-C goes to the whole process group: let the parent alone decide what stops.
    # Ignoring discards a Ctrl-C pending since the start (_starting_workers); unblock.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    # A parent killed with SIGKILL leaves its workers blocked on the task queue.
    threading.Thread(target=_exit_with_parent, args=(os.getppid(),), daemon=True).start()
    # One core per worker: keep BLAS / torch (RL controllers) from oversubscribing.
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(var, "1")


class ProcessExecutor(Executor):
    """``ProcessPoolExecutor`` over ``workers`` spawned processes.

    :param workers: number of processes (>= 1)
    :param start_method: ``"spawn"`` (default) or ``"forkserver"``
    """

    name = "local"

    def __init__(self, workers: int, start_method: str = "spawn") -> None:
        self.workers = workers
        self.start_method = start_method
        self._pool: ProcessPoolExecutor | None = None

    def _get_pool(self) -> ProcessPoolExecutor:
        if self._pool is None:
            ctx = multiprocessing.get_context(self.start_method)
            self._pool = ProcessPoolExecutor(self.workers, mp_context=ctx,
                                             initializer=_worker_init)
        return self._pool

    def map_unordered(self, fn, items):
        pool = self._get_pool()
        queue = iter(enumerate(items))
        running: dict[Future, int] = {}

        broken: list[tuple[int, LostCase]] = []

        def fill() -> None:
            while len(running) < 2 * self.workers and not broken:
                try:
                    i, item = next(queue)
                except StopIteration:
                    return
                try:
                    with _starting_workers():  # submit may start a worker process
                        running[pool.submit(fn, item)] = i
                except BrokenProcessPool as err:  # no later item is taken: a rerun does them
                    broken.append((i, LostCase(f"BrokenProcessPool: {err}")))

        try:
            fill()
            while running:
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for fut in done:
                    i = running.pop(fut)
                    try:
                        yield i, fut.result()
                    except Exception as err:  # noqa: BLE001  (the pool broke, not fn)
                        yield i, LostCase(f"{type(err).__name__}: {err}".strip())
                fill()
            yield from broken
        finally:
            for fut in running:
                fut.cancel()

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def describe(self) -> str:
        return f"local, {self.workers} worker processes ({self.start_method})"


class RayExecutor(Executor):
    """Ray tasks, on a local Ray started here or on the cluster at ``address``.

    :param workers: CPUs of the local Ray (ignored with ``address``: the cluster's size
        decides)
    :param address: an existing cluster (``"auto"``, ``"ray://host:10001"``, ...), or None
    :raises pam_gym.extras.MissingExtraError: Ray is not installed (an ``ImportError``
        and a ``ValueError``; the message is the install command)
    """

    name = "ray"

    def __init__(self, workers: int, address: str | None = None) -> None:
        if not ray_available():
            from pam_gym.extras import missing_extra_error

            raise missing_extra_error("ray", "--executor ray")
        if address:
            probe_ray_address(address)
        self.workers = workers
        self.address = address
        self._started = False
        self._ray: Any = None

    def _init(self) -> Any:
        if self._ray is not None:
            return self._ray
        import ray

        if not ray.is_initialized():
            try:
                if self.address:
                    ray.init(address=self.address, logging_level=logging.WARNING)
                else:
                    ray.init(num_cpus=self.workers, include_dashboard=False,
                             object_store_memory=_RAY_OBJECT_STORE_BYTES,
                             logging_level=logging.WARNING)
                    self._started = True
            except Exception as err:  # noqa: BLE001  (ConnectionError, RuntimeError, ...)
                where = (f"the Ray cluster at --address {self.address}" if self.address
                         else "a local Ray")
                text = " ".join(str(err).split())[:300]
                raise ValueError(f"--executor ray: cannot start or reach {where}: "
                                 f"{type(err).__name__}: {text}") from None
        self._ray = ray
        return ray

    def map_unordered(self, fn, items):
        ray = self._init()
        remote = ray.remote(num_cpus=1, max_retries=1)(fn)
        limit = 2 * max(1, int(ray.cluster_resources().get("CPU", self.workers)))
        queue = iter(enumerate(items))
        running: dict[Any, int] = {}

        def fill() -> None:
            while len(running) < limit:
                try:
                    i, item = next(queue)
                except StopIteration:
                    return
                running[remote.remote(item)] = i

        try:
            fill()
            while running:
                done, _ = ray.wait(list(running), num_returns=1)
                for ref in done:
                    i = running.pop(ref)
                    try:
                        yield i, ray.get(ref)
                    except Exception as err:  # noqa: BLE001  (a lost task, not fn)
                        text = " ".join(str(err).split())[:300]
                        yield i, LostCase(f"{type(err).__name__}: {text}")
                fill()
        finally:
            for ref in running:
                try:
                    ray.cancel(ref, force=True)
                except Exception:  # noqa: BLE001, S110  (best effort on the way out)
                    pass

    def close(self) -> None:
        if self._ray is not None and self._started:
            self._ray.shutdown()
        self._ray = None
        self._started = False

    def describe(self) -> str:
        where = f"cluster at {self.address}" if self.address else f"local Ray, {self.workers} CPUs"
        return f"ray, {where}"


def probe_ray_address(address: str, timeout_s: float | None = None) -> None:
    """Check that a Ray ``HOST:PORT`` or ``ray://HOST:PORT`` address answers (module docs);
    other forms (``auto``, another scheme) pass unchecked.

    :param timeout_s: for the connection, and again for the answer (default
        :data:`RAY_CONNECT_TIMEOUT_S`)
    :raises ValueError: nothing answers there, or not as HTTP/2; the message names the
        address and what to do
    """
    timeout = RAY_CONNECT_TIMEOUT_S if timeout_s is None else timeout_s
    text = address.strip()
    scheme, sep, rest = text.partition("://")
    if not sep:
        scheme, rest = "", text
    elif scheme != "ray":
        return  # another client protocol (a Ray plugin's): Ray's to resolve
    host, colon, port_text = rest.rpartition(":")
    if not colon or not port_text.isdigit():
        if scheme:
            raise ValueError(f"--address {address}: a ray:// address needs a port "
                             "(ray://HOST:10001)")
        return  # "auto", "local", ...: Ray resolves them and says if it cannot
    port = int(port_text)
    host = host.strip("[]") or "127.0.0.1"
    fix = ("start the cluster there (ray start --head) or fix --address; without "
           "--address a local Ray is started for the run")
    if not 0 < port < 65536:
        raise ValueError(f"--address {address}: port {port} is not in 1 .. 65535")
    try:
        conn = socket.create_connection((host, port), timeout=timeout)
    except OSError as err:
        why = (f"no answer within {timeout:g} s" if isinstance(err, TimeoutError)
               else err.strerror or str(err))
        raise ValueError(f"--address {address}: cannot connect to {host}:{port} ({why}); "
                         f"{fix}") from None
    head: bytes | None = b""
    with conn:
        try:
            conn.settimeout(timeout)
            conn.sendall(_H2_PREFACE)
            while len(head) < 9:
                chunk = conn.recv(9 - len(head))
                if not chunk:
                    break
                head += chunk
        except TimeoutError:
            head = None
        except OSError:
            pass  # reset: whatever arrived decides
    if head is None or len(head) < 9 or head[3] != _H2_SETTINGS:
        what = (f"it did not answer within {timeout:g} s" if head is None
                else "it answered, but not as HTTP/2")
        raise ValueError(f"--address {address}: {host}:{port} accepts connections but is "
                         f"not a Ray cluster ({what}; Ray speaks gRPC); {fix}")


def make_executor(executor: str = "local", workers: int | None = None,
                  address: str | None = None) -> Executor:
    """An executor by name (see the module table).

    :param executor: ``"local"`` or ``"ray"``
    :param workers: processes / CPUs (>= 1); None: :func:`default_workers`
    :param address: Ray cluster address (``executor="ray"`` only)
    :raises ValueError: an unknown name, workers < 1, an address without Ray, Ray missing,
        or an address that does not answer (:func:`probe_ray_address`)
    """
    if executor not in EXECUTORS:
        raise ValueError(f"unknown executor {executor!r}; valid: {', '.join(EXECUTORS)}")
    if workers is None:
        workers = default_workers()
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(
            f"workers = {workers!r} must be an integer >= 1 (default: all "
            f"{default_workers()} cores)"
        )
    if address and executor != "ray":
        raise ValueError(f"address {address!r} is for --executor ray; drop it or add "
                         "--executor ray")
    if executor == "ray":
        return RayExecutor(workers, address)
    return InlineExecutor() if workers == 1 else ProcessExecutor(workers)
