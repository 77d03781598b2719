"""Robustness: how each controller holds up when the muscle is not the one it was tuned for.

A robustness study runs every controller on every experiment on a set of perturbed
plants, and :func:`run_study` is what runs one::

    from pam_gym.eval.robustness import run_study
    from pam_gym.eval.studies import monte_carlo, sweep

    result = run_study(monte_carlo(["pismc", "pid"], 50), "study/", workers=2)
    result.frame                     # one row per case (pam_gym.eval.cases.CASE_COLUMNS)
    run_study(sweep(["pismc"], "payload_kg=0.45:3.0:12"), "sweep/")

The command line is ``pam-eval --robustness N`` / ``--sweep NAME=LO:HI:N``
(:mod:`pam_gym.eval.robustness_cli`). The work is split by job:

- :mod:`pam_gym.quantities`: the quantities a study varies, by name and unit
- :mod:`pam_gym.eval.studies`: what a study computes (its plants; the Monte Carlo
  distribution and seeds)
- :mod:`pam_gym.eval.cases`: one case, run and scored; failures are results
- :mod:`pam_gym.eval.executors`: where the cases run (this process, worker processes, Ray)
- :mod:`pam_gym.eval.study_folder`: ``study.json`` and ``cases.jsonl`` (resuming)
- this module: running a study into its folder
- :mod:`pam_gym.eval.study_summary`: statistics; :mod:`pam_gym.eval.robustness_report`
  and :mod:`pam_gym.eval.robustness_plots`: ``cases.csv``, ``summary.csv``,
  ``report.md`` and the figures

A run computes the cases its folder does not hold yet in batches: the executor runs
each batch (cases of one controller on one experiment, up to ``batch_size`` plants:
:data:`pam_gym.eval.batched.DEFAULT_BATCH_SIZE` by default, fewer when that leaves a
worker without two batches) in one native vector env
(:func:`pam_gym.eval.cases.run_cases`), and each case's row is the one
:func:`pam_gym.eval.cases.run_case` gives it alone, so the results do not depend on the
batch size, the executor or the number of workers. The run appends the cases of a batch
to ``cases.jsonl`` as it finishes (any order: the executor streams them), and returns
the study's finished cases sorted by experiment, controller and point. Stopped by
Ctrl-C, by ``max_cases`` or by a lost worker, it keeps the batches that finished (a
batch in flight is computed again); the same call again computes only the rest.
Every executor gives the same numbers (a case is a pure function of its fields).

A case that ended in ``error`` (an exception that is not a plant failure: a controller
bug, a missing file) is computed again by the next run, since its cause may have been
fixed; ``terminated`` and ``diverged`` cases are results of the plant and are kept. The
cases are generated as the executor asks for them (:meth:`pam_gym.eval.studies.Study.cases`
is a generator), so a run holds the finished cases and the batches being filled (one
per controller x experiment) or in flight (two per worker), not a list of the whole
study. The run holds its folder as the one writer
(:func:`pam_gym.eval.folder_owner.own_folder`): a second run into the same folder is
refused while the first one lives.
"""

from __future__ import annotations

import itertools
import math
import os
import time
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pam_gym.eval.cases import Case, run_cases
from pam_gym.eval.folder_owner import own_folder
from pam_gym.eval.studies import Study
from pam_gym.eval.study_folder import CASES_FILE, append_case, open_study_folder

__all__ = ["StudyResult", "run_study"]


@dataclass
class StudyResult:
    """What :func:`run_study` returns.

    :param study: the study
    :param frame: the finished cases of the study, columns
        :attr:`pam_gym.eval.studies.Study.case_columns`, sorted
    :param out: the study's folder
    :param n_total: cases the study has
    :param n_computed: cases computed by this run
    :param n_reused: cases found finished in the folder
    :param n_retried: cases found ended in ``error`` and computed again (this run's
        ``max_cases`` permitting; counted in ``n_computed`` once computed)
    :param lost: ``(key, message)`` of cases the executor lost (not recorded: a rerun
        computes them)
    :param wall_s: wall-clock time of this run's computing, s
    :param sim_s: simulated time of the cases this run computed, s
    :param interrupted: stopped by Ctrl-C
    :param executor: the executor's one-line description
    """

    study: Study
    frame: pd.DataFrame
    out: Path
    n_total: int
    n_computed: int = 0
    n_reused: int = 0
    n_retried: int = 0
    lost: list[tuple[tuple[str, str, int], str]] = field(default_factory=list)
    wall_s: float = 0.0
    sim_s: float = 0.0
    interrupted: bool = False
    executor: str = ""

    @property
    def complete(self) -> bool:
        """Every case of the study is finished."""
        return len(self.frame) == self.n_total

    @property
    def cases_per_s(self) -> float:
        """Cases this run computed per wall-clock second."""
        return self.n_computed / self.wall_s if self.wall_s > 0 else math.nan

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second, all workers together."""
        return self.sim_s / self.wall_s if self.wall_s > 0 else math.nan


def _sorted_frame(rows: Sequence[Mapping[str, Any]], study: Study) -> pd.DataFrame:
    frame = pd.DataFrame(list(rows), columns=list(study.case_columns))
    if frame.empty:
        return frame
    c_rank = {c: i for i, c in enumerate(study.controllers)}
    e_rank = {e: i for i, e in enumerate(study.experiments)}
    order = np.lexsort((frame["point"].to_numpy(),
                        frame["controller"].map(c_rank).to_numpy(),
                        frame["experiment"].map(e_rank).to_numpy()))
    frame = frame.iloc[order].reset_index(drop=True)
    frame["point"] = frame["point"].astype("int64")
    frame["noise_seed"] = frame["noise_seed"].astype("int64")
    frame["error"] = frame["error"].fillna("")
    return frame


def run_study(
    study: Study,
    out: str | os.PathLike[str],
    *,
    executor: Any = "local",
    workers: int | None = None,
    address: str | None = None,
    max_cases: int | None = None,
    progress: bool | None = None,
    on_case: Callable[[dict[str, Any]], None] | None = None,
    on_warning: Callable[[str], None] | None = None,
    on_info: Callable[[str], None] | None = None,
    batch_size: int | None = None,
) -> StudyResult:
    """Run the study's missing cases into ``out`` (module docs).

    :param study: from :func:`pam_gym.eval.studies.monte_carlo` or
        :func:`pam_gym.eval.studies.sweep`
    :param out: the study's folder (created; :mod:`pam_gym.eval.study_folder`)
    :param executor: ``"local"``, ``"ray"`` (:mod:`pam_gym.eval.executors`) or an open
        :class:`pam_gym.eval.executors.Executor` (left open; ``workers`` and ``address`` unused)
    :param workers: processes / Ray CPUs; None all cores; 1 with ``local``: this process
    :param address: a Ray cluster's address
    :param max_cases: compute at most this many missing cases, then stop (a budget)
    :param progress: tqdm bar on stderr; None: only on a terminal
    :param on_case: called with each finished row, in completion order
    :param on_warning: called with a one-line warning (the code changed since the study
        began; lines of ``cases.jsonl`` that are not cases); default ``warnings.warn``
    :param on_info: called with one-line notes before computing, once the folder is
        checked: what runs where (``Monte Carlo, 50 sampled plants + nominal; ...: 153
        cases into study/ (local, 2 worker processes (spawn))``), and ``recomputing 2
        failed cases ...``; default: none
    :param batch_size: the most cases in a batch (None:
        :data:`pam_gym.eval.batched.DEFAULT_BATCH_SIZE`); the results do not depend on it
    :raises ValueError: bad executor settings, Ray missing, or ``out`` holding another study,
        an evaluation, or being written by another process
    """
    from pam_gym.eval.batched import DEFAULT_BATCH_SIZE, check_batch_size
    from pam_gym.eval.executors import Executor, make_executor

    size = check_batch_size(DEFAULT_BATCH_SIZE if batch_size is None else batch_size)
    if max_cases is not None and (isinstance(max_cases, bool) or not isinstance(
            max_cases, (int, np.integer)) or max_cases < 1):
        raise ValueError(f"max_cases = {max_cases!r} must be an integer >= 1")
    own = not isinstance(executor, Executor)
    ex = make_executor(executor, workers, address) if own else executor  # fails early
    out = Path(out)
    warn = on_warning or (lambda m: warnings.warn(m, RuntimeWarning, stacklevel=3))
    try:
        with own_folder(out, "study"):
            return _run(study, out, ex, max_cases, progress, on_case, warn, on_info, size)
    finally:
        if own:
            ex.close()


def _batches(cases: Iterator[Case], size: int) -> Iterator[tuple[Case, ...]]:
    """The cases in batches of one controller on one experiment, at most ``size`` each,
    as they fill (a generator: the cases held are those of unfilled batches)."""
    filling: dict[tuple[str, str], list[Case]] = {}
    for case in cases:
        batch = filling.setdefault((case.controller, case.experiment), [])
        batch.append(case)
        if len(batch) == size:
            yield tuple(filling.pop((case.controller, case.experiment)))
    for batch in filling.values():
        yield tuple(batch)


def _run(study: Study, out: Path, ex: Any, max_cases: int | None, progress: bool | None,
         on_case: Callable[[dict[str, Any]], None] | None, warn: Callable[[str], None],
         on_info: Callable[[str], None] | None, batch_size: int) -> StudyResult:
    from tqdm.auto import tqdm

    from pam_gym.eval.executors import LostCase

    done = open_study_folder(study, out, warn)
    rows = [r for key, r in done.items() if study.has_case(key)]
    failed = [r for r in rows if r["status"] == "error"]
    rows = [r for r in rows if r["status"] != "error"]
    keep = {(r["controller"], r["experiment"], r["point"]) for r in rows}
    n_todo = study.n_cases - len(keep)
    if max_cases is not None:
        n_todo = min(n_todo, max_cases)
    result = StudyResult(study, pd.DataFrame(columns=list(study.case_columns)), out,
                         study.n_cases,
                         n_reused=len(rows), n_retried=len(failed), executor=ex.describe())
    if on_info is not None:
        on_info(f"{study.describe()}: {study.n_cases} cases into {out}/ ({ex.describe()})")
    if failed and on_info is not None:
        on_info(f"recomputing {len(failed)} failed case{'s' if len(failed) > 1 else ''} "
                f"(status error, e.g. {failed[0]['controller']} on "
                f"{failed[0]['experiment']}: {failed[0]['error'][:120]})")
    todo: Iterator[Case] = study.cases(skip=keep)
    if max_cases is not None:
        todo = itertools.islice(todo, max_cases)
    # every worker gets at least two batches, where the study is big enough for that
    size = max(1, min(batch_size, math.ceil(n_todo / (2 * max(1, ex.workers)))))
    in_flight: dict[int, list[tuple[str, str, int]]] = {}  # what the executor took

    def handed_out() -> Iterator[tuple[Case, ...]]:
        for i, batch in enumerate(_batches(todo, size)):
            in_flight[i] = [case.key for case in batch]
            yield batch

    bar = tqdm(total=n_todo, unit="case", disable=(None if progress is None
               else not progress), leave=False, dynamic_ncols=True)
    n_failed = 0
    start = time.perf_counter()
    try:
        with open(out / CASES_FILE, "a", encoding="utf-8") as fh:
            for i, outcome in ex.map_unordered(run_cases, handed_out()):
                keys = in_flight.pop(i)
                if isinstance(outcome, LostCase):
                    result.lost += [(key, outcome.message) for key in keys]
                    bar.update(len(keys))
                    continue
                for row in outcome:
                    append_case(fh, row)
                    rows.append(row)
                    result.n_computed += 1
                    if math.isfinite(row["sim_time_s"]):
                        result.sim_s += row["sim_time_s"]
                    n_failed += row["status"] != "ok"
                    if on_case is not None:
                        on_case(row)
                bar.update(len(keys))
                bar.set_postfix_str(f"{n_failed} failed", refresh=False)
    except KeyboardInterrupt:
        result.interrupted = True
    finally:
        bar.close()
    result.wall_s = time.perf_counter() - start
    # an error case this run did not get to stays a (failed) result until it is computed
    computed = {(r["controller"], r["experiment"], r["point"]) for r in rows}
    rows += [r for r in failed if (r["controller"], r["experiment"], r["point"])
             not in computed]
    result.frame = _sorted_frame(rows, study)
    return result
