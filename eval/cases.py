"""One case of a robustness study: one controller on one experiment on one plant.

A :class:`Case` holds everything its result depends on (controller name and overrides,
experiment, plant, rig, sensor-noise seed, control rate), so that it can be run in any
process (:mod:`pam_gym.eval.executors`) and gives the same numbers everywhere.
:func:`run_case` runs and scores it and returns one row of :data:`CASE_COLUMNS`: the
case, its status, the metrics of :func:`pam_gym.eval.suite.score`, the simulated and wall
time, and the plant and rig as :data:`pam_gym.quantities.QUANTITIES` columns.
:func:`run_cases` does the same for a batch of cases, the cases of one controller in one
native vector env (:func:`pam_gym.eval.batched.run_jobs`): each case's row is the one
:func:`run_case` gives it, bit for bit (but ``wall_s``), whatever the batch.

Failures are results. A case ends ``ok``, ``terminated`` (the plant left its physical
range: the env ended the episode, :class:`pam_gym.eval.runner.EpisodeTerminatedError`),
``diverged`` (the integration became non-finite: :class:`pam_gym.errors.SimulationError`)
or ``error`` (any other exception, e.g. in the controller); the one-line message is kept
in the row and the study goes on.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from pam_gym.errors import SimulationError
from pam_gym.eval.envs import env_of, quantities, quantity_values
from pam_gym.eval.experiments import get_experiment
from pam_gym.eval.runner import EpisodeTerminatedError, Trace, run_episode
from pam_gym.eval.suite import METRIC_COLUMNS, _one_line, metric_columns, score
from pam_gym.lab import LabConfig
from pam_gym.params import PAMParams
from pam_gym.quantities import QUANTITIES
from pam_gym.registration import ENV_ID

__all__ = [
    "CASE_COLUMNS",
    "Case",
    "NOMINAL_POINT",
    "STATUSES",
    "case_columns",
    "primary_metric",
    "registered_name",
    "run_case",
    "run_cases",
    "trace_case",
]

NOMINAL_POINT = -1
"""``point`` of a Monte Carlo study's nominal-plant case (the unperturbed reference)."""

STATUSES: tuple[str, ...] = ("ok", "terminated", "diverged", "error")
"""How a case can end (module docs)."""

CASE_COLUMNS: tuple[str, ...] = (
    ("controller", "experiment", "point", "status", "error")
    + METRIC_COLUMNS
    + ("sim_time_s", "wall_s", "noise_seed")
    + tuple(QUANTITIES)
)
"""Columns of a case's row and of ``cases.csv`` (``wall_s`` is the only one that varies
between identical runs); a study on PAM-Joint-v0 has :func:`case_columns` instead."""


def case_columns(env: str = ENV_ID) -> tuple[str, ...]:
    """Columns of a case's row on ``env``: :data:`CASE_COLUMNS` on the rig; on the joint
    its metrics (:data:`pam_gym.eval.suite.JOINT_METRIC_COLUMNS`) and quantities
    (:data:`pam_gym.eval.joint_quantities.JOINT_QUANTITIES`)."""
    return (CASE_COLUMNS[:5] + metric_columns(env) + ("sim_time_s", "wall_s", "noise_seed")
            + tuple(quantities(env)))


@dataclass(frozen=True)
class Case:
    """One controller on one experiment on one plant: a pure function of these fields.

    :param controller: registered controller name, or a policy family's seed label
        ``ppo_rig@3`` (:func:`registered_name`: that shipped seed's model)
    :param experiment: experiment id
    :param point: the plant's index in its study: a Monte Carlo sample (or
        :data:`NOMINAL_POINT`) or a sweep's grid index
    :param params: the plant (a :class:`pam_gym.eval.joint_runner.JointPlant`: the case
        runs on PAM-Joint-v0)
    :param lab: the rig (a ``JointLabConfig`` on the joint)
    :param noise_seed: ``env.reset`` seed (sensor noise)
    :param control_hz: control rate, Hz
    :param overrides: keyword overrides for ``controllers.make``, as sorted pairs
    """

    controller: str
    experiment: str
    point: int
    params: PAMParams
    lab: LabConfig
    noise_seed: int
    control_hz: float = 1000.0
    overrides: tuple[tuple[str, Any], ...] = ()

    @property
    def key(self) -> tuple[str, str, int]:
        """(controller, experiment, point): what identifies the case within a study."""
        return (self.controller, self.experiment, self.point)


def registered_name(label: str) -> str:
    """The registered controller a case's label names: the policy family ``ppo_rig`` for
    the label of one of its shipped seeds, ``ppo_rig@3``
    (:func:`pam_gym.baselines.files.seed_label`; the case's overrides hold the seed's
    ``model_path``), the label itself otherwise."""
    fam, at, seed = label.partition("@")
    if at and seed.isdigit():
        from pam_gym.baselines.families import is_family

        if is_family(fam):
            return fam
    return label


def _spec(label: str, overrides: tuple[tuple[str, Any], ...]) -> Any:
    """What :func:`pam_gym.eval.batched.run_jobs` and
    :func:`pam_gym.eval.runner.run_episode` build a case's controller from: its name, or
    for a seed's label ``ppo_rig@3`` a ``(label, factory)`` pair building
    ``controllers.make("ppo_rig", model_path=<its shipped seed folder>, **overrides)``
    in the process that runs the case."""
    name = registered_name(label)
    if name == label:
        return label
    from functools import partial

    from pam_gym import controllers
    from pam_gym.baselines.files import shipped_seed_folder

    folder = shipped_seed_folder(name, int(label.partition("@")[2]))
    return (label, partial(controllers.make, name, model_path=str(folder), **dict(overrides)))


def primary_metric(experiment: str) -> str:
    """The experiment's headline error: ``max_error_mm``, or ``ss_error_mm`` for the step."""
    return "max_error_mm" if get_experiment(experiment).max_error_from_s is not None \
        else "ss_error_mm"


def trace_case(case: Case) -> Trace:
    """The trace of a case (for figures); raises as the run does."""
    spec = _spec(case.controller, case.overrides)
    return run_episode(spec, case.experiment, case.noise_seed,
                       fidelity=case.lab, params=case.params, control_hz=case.control_hz,
                       controller_overrides=dict(case.overrides) if spec == case.controller
                       else None)


def _status(err: Exception) -> str:
    if isinstance(err, SimulationError):
        return "diverged"
    if isinstance(err, EpisodeTerminatedError):
        return "terminated"
    return "error"


def run_case(case: Case) -> dict[str, Any]:
    """Run and score one case; never raises (a failure is a row with its status).

    :return: a row of :data:`CASE_COLUMNS`
    """
    return run_cases([case])[0]


def run_cases(cases: Sequence[Case], batch_size: int | None = None) -> list[dict[str, Any]]:
    """Run and score a batch of cases; never raises (a failure is a row with its status).

    The cases of one controller (with one set of overrides and one control rate) run
    together (:func:`pam_gym.eval.batched.run_jobs`: one native vector env of up to
    ``batch_size`` rigs, one ``act_batch`` per step; a failing case leaves the batch and
    is run alone, so it is recorded as :func:`run_case` records it). ``wall_s`` of a
    case is the wall time of its group divided by the group's cases.

    :param cases: the cases, any mix
    :param batch_size: rigs per vector env; None: each group of cases in one env (the
        caller chose the batch: :func:`pam_gym.eval.robustness.run_study` hands out
        batches of at most its ``batch_size`` cases)
    :return: one row of :data:`CASE_COLUMNS` per case, in the order of ``cases``
    """
    from pam_gym.eval.batched import Job, Rig, run_jobs

    groups: dict[tuple[str, tuple[tuple[str, Any], ...], float], list[int]] = {}
    for i, case in enumerate(cases):
        groups.setdefault((case.controller, case.overrides, float(case.control_hz)),
                          []).append(i)
    rows: list[dict[str, Any] | None] = [None] * len(cases)
    for (ctrl, overrides, hz), members in groups.items():
        start = time.perf_counter()
        done: dict[int, Trace | Exception] = {}
        rigs = []
        for i in members:
            try:
                rigs.append(Rig(get_experiment(cases[i].experiment),
                                int(cases[i].noise_seed), cases[i].params, cases[i].lab))
            except Exception as err:  # noqa: BLE001  (recorded; the study goes on)
                done[i] = err
        runs = [i for i in members if i not in done]
        try:
            spec = _spec(ctrl, overrides)
        except Exception as err:  # noqa: BLE001  (a seed not shipped here: recorded)
            done.update(dict.fromkeys(runs, err))
            runs = []
        if runs:
            job = (Job(ctrl, tuple(rigs), dict(overrides)) if spec == ctrl
                   else Job(spec, tuple(rigs)))
            outcomes = run_jobs([job], control_hz=hz, batch_size=batch_size or len(runs))[0]
            done.update(zip(runs, outcomes, strict=True))
        wall_s = (time.perf_counter() - start) / len(members)
        for i in members:
            rows[i] = _scored(cases[i], done[i])
            rows[i]["wall_s"] = wall_s
    return rows  # type: ignore[return-value]  (every case has its row)


def _scored(case: Case, outcome: Trace | Exception) -> dict[str, Any]:
    """A case's row (but ``wall_s``) from its trace or its failure."""
    row: dict[str, Any] = {"controller": case.controller, "experiment": case.experiment,
                           "point": int(case.point), "status": "ok", "error": ""}
    row.update(dict.fromkeys(metric_columns(env_of(case.params)), math.nan))
    row["sim_time_s"] = math.nan
    if isinstance(outcome, Exception):
        row["status"], row["error"] = _status(outcome), _one_line(outcome)
    else:
        try:
            row.update(score(outcome, case.experiment, case.params))
            row["sim_time_s"] = outcome.duration_s
        except Exception as err:  # noqa: BLE001  (recorded; the study goes on)
            row["status"], row["error"] = _status(err), _one_line(err)
    row["wall_s"] = math.nan
    row["noise_seed"] = int(case.noise_seed)
    row.update(quantity_values(case.params, case.lab))
    return row
