"""Where an env-step of the native vector env goes: ``python -m pam_gym.step_cost``.

Steps the env ``pam-bench`` times (``PAM-Track-v0``'s native vector env, 4096 envs by
default, the constant action 0.1, one thread) and times each part of its step on
copies of the env's own arrays, so that every part runs on the states, references and
plants the real step sees:

- ``env.step``: :meth:`pam_gym.vector_env.PAMTrackVectorEnv.step`, everything;
- ``kernel``: the compiled step alone (:func:`pam_gym.kernel.step_batch` on one thread);
- ``begin``: phase 1, :func:`pam_gym.kernel._begin_step` (action clip, valve command);
- ``integrate``: phase 2, :func:`pam_gym.kernel._integrate` (the RK4, in blocks);
- ``rhs x8``: the right-hand side :func:`pam_gym.dynamics.derivative` evaluated eight
  times per env (what one period's two RK4 sub-steps evaluate), nothing around it;
- ``pow x8``: the eight powers ``r ** (1 / gamma)`` of those evaluations alone;
- ``end``: phase 3, :func:`pam_gym.kernel._end_step` (time, reference, sensors,
  observation, reward, status);
- ``reference``: the reference's part of it (:func:`pam_gym.references.next_segment`
  and :func:`pam_gym.references.evaluate_segment`).

Each figure is in nanoseconds per env-step, the median of ``--rounds`` interleaved
rounds, with the cores' worth of CPU other processes used meanwhile. ``python -m
pam_gym.step_cost --callgrind`` runs the same parts under ``valgrind --tool=callgrind``
(it must be installed) and prints the instructions per env-step of each instead: a
count that does not depend on the machine's load. The parts overlap (``kernel`` holds
``begin``, ``integrate`` and ``end``; ``integrate`` holds the RHS; ``end`` the
reference), and what ``env.step`` costs beyond ``kernel`` is its Python.
"""

from __future__ import annotations

import argparse
import ctypes
import glob
import hashlib
import mmap
import os
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from pam_gym._index import GAMMA, PS
from pam_gym.dynamics import derivative
from pam_gym.kernel import (
    _N_SCRATCH,
    LANES,
    NOISE_I,
    RATE,
    SEGMENT,
    STEP,
    U_SPOOL,
    P,
    V,
    X,
    _begin_step,
    _end_step,
    _integrate,
    step_batch,
)
from pam_gym.references import evaluate_segment, next_segment
from pam_gym.vector_env import PAMTrackVectorEnv

__all__ = ["PARTS", "part_timers", "main"]

#: The parts, in the order printed (module docs).
PARTS = ("env.step", "kernel", "begin", "integrate", "rhs x8", "pow x8", "end", "reference")


def _source_stamp() -> str:
    """A hash of the sources the parts may compile in: every module of ``pam_gym``
    loaded at the time (the kernel, the physics and what they import)."""
    digest = hashlib.sha256()
    files = {Path(m.__file__) for name, m in list(sys.modules.items())
             if name.startswith("pam_gym.") and getattr(m, "__file__", None)}
    for path in sorted(files):
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


def _compiled_parts(stamp: str) -> dict[str, Any]:
    """The compiled parts, cached on disk.

    They inline the kernel's phases, and numba's disk cache notices a change of this
    file only, not of the kernel's or the physics': ``stamp`` (:func:`_source_stamp`),
    read by each, is part of numba's cache key, so a change of any of those sources
    compiles them afresh (as :mod:`eval.rollout` does for its loops).
    """

    @njit(cache=True, error_model="numpy", _nrt=False)
    def _part_begin(sims, params, actions):
        stamp  # noqa: B018  (in the cache key: _source_stamp)
        s = 0
        for e in range(sims.shape[0]):
            s += _begin_step(sims[e], params[e], actions[e])
        return s


    @njit(cache=True, error_model="numpy", _nrt=False)
    def _part_integrate(sims, params, w):
        stamp  # noqa: B018
        n = sims.shape[0]
        for b0 in range(0, n, LANES):
            _integrate(sims, params, b0, min(b0 + LANES, n), w)


    @njit(cache=True, error_model="numpy", _nrt=False)
    def _part_rhs(sims, params):
        stamp  # noqa: B018
        # Eight evaluations per env at states that differ, four envs side by side as in
        # _integrate, so the CPU may overlap them as it does there.
        acc = 0.0
        n = sims.shape[0]
        for b0 in range(0, n, LANES):
            for k in range(8):
                for e in range(b0, min(b0 + LANES, n)):
                    s = sims[e]
                    dx, dv, dp = derivative(s[X], s[V] + k * 1e-6, s[P] + k * 10.0, s[U_SPOOL],
                                            params[e])
                    acc += dx + dv + dp
        return acc


    @njit(cache=True, error_model="numpy", _nrt=False)
    def _part_pow(sims, params):
        stamp  # noqa: B018
        acc = 0.0
        n = sims.shape[0]
        for b0 in range(0, n, LANES):
            for k in range(8):
                for e in range(b0, min(b0 + LANES, n)):
                    p = params[e]
                    r = min((sims[e, P] + k * 10.0) / p[PS], 0.995)
                    acc += r ** (1.0 / p[GAMMA])
        return acc


    @njit(cache=True, error_model="numpy", _nrt=False)
    def _part_end(sims, params, breaks, coefs, sines, sizes, noise, obs, actions):
        stamp  # noqa: B018
        s = 0
        for e in range(sims.shape[0]):
            sim = sims[e]
            s += _end_step(sim, params[e], breaks[e][: sizes[e, 0]], coefs[e][: sizes[e, 1]],
                           sines[e][: sizes[e, 2]], noise[e], obs[e], actions[e])
        return s


    @njit(cache=True, error_model="numpy", _nrt=False)
    def _part_reference(sims, breaks, coefs, sines, sizes):
        stamp  # noqa: B018
        acc = 0.0
        for e in range(sims.shape[0]):
            sim = sims[e]
            b = breaks[e][: sizes[e, 0]]
            t = (sim[STEP] + 1.0) / sim[RATE]
            seg = next_segment(b, int(sim[SEGMENT]), t)
            xr, vr, ar, jr = evaluate_segment(b, coefs[e][: sizes[e, 1]], sines[e][: sizes[e, 2]],
                                              seg, t)
            acc += xr + vr + ar + jr
        return acc

    return {"begin": _part_begin, "integrate": _part_integrate, "rhs": _part_rhs,
            "pow": _part_pow, "end": _part_end, "reference": _part_reference}


def part_timers(num_envs: int, seed: int = 0, warmup: int = 300
                ) -> tuple[dict[str, Callable[[], None]], PAMTrackVectorEnv]:
    """One callable per part of :data:`PARTS`, each doing that part once for every env.

    The env is stepped ``warmup`` times first (mid-episode states), and the compiled
    parts run on copies of its arrays (the env itself only in ``env.step``).
    Returns (the callables, the env).
    """
    parts = _compiled_parts(_source_stamp())
    _part_begin, _part_integrate, _part_end = parts["begin"], parts["integrate"], parts["end"]
    env = PAMTrackVectorEnv(num_envs=num_envs, num_threads=1)
    env.reset(seed=seed)
    actions = np.full((num_envs, 1), 0.1, np.float32)
    for _ in range(warmup):
        env.step(actions)
    a = actions[:, 0].astype(np.float64)
    e = env
    base = (e._sims, e._params, e._breaks, e._coefs, e._sines, e._sizes, e._noise)
    sims, params, breaks, coefs, sines, sizes, noise = (x.copy() for x in base)
    obs = np.empty((num_envs, env.single_observation_space.shape[0]), np.float32)
    out = np.empty((8, num_envs))
    done = np.zeros(num_envs, dtype=bool)
    term = np.empty(num_envs, dtype=bool)
    trunc = np.empty(num_envs, dtype=bool)
    status = np.empty(num_envs, dtype=np.int64)
    work = sims.copy()
    scratch = np.empty((_N_SCRATCH, LANES))

    def restore() -> None:
        # The parts run on ``work`` again and again: put back the step count, segment
        # and noise row (so that the time stays mid-episode and the noise in its block);
        # the state itself goes on from where the last call left it.
        _restore(work, sims)

    def kernel() -> None:
        restore()
        done[:] = False
        step_batch(work, params, breaks, coefs, sines, sizes, noise, obs, a, done, out,
                   term, trunc, status, 1)

    def begin() -> None:
        restore()
        _part_begin(work, params, a)

    def integrate() -> None:
        restore()
        _part_begin(work, params, a)  # SUBSTEPS set, as the step has it
        _part_integrate(work, params, scratch)

    def end() -> None:
        restore()
        _part_end(work, params, breaks, coefs, sines, sizes, noise, obs, a)

    timers: dict[str, Callable[[], None]] = {
        "env.step": lambda: env.step(actions),
        "kernel": kernel,
        "begin": begin,
        "integrate": integrate,
        "rhs x8": lambda: parts["rhs"](sims, params),
        "pow x8": lambda: parts["pow"](sims, params),
        "end": end,
        "reference": lambda: parts["reference"](sims, breaks, coefs, sines, sizes),
    }
    for timer in timers.values():
        timer()  # compiled
    return timers, env


@njit(cache=True, _nrt=False)
def _restore(work, sims):
    for e in range(work.shape[0]):
        work[e, STEP] = sims[e, STEP]
        work[e, SEGMENT] = sims[e, SEGMENT]
        work[e, NOISE_I] = 0.0


def _restore_cost(num_envs: int) -> Callable[[], None]:
    """What the parts that run on the copy spend putting it back (subtracted)."""
    from pam_gym.kernel import N_SIM

    src = np.zeros((num_envs, N_SIM))
    dst = np.zeros_like(src)
    _restore(dst, src)
    return lambda: _restore(dst, src)


_COPIES = ("kernel", "begin", "integrate", "end")  # the parts that restore the copy first


def _time(timers: dict[str, Callable[[], None]], rounds: int, min_s: float
          ) -> dict[str, float]:
    """Median wall seconds per call of each timer over ``rounds`` interleaved rounds."""
    values: dict[str, list[float]] = {name: [] for name in timers}
    for _ in range(rounds):
        for name, timer in timers.items():
            reps = 0
            start = time.perf_counter()
            while True:
                timer()
                reps += 1
                elapsed = time.perf_counter() - start
                if elapsed >= min_s:
                    break
            values[name].append(elapsed / reps)
    return {name: statistics.median(v) for name, v in values.items()}


# --- callgrind client requests (valgrind/callgrind.h), without a C compiler ------------
_CG_BASE = (ord("C") << 24) | (ord("T") << 16)
_CG_ZERO_STATS = _CG_BASE + 1
_CG_DUMP_STATS_AT = _CG_BASE + 3
_CG_START_INSTRUMENTATION = _CG_BASE + 4
# valgrind's amd64 client request: rax = &args, the "special instruction" preamble (rdi
# rotated by 3, 13, 61, 51 = twice around), xchg rbx, rbx; the result in rdx. Natively
# the sequence does nothing and returns the default 0.
_CLIENT_REQUEST_AMD64 = bytes.fromhex(
    "4889f8"  # mov rax, rdi (the args array)
    "31d2"  # xor edx, edx (default result 0)
    "48c1c703" "48c1c70d" "48c1c73d" "48c1c733"  # rol rdi, 3 / 13 / 61 / 51
    "4887db"  # xchg rbx, rbx
    "4889d0"  # mov rax, rdx
    "c3"  # ret
)


class _Callgrind:
    """Callgrind's client requests from Python (x86-64 only)."""

    def __init__(self) -> None:
        self._page = mmap.mmap(-1, mmap.PAGESIZE,
                               prot=mmap.PROT_READ | mmap.PROT_WRITE | mmap.PROT_EXEC)
        self._page.write(_CLIENT_REQUEST_AMD64)
        address = ctypes.addressof(ctypes.c_char.from_buffer(self._page))
        self._call = ctypes.CFUNCTYPE(ctypes.c_uint64, ctypes.c_void_p)(address)

    def request(self, code: int, arg: int = 0) -> None:
        args = (ctypes.c_uint64 * 6)(code, arg, 0, 0, 0, 0)
        self._call(ctypes.addressof(args))

    def start(self) -> None:
        self.request(_CG_START_INSTRUMENTATION)

    def zero(self) -> None:
        self.request(_CG_ZERO_STATS)

    def dump(self, label: str) -> None:
        text = ctypes.create_string_buffer(label.encode())
        self.request(_CG_DUMP_STATS_AT, ctypes.addressof(text))


def _child(num_envs: int, reps: int) -> None:
    """Under callgrind: each part ``reps`` times, a dump of the counts after each."""
    print("step_cost: setting up the env (slow under valgrind)", file=sys.stderr, flush=True)
    timers, _ = part_timers(num_envs)
    copy = _restore_cost(num_envs)
    cg = _Callgrind()
    cg.start()
    for name, timer in [*timers.items(), ("restore", copy)]:
        print(f"step_cost: counting {name}", file=sys.stderr, flush=True)
        timer()  # translated by valgrind before the counting starts
        cg.zero()
        for _ in range(reps):
            timer()
        cg.dump(name)


def _read_dumps(prefix: str) -> Iterator[tuple[str, int]]:
    """(label, instructions) of each callgrind dump file ``prefix``.N, in dump order."""
    paths = sorted(glob.glob(prefix + ".[0-9]*"), key=lambda s: int(s.rsplit(".", 1)[1]))
    for path in paths:
        label, total = None, None
        with open(path, encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.startswith("desc: Trigger: Client Request: "):
                    label = line.split(": ", 2)[2].split("Client Request: ", 1)[-1].strip()
                elif line.startswith(("summary:", "totals:")):
                    total = int(line.split()[1])
        if label is not None and total is not None:
            yield label, total


def callgrind_counts(num_envs: int, reps: int) -> dict[str, float]:
    """Instructions per env-step of each part, counted by callgrind (a child process)."""
    with tempfile.TemporaryDirectory() as tmp:
        prefix = os.path.join(tmp, "callgrind.out")
        cmd = ["valgrind", "--tool=callgrind", "--instr-atstart=no",
               f"--callgrind-out-file={prefix}", f"--log-file={prefix}.log",
               sys.executable, "-m", "pam_gym.step_cost", "--child", "--num-envs",
               str(num_envs), "--reps", str(reps)]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        counts = {label: total / (reps * num_envs)
                  for label, total in _read_dumps(prefix)
                  if label in (*PARTS, "restore")}
    copy = counts.pop("restore", 0.0)
    for name in _COPIES:
        if name in counts:
            counts[name] -= copy
    return counts


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m pam_gym.step_cost``: the cost of each part of an env-step."""
    parser = argparse.ArgumentParser(prog="python -m pam_gym.step_cost",
                                     description=main.__doc__)
    parser.add_argument("--num-envs", type=int, default=4096, help="batch size")
    parser.add_argument("--rounds", type=int, default=7, help="interleaved rounds (median)")
    parser.add_argument("--callgrind", action="store_true",
                        help="count instructions under valgrind instead of timing")
    parser.add_argument("--reps", type=int, default=3,
                        help="with --callgrind: calls of each part counted")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    for name in ("num_envs", "rounds", "reps"):
        if getattr(args, name) < 1:
            print(f"--{name.replace('_', '-')} = {getattr(args, name)} must be >= 1",
                  file=sys.stderr)
            return 2
    n = args.num_envs
    if args.child:
        _child(n, args.reps)
        return 0
    if args.callgrind:
        counts = callgrind_counts(n, args.reps)
        print(f"instructions per env-step at {n} envs (callgrind, {args.reps} calls per part)")
        for name in PARTS:
            print(f"  {name:10s} {counts.get(name, float('nan')):8.0f}")
        return 0
    from pam_gym.bench import _cores, _others_meanwhile

    timers, _ = part_timers(n)
    copy = _restore_cost(n)
    with _others_meanwhile() as others:
        times = _time({**timers, "restore": copy}, args.rounds, 0.05)
    print(f"ns per env-step at {n} envs, one thread (median of {args.rounds} rounds); "
          f"other processes used {_cores(others[0])} meanwhile")
    for name in PARTS:
        t = times[name] - (times["restore"] if name in _COPIES else 0.0)
        print(f"  {name:10s} {t / n * 1e9:8.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
