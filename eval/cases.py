"""One case of a robustness study: one controller on one experiment on one plant.

A :class:`Case` holds everything its result depends on (controller name and overrides,
experiment, plant, rig, sensor-noise seed, control rate), so that it can be run in any
process (:mod:`pam_gym.eval.executors`) and gives the same numbers everywhere.
:func:`run_case` runs and scores it and returns one row of :data:`CASE_COLUMNS`: the
case, its status, the metrics of :func:`pam_gym.eval.suite.score`, the simulated and wall
time, and the plant and rig as :data:`pam_gym.quantities.QUANTITIES` columns.

Failures are results. A case ends ``ok``, ``terminated`` (the plant left its physical
range: the env ended the episode, :class:`pam_gym.eval.runner.EpisodeTerminatedError`),
``diverged`` (the integration became non-finite: :class:`pam_gym.errors.SimulationError`)
or ``error`` (any other exception, e.g. in the controller); the one-line message is kept
in the row and the study goes on.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

from pam_gym.errors import SimulationError
from pam_gym.eval.experiments import get_experiment
from pam_gym.eval.runner import EpisodeTerminatedError, Trace, run_episode
from pam_gym.eval.suite import METRIC_COLUMNS, _one_line, score
from pam_gym.lab import LabConfig
from pam_gym.params import PAMParams
from pam_gym.quantities import QUANTITIES, quantity_values

__all__ = [
    "CASE_COLUMNS",
    "Case",
    "NOMINAL_POINT",
    "STATUSES",
    "primary_metric",
    "run_case",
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
between identical runs)."""


@dataclass(frozen=True)
class Case:
    """One controller on one experiment on one plant: a pure function of these fields.

    :param controller: registered controller name
    :param experiment: experiment id
    :param point: the plant's index in its study: a Monte Carlo sample (or
        :data:`NOMINAL_POINT`) or a sweep's grid index
    :param params: the plant
    :param lab: the rig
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


def primary_metric(experiment: str) -> str:
    """The experiment's headline error: ``max_error_mm``, or ``ss_error_mm`` for the step."""
    return "max_error_mm" if get_experiment(experiment).max_error_from_s is not None \
        else "ss_error_mm"


def trace_case(case: Case) -> Trace:
    """The trace of a case (for figures); raises as the run does."""
    return run_episode(case.controller, case.experiment, case.noise_seed,
                       fidelity=case.lab, params=case.params, control_hz=case.control_hz,
                       controller_overrides=dict(case.overrides))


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
    start = time.perf_counter()
    row: dict[str, Any] = {"controller": case.controller, "experiment": case.experiment,
                           "point": int(case.point), "status": "ok", "error": ""}
    row.update(dict.fromkeys(METRIC_COLUMNS, math.nan))
    row["sim_time_s"] = math.nan
    try:
        trace = trace_case(case)
        row.update(score(trace, case.experiment, case.params))
        row["sim_time_s"] = trace.duration_s
    except Exception as err:  # noqa: BLE001  (recorded; the study goes on)
        row["status"], row["error"] = _status(err), _one_line(err)
    row["wall_s"] = time.perf_counter() - start
    row["noise_seed"] = int(case.noise_seed)
    row.update(quantity_values(case.params, case.lab))
    return row
