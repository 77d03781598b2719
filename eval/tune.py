"""Equal-budget gain tuning of any registered controller: the engine behind ``pam-tune``.

::

    from pam_gym.eval import tune, tune_objective
    ts = tune_objective.training_set("lab", references=16, duration_s=6.0)
    result = tune.tune("pid", ts, trials=150, sampler_seed=0)
    result.gains, result.best.objective_mm

**The search space** (:func:`search_space`) comes from the controller's own gains: every
field of its gains dataclass declared with a range,
``gain(default, unit, ..., tune=(low, high), log=True)``
(:func:`pam_gym.controllers.base.gain`), is searched over that range (log-uniform, or
uniform with ``log=False``); every other gain keeps its default, and a bool (a structural
switch) is searched only when declared with ``tune=(False, True)``. A controller with no
such declaration cannot be tuned (a ``ValueError`` that names the fix).

**The search**: Optuna's TPE sampler, seeded with ``sampler_seed``, minimising the
objective of :mod:`pam_gym.eval.tune_objective` (mean cost over the training set, mm).
The first trial of a new study is the controller's registered defaults, so the search
starts from them and its best is never worse than they are on the training set. Each
trial is ONE call of the batched harness (:func:`pam_gym.eval.batched.run_jobs`): every
rig of the training set in one job. A failed rig costs
:data:`~pam_gym.eval.tune_objective.FAILED_RIG_MM` and never stops the study.

**The budget** is ``trials`` completed trials in the study, however many calls it takes:
a study in an Optuna storage (``storage="sqlite:///tune.db"``) is resumed by calling
:func:`tune` again with the same settings (it runs the trials that are missing;
Ctrl-C marks the running trial failed, and the completed ones stay), and ``jobs`` > 1
runs that many processes on the storage. The study records its controller, training
set and objective (:func:`study_settings`), and a study of other settings is refused.

Determinism: the objective of a set of gains is the same bit for bit on every run (the
harness is); with ``jobs=1`` a new study with the same seed runs the same trials and finds
the same gains. A resumed study continues with a freshly seeded sampler, and parallel
trials depend on their timing, so neither reproduces an uninterrupted sequential run.
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from pam_gym.eval.tune_objective import (
    FAILED_RIG_MM,
    MIN_REST_S,
    POST_JUMP_S,
    REVERSAL_WEIGHT_MM_S,
    WARMUP_S,
    TrainingSet,
    TrialCost,
    score_outcomes,
    training_set,
)

__all__ = ["OBJECTIVE_VERSION", "GainRange", "TuneResult", "costs_by_kind", "evaluate_gains",
           "search_space", "study_settings", "tune"]

OBJECTIVE_VERSION = 1
"""Changes whenever the objective's definition does: a study of another version is
refused, so no study mixes trials scored two ways."""

_COMPLETE = "COMPLETE"


@dataclass(frozen=True)
class GainRange:
    """One searched gain (from its ``gain(..., tune=...)`` declaration).

    :param name: the gain
    :param low: lower bound, in ``unit`` (False for a switch)
    :param high: upper bound (True for a switch)
    :param log: log-uniform (else uniform; a switch is a choice)
    :param unit: its unit
    :param default: its registered default
    """

    name: str
    low: float | bool
    high: float | bool
    log: bool
    unit: str
    default: Any

    @property
    def is_switch(self) -> bool:
        """A bool gain, searched over False and True."""
        return isinstance(self.low, bool)

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: low, high, log (or choices), unit, default."""
        if self.is_switch:
            return {"choices": [False, True], "unit": self.unit, "default": self.default}
        return {"low": self.low, "high": self.high, "log": self.log, "unit": self.unit,
                "default": self.default}


def search_space(controller: str, **make_kwargs: Any) -> dict[str, GainRange]:
    """The searched gains of a registered controller, in the order of its gains dataclass.

    :param controller: a name of ``pam_gym.controllers.available()``
    :param make_kwargs: passed to ``controllers.make`` (rarely needed)
    :raises ValueError: an unknown name, a controller without a gains dataclass, or one
        with no gain declared with a tuning range (the message says how to declare one)
    """
    from pam_gym import controllers

    ctrl = controllers.make(controller, **make_kwargs)
    gains = getattr(ctrl, "gains", None)
    fix = ("declare its gains as a frozen dataclass of pam_gym.controllers.base.gain(default, "
           "unit, ..., tune=(low, high)) fields (docs/tuning.md, 'Search spaces')")
    if gains is None or not dataclasses.is_dataclass(gains):
        raise ValueError(f"controller {controller!r} has no gains dataclass to tune "
                         f"(ctrl.gains); to tune it, {fix}")
    space = {}
    for f in dataclasses.fields(gains):
        bounds = f.metadata.get("tune")
        if bounds is None:
            continue
        space[f.name] = GainRange(f.name, bounds[0], bounds[1], bool(f.metadata.get("log")),
                                  str(f.metadata.get("unit", "")), getattr(gains, f.name))
    if not space:
        raise ValueError(f"controller {controller!r} declares no tuning range for any of "
                         f"its gains ({', '.join(f.name for f in dataclasses.fields(gains))});"
                         f" to tune it, {fix}")
    return space


def evaluate_gains(controller: str, gains: Mapping[str, Any], ts: TrainingSet,
                   batch_size: int | None = None) -> TrialCost:
    """The objective of one set of gains: every rig of the training set in ONE call of
    :func:`pam_gym.eval.batched.run_jobs`, scored by
    :func:`pam_gym.eval.tune_objective.score_outcomes`.

    :param controller: a registered name
    :param gains: overrides for ``controllers.make`` (the rest keep their defaults)
    :param ts: the training set
    :param batch_size: rigs per vector env (None: the harness's default)
    """
    from pam_gym.eval.batched import DEFAULT_BATCH_SIZE, Job, Rig, run_jobs

    rigs = tuple(Rig(c.experiment, c.seed, c.params, c.lab) for c in ts.cases)
    outcomes = run_jobs([Job(controller, rigs, dict(gains))],
                        batch_size=DEFAULT_BATCH_SIZE if batch_size is None else batch_size)[0]
    return score_outcomes(outcomes, ts.cases)


def costs_by_kind(controller: str, gains: Mapping[str, Any], ts: TrainingSet,
                  batch_size: int | None = None) -> dict[str, TrialCost]:
    """The objective of one set of gains per kind of reference (``random_sine``, ...):
    :func:`evaluate_gains` on the rigs of each kind, from the same single harness call."""
    from pam_gym.eval.batched import DEFAULT_BATCH_SIZE, Job, Rig, run_jobs

    rigs = tuple(Rig(c.experiment, c.seed, c.params, c.lab) for c in ts.cases)
    outcomes = run_jobs([Job(controller, rigs, dict(gains))],
                        batch_size=DEFAULT_BATCH_SIZE if batch_size is None else batch_size)[0]
    kinds: dict[str, list[int]] = {}
    for i, case in enumerate(ts.cases):
        kinds.setdefault(case.experiment.title, []).append(i)
    return {kind: score_outcomes([outcomes[i] for i in idx], [ts.cases[i] for i in idx])
            for kind, idx in kinds.items()}


def study_settings(controller: str, ts: TrainingSet,
                   space: Mapping[str, GainRange]) -> dict[str, Any]:
    """What a study records about itself and a rerun must match: the controller, the
    training set's settings, the search space and the objective."""
    return {"controller": controller, "training_set": ts.settings(),
            "search_space": {k: v.as_dict() for k, v in space.items()},
            "objective": objective_definition()}


def objective_definition() -> dict[str, Any]:
    """The objective's constants (docs/tuning.md), for studies and gains files."""
    return {"version": OBJECTIVE_VERSION, "warmup_s": WARMUP_S, "post_jump_s": POST_JUMP_S,
            "min_rest_s": MIN_REST_S, "reversal_weight_mm_s": REVERSAL_WEIGHT_MM_S,
            "failed_rig_mm": FAILED_RIG_MM,
            "definition": "mean over rigs of tracking_mm + ss_mm + reversal_weight_mm_s * "
                          "reversals_per_s (pam_gym.eval.tune_objective)"}


@dataclass(frozen=True)
class TuneResult:
    """What :func:`tune` returns.

    :param controller: the controller
    :param gains: the best trial's gains (the searched ones only; the others are the
        defaults)
    :param best: the best trial's objective and its parts
    :param best_trial: its number in the study
    :param default: the registered defaults' objective (the study's first trial), or None
        if the study has no such trial
    :param completed: completed trials in the study
    :param ran: trials this call completed
    :param space: the search space
    :param settings: :func:`study_settings`
    :param sampler_seed: TPE's seed
    :param study_name: the study's name
    :param wall_s: wall time of this call, s
    """

    controller: str
    gains: dict[str, Any]
    best: TrialCost
    best_trial: int
    default: TrialCost | None
    completed: int
    ran: int
    space: dict[str, GainRange]
    settings: dict[str, Any]
    sampler_seed: int
    study_name: str
    wall_s: float


def _cost_of(trial: Any) -> TrialCost:
    a = trial.user_attrs
    return TrialCost(float(trial.value), a.get("tracking_mm", math.nan),
                     a.get("ss_mm", math.nan), a.get("reversals_per_s", math.nan),
                     int(a.get("failed", 0)), int(a.get("rigs", 0)))


def _completed(study: Any) -> list[Any]:
    import optuna

    return study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))


def _waiting(study: Any) -> bool:
    import optuna

    return bool(study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.WAITING,)))


def _objective(controller: str, ts: TrainingSet, space: Mapping[str, GainRange],
               trials: int, batch_size: int | None) -> Callable[[Any], float]:
    import optuna

    def objective(trial: Any) -> float:
        if len(_completed(trial.study)) >= trials:  # another process finished the budget
            trial.study.stop()
            raise optuna.TrialPruned(f"the study already has {trials} completed trials")
        gains: dict[str, Any] = {}
        for name, r in space.items():
            if r.is_switch:
                gains[name] = trial.suggest_categorical(name, [False, True])
            else:
                gains[name] = trial.suggest_float(name, float(r.low), float(r.high),
                                                  log=r.log)
        cost = evaluate_gains(controller, gains, ts, batch_size)
        for key in ("tracking_mm", "ss_mm", "reversals_per_s"):
            value = getattr(cost, key)
            trial.set_user_attr(key, None if math.isnan(value) else value)
        trial.set_user_attr("failed", cost.failed)
        trial.set_user_attr("rigs", cost.rigs)
        return cost.objective_mm

    return objective


def _open_study(storage: str | None, study_name: str, sampler_seed: int,
                settings: Mapping[str, Any], create: bool) -> Any:
    """Create or load the study; a loaded one must have been made with ``settings``."""
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(seed=sampler_seed)
    if create:
        study = optuna.create_study(storage=storage, study_name=study_name,
                                    sampler=sampler, direction="minimize",
                                    load_if_exists=True)
    else:
        study = optuna.load_study(study_name=study_name, storage=storage, sampler=sampler)
    theirs = study.user_attrs.get("pam_tune")
    if theirs is None:
        if study.trials:
            raise ValueError(f"study {study_name!r} in {storage} has trials but was not "
                             "made by pam-tune; pass another --study-name")
        study.set_user_attr("pam_tune", dict(settings))
    elif theirs != dict(settings):
        diff = [k for k in sorted(set(theirs) | set(settings))
                if theirs.get(k) != settings.get(k)]
        detail = diff[0]
        if diff and diff[0] == "training_set":
            detail = ", ".join(f"{k} {theirs['training_set'].get(k)!r} there, "
                               f"{v!r} here" for k, v in settings["training_set"].items()
                               if theirs["training_set"].get(k) != v)
        elif diff and diff[0] == "controller":
            detail = f"controller {theirs['controller']!r} there, {settings['controller']!r} here"
        raise ValueError(f"study {study_name!r} in {storage} was made with other settings "
                         f"({detail}); rerun with its settings, or pass another --study-name")
    return study


def _worker(storage: str, study_name: str, controller: str, settings: dict[str, Any],
            trials: int, share: int, sampler_seed: int, batch_size: int | None) -> None:
    """One of ``jobs`` processes: ``share`` trials on the shared study."""
    try:
        ts = training_set(**settings["training_set"])
        space = search_space(controller)
        study = _open_study(storage, study_name, sampler_seed, settings, create=False)
        study.optimize(_objective(controller, ts, space, trials, batch_size), n_trials=share)
    except KeyboardInterrupt:
        pass  # the parent reports it; Optuna has marked the running trial failed


def tune(controller: str, ts: TrainingSet, trials: int, *, sampler_seed: int = 0,
         storage: str | None = None, study_name: str | None = None, jobs: int = 1,
         batch_size: int | None = None,
         on_trial: Callable[[int, float, float], None] | None = None) -> TuneResult:
    """Tune ``controller``'s declared gains on ``ts`` until the study has ``trials``
    completed trials (module docs).

    :param controller: a registered name whose gains declare tuning ranges
    :param ts: the training set (:func:`pam_gym.eval.tune_objective.training_set`)
    :param trials: the budget: completed trials in the study, >= 1
    :param sampler_seed: TPE's seed (worker k of ``jobs`` uses ``sampler_seed + k``)
    :param storage: an Optuna storage URL (``sqlite:///tune.db``), or None (in memory,
        gone when the call returns)
    :param study_name: the study's name in ``storage`` (default ``CONTROLLER-FIDELITY``,
        ``-randomized`` with randomised plants)
    :param jobs: processes running trials at once on ``storage`` (needs one), >= 1
    :param batch_size: rigs per vector env (None: the harness's default)
    :param on_trial: called after each completed trial with (completed so far, its
        objective, the best so far), mm
    :raises ValueError: bad arguments, a controller without tuning ranges, or a study
        in ``storage`` made with other settings
    :raises KeyboardInterrupt: Ctrl-C (the completed trials stay in the storage)
    """
    for name, value, low in (("trials", trials, 1), ("jobs", jobs, 1),
                             ("sampler_seed", sampler_seed, 0)):
        if isinstance(value, bool) or not isinstance(value, int) or value < low:
            raise ValueError(f"{name} = {value!r} must be an integer >= {low}")
    if jobs > 1 and storage is None:
        raise ValueError(f"jobs = {jobs} needs a storage the processes share, e.g. "
                         "storage='sqlite:///tune.db'")
    if jobs > 1 and ts.fidelity not in _fidelity_names():
        raise ValueError(f"jobs = {jobs} needs a named fidelity ({', '.join(_fidelity_names())})"
                         ", which the worker processes rebuild the training set from")
    start = time.perf_counter()
    space = search_space(controller)
    settings = study_settings(controller, ts, space)
    name = study_name or default_study_name(controller, ts)
    study = _open_study(storage, name, sampler_seed, settings, create=True)
    if not study.trials:
        study.enqueue_trial({k: r.default for k, r in space.items()},
                            user_attrs={"start": "registered defaults"})
    before = len(_completed(study))
    remaining = max(0, trials - before)
    reporter = _Reporter(on_trial)
    reporter.catch_up(study)
    objective = _objective(controller, ts, space, trials, batch_size)
    if remaining and jobs > 1 and _waiting(study):
        # the enqueued defaults run here first: two processes popping one waiting trial
        # of a SQLite storage at once may both run it (Optuna then refuses the second)
        study.optimize(objective, n_trials=1, callbacks=[lambda s, t: reporter.catch_up(s)])
        remaining = max(0, trials - len(_completed(study)))
    if remaining and jobs == 1:
        study.optimize(objective, n_trials=remaining,
                       callbacks=[lambda s, t: reporter.catch_up(s)])
    elif remaining:
        _run_parallel(storage, name, controller, settings, trials, remaining,  # type: ignore[arg-type]
                      jobs, sampler_seed, batch_size, lambda: reporter.catch_up(study))
    done = _completed(study)
    if not done:
        raise RuntimeError(f"study {name!r} has no completed trial")
    best = min(done, key=lambda t: (t.value, t.number))
    first = [t for t in done if t.user_attrs.get("start") == "registered defaults"]
    return TuneResult(controller, dict(best.params), _cost_of(best), best.number,
                      _cost_of(first[0]) if first else None, len(done),
                      len(done) - before, space, settings, sampler_seed, name,
                      time.perf_counter() - start)


def default_study_name(controller: str, ts: TrainingSet) -> str:
    """``CONTROLLER-FIDELITY`` (``-randomized`` with randomised plants)."""
    return f"{controller}-{ts.fidelity}" + ("-randomized" if ts.randomize else "")


def _fidelity_names() -> tuple[str, ...]:
    from pam_gym.lab import FIDELITIES

    return tuple(FIDELITIES)


class _Reporter:
    """Calls ``on_trial`` once per newly completed trial, in trial order."""

    def __init__(self, on_trial: Callable[[int, float, float], None] | None) -> None:
        self.on_trial = on_trial
        self.seen: set[int] = set()
        self.best = math.inf

    def catch_up(self, study: Any) -> None:
        for t in sorted(_completed(study), key=lambda t: t.number):
            if t.number in self.seen:
                continue
            self.seen.add(t.number)
            self.best = min(self.best, float(t.value))
            if self.on_trial is not None:
                self.on_trial(len(self.seen), float(t.value), self.best)


def _run_parallel(storage: str, name: str, controller: str, settings: dict[str, Any],
                  trials: int, remaining: int, jobs: int, sampler_seed: int,
                  batch_size: int | None, poll: Callable[[], None]) -> None:
    """``jobs`` spawned processes share the remaining trials; ``poll`` reports progress."""
    ctx = multiprocessing.get_context("spawn")
    shares = [remaining // jobs + (1 if k < remaining % jobs else 0) for k in range(jobs)]
    procs = [ctx.Process(target=_worker, args=(storage, name, controller, settings, trials,
                                               share, sampler_seed + k, batch_size),
                         name=f"pam-tune-{k}", daemon=True)
             for k, share in enumerate(shares) if share]
    for p in procs:
        p.start()
    try:
        while any(p.is_alive() for p in procs):
            for p in procs:
                p.join(timeout=0.5)
            poll()
        poll()
    except KeyboardInterrupt:
        for p in procs:  # they had the Ctrl-C too and are finishing their trial's bookkeeping
            p.join(timeout=10.0)
            if p.is_alive():
                p.terminate()
        raise
    failed = [p.name for p in procs if p.exitcode not in (0, None)]
    if failed:
        raise RuntimeError(f"worker process(es) {', '.join(failed)} ended with an error "
                           "(see above); the completed trials are in the storage")
