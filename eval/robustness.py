"""Robustness: how each controller holds up when the muscle is not the one it was tuned for.

Two studies, both made of independent *cases* (one controller on one experiment on one
plant, :func:`run_case`), run by any executor of :mod:`pam_gym.eval.executors`:

- **Monte Carlo** (:func:`monte_carlo`): ``n`` plants drawn from :data:`STUDY_RANDOMIZATION`
  (a :class:`pam_gym.randomization.DomainRandomization`: the sampling exists once). The
  SAME sample ``i`` is applied to every controller and experiment (a paired
  comparison), and each controller keeps its nominal tuning: the plant changes, the
  controller is not told (the SMC's model stays the nominal ``reconstructed`` plant).
  Every study also runs the nominal plant once (``point = -1``), for reference; it is
  not part of the statistics.
- **Sweep** (:func:`sweep`): one parameter of :data:`PARAMETERS` on a grid
  (``payload_kg=0.45:3.0:12`` = 12 points from 0.45 to 3.0 kg), everything else nominal.

The distributions (all uniform: ``DomainRandomization`` draws uniform ranges; nominal is
the ``reconstructed`` plant in the ``lab`` rig, MODEL.md sections 2 and 3):

========================  =====================  ==================  =============================
parameter (column)        nominal                range               why
========================  =====================  ==================  =============================
``payload_kg``            0.45 kg                0.45 .. 1.35 kg     the rig's moving mass is the
                                                                     lightest load; the same
                                                                     muscle lifting up to 3x
``stiffness_n_per_mm``    9.5 N/mm               x0.8 .. x1.2        k is a fit of a DMSP-20
                                                                     force map scaled to this
                                                                     length, not a measurement
``damping_n_s_per_mm``    1.31 N s/mm            x0.5 .. x2          only its order is known
                                                                     ("same order as identified")
``friction_mm_s``         1.51 mm s              x0.5 .. x2          "chosen, not measured"
``supply_kpa``            340 kPa gauge          290 .. 390 kPa      a regulated shop supply
                                                                     drifts +-50 kPa under load
``cf``                    0.5898                 x0.85 .. x1.15      "chosen, not measured";
                                                                     valve-to-valve spread, wear
``temperature_k``         293.15 K               283 .. 308 K        10 .. 35 degC lab air
``valve_bandwidth_hz``    109 Hz                 60 .. 150 Hz        109 Hz is the datasheet's
                                                                     small-signal figure; full
                                                                     strokes are slower, other
                                                                     valves faster
``position_noise_um``     3.5 um                 x0.5 .. x2          calibrated indirectly (on
                                                                     Table 4); wiring varies
``pressure_noise_pa``     300 Pa                 x0.5 .. x2          "a few tenths of a kPa"
``position_quantum_um``   9.69 um                x0.5 .. x2          15- to 17-bit effective
                                                                     resolution
``pressure_quantum_pa``   47.7 Pa                x0.5 .. x2          the same
========================  =====================  ==================  =============================

A lab element that the nominal lab switches off (fidelity ``ideal``) stays off. The first
column names the columns of ``cases.csv`` and the quantities ``--sweep`` accepts
(:data:`PARAMETERS`; the unit is in the name, ``supply_kpa`` is gauge). A stiffer plant
(more damping or friction, less mass) takes more integration sub-steps and runs slower.

Seeds. Sample ``i`` of a study with seed ``s`` draws its plant and lab from
``numpy.random.default_rng(numpy.random.SeedSequence([s, i]))``
(``DomainRandomization.sample``, the table's draw order) and seeds the env's sensor noise
with ``env.reset(seed=noise_seed)``, ``noise_seed`` the first 32-bit word of
``SeedSequence([s, i, 1]).generate_state(1)``. The nominal case (``i = -1``) and every
sweep point use ``SeedSequence([s, 0, 2])`` for the noise: one noise realisation along a
sweep, so the curve shows the parameter, not the noise. :func:`draw_sample` gives a
sample's plant, lab and noise seed from ``(s, i)`` alone.

Failures. A case ends ``ok``, ``terminated`` (the plant left its physical range: the env
ended the episode), ``diverged`` (the integration became non-finite:
``SimulationError``) or ``error`` (any other exception, e.g. in the controller); the
one-line message is kept and the study goes on. Statistics (median, 95th percentile,
worst; numpy's linear percentile) are over the ``ok`` cases of each controller and
experiment; the failure rate is over all of them. Note that a controller that fails on
the hardest plants is then scored on the easier ones only: read both.

Files in the study's folder (:func:`run_study`): ``study.json`` (the settings, their
fingerprint and that of the code that computes a case), ``cases.jsonl`` (one line per
finished case, appended and flushed as it finishes), and at the end ``cases.csv`` (the
tidy cases, the plant's parameters as columns), ``summary.csv``, ``report.md`` and PNG
figures. A rerun with the same settings computes only the missing cases; a different
study (another seed, distribution, sweep grid, nominal plant, rig, control rate or
controller overrides) is refused. The controllers, experiments and number of samples may
change between runs: sample ``i`` is the same plant whatever ``n``, so a 50-sample study
grows into a 200-sample one. If the simulator or controller code changed since the study
began, a rerun warns that the finished cases came from the old code
(:func:`code_fingerprint`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import time
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pam_gym.errors import SimulationError
from pam_gym.eval.experiments import get_experiment
from pam_gym.eval.runner import EpisodeTerminatedError
from pam_gym.eval.suite import METRIC_COLUMNS, _one_line, score, validate
from pam_gym.lab import LabConfig, resolve_fidelity
from pam_gym.params import PAMParams, resolve_params
from pam_gym.randomization import DomainRandomization

__all__ = [
    "CASE_COLUMNS",
    "Case",
    "DISTRIBUTION_PARAMETER",
    "NOMINAL_POINT",
    "PARAMETERS",
    "Parameter",
    "STATUSES",
    "STUDY_RANDOMIZATION",
    "StudyResult",
    "StudySpec",
    "Sweep",
    "draw_sample",
    "monte_carlo",
    "parse_sweep",
    "primary_metric",
    "run_case",
    "run_study",
    "sensitivity",
    "summarize",
    "sweep",
    "code_fingerprint",
    "trace_case",
]

STUDY_RANDOMIZATION = DomainRandomization(
    mass_kg=(0.45, 1.35),
    stiffness_scale=(0.8, 1.2),
    supply_pressure_pa=(391.3e3, 491.3e3),
    discharge_scale=(0.85, 1.15),
    temperature_k=(283.0, 308.0),
    position_noise_scale=(0.5, 2.0),
    pressure_noise_scale=(0.5, 2.0),
    damping_scale=(0.5, 2.0),
    friction_scale=(0.5, 2.0),
    valve_bandwidth_hz=(60.0, 150.0),
    position_quantum_scale=(0.5, 2.0),
    pressure_quantum_scale=(0.5, 2.0),
)
"""The Monte Carlo study's distribution (module table)."""

NOMINAL_POINT = -1
"""``point`` of the nominal-plant case of a Monte Carlo study."""

STATUSES: tuple[str, ...] = ("ok", "terminated", "diverged", "error")
"""How a case can end (module docs)."""

_FORMAT_VERSION = 1  # of study.json / cases.jsonl; part of the fingerprint


# --- the parameters a study varies ----------------------------------------------------
@dataclass(frozen=True)
class Parameter:
    """A plant or lab quantity in report units: a column of ``cases.csv`` and a sweep name.

    SI value = ``value * to_si`` (plus ``Patm`` for a gauge pressure).

    :param name: column and sweep name, unit in the name (``payload_kg``)
    :param target: ``"plant"`` (a :class:`PAMParams` field) or ``"lab"`` (:class:`LabConfig`)
    :param field: the field it sets
    :param to_si: factor from the report unit to SI
    :param doc: what it is
    :param gauge: a gauge pressure (Patm is added)
    """

    name: str
    target: str
    field: str
    to_si: float
    doc: str
    gauge: bool = False

    def value(self, params: PAMParams, lab: LabConfig) -> float:
        """This quantity of a plant and lab, in report units."""
        si = float(getattr(params if self.target == "plant" else lab, self.field))
        if self.gauge:
            si -= params.Patm
        return si / self.to_si

    def apply(self, params: PAMParams, lab: LabConfig,
              value: float) -> tuple[PAMParams, LabConfig]:
        """The plant and lab with this quantity set to ``value`` (report units; validated)."""
        si = float(value) * self.to_si + (params.Patm if self.gauge else 0.0)
        if self.target == "plant":
            return params.replace(**{self.field: si}), lab
        return params, lab.replace(**{self.field: si})


PARAMETERS: dict[str, Parameter] = {
    p.name: p
    for p in (
        Parameter("payload_kg", "plant", "M", 1.0, "moving mass M, kg"),
        Parameter("stiffness_n_per_mm", "plant", "k", 1e3, "stiffness k, N/mm"),
        Parameter("damping_n_s_per_mm", "plant", "c", 1e3, "viscous damping c, N s/mm"),
        Parameter("friction_mm_s", "plant", "mu", 1e-3, "pressure friction mu, mm s"),
        Parameter("supply_kpa", "plant", "Ps", 1e3, "supply pressure, kPa gauge", gauge=True),
        Parameter("cf", "plant", "Cf", 1.0, "discharge coefficient Cf"),
        Parameter("temperature_k", "plant", "T", 1.0, "air temperature T, K"),
        Parameter("valve_bandwidth_hz", "lab", "valve_bandwidth_hz", 1.0,
                  "valve spool bandwidth, Hz"),
        Parameter("position_noise_um", "lab", "position_noise_m", 1e-6,
                  "position noise (1 sigma), um"),
        Parameter("position_quantum_um", "lab", "position_quantum_m", 1e-6,
                  "position quantum, um"),
        Parameter("pressure_noise_pa", "lab", "pressure_noise_pa", 1.0,
                  "pressure noise (1 sigma), Pa"),
        Parameter("pressure_quantum_pa", "lab", "pressure_quantum_pa", 1.0,
                  "pressure quantum, Pa"),
    )
}
"""Sweepable quantities by name (the plant's parameters as columns of ``cases.csv``)."""

#: ``DomainRandomization`` field -> the :data:`PARAMETERS` quantity it draws.
DISTRIBUTION_PARAMETER: dict[str, str] = {
    "mass_kg": "payload_kg", "stiffness_scale": "stiffness_n_per_mm",
    "supply_pressure_pa": "supply_kpa", "discharge_scale": "cf",
    "temperature_k": "temperature_k", "position_noise_scale": "position_noise_um",
    "pressure_noise_scale": "pressure_noise_pa", "damping_scale": "damping_n_s_per_mm",
    "friction_scale": "friction_mm_s", "valve_bandwidth_hz": "valve_bandwidth_hz",
    "position_quantum_scale": "position_quantum_um",
    "pressure_quantum_scale": "pressure_quantum_pa",
}

CASE_COLUMNS: tuple[str, ...] = (
    ("controller", "experiment", "point", "status", "error")
    + METRIC_COLUMNS
    + ("sim_time_s", "wall_s", "noise_seed")
    + tuple(PARAMETERS)
)
"""Columns of ``cases.csv``, one row per case (``wall_s`` is the only one that varies
between identical runs)."""


def parameter_values(params: PAMParams, lab: LabConfig) -> dict[str, float]:
    """Every :data:`PARAMETERS` quantity of a plant and lab, in report units."""
    return {name: p.value(params, lab) for name, p in PARAMETERS.items()}


def primary_metric(experiment: str) -> str:
    """The experiment's headline error: ``max_error_mm``, or ``ss_error_mm`` for the step."""
    return "max_error_mm" if get_experiment(experiment).max_error_from_s is not None \
        else "ss_error_mm"


# --- one case -------------------------------------------------------------------------
@dataclass(frozen=True)
class Case:
    """One controller on one experiment on one plant: a pure function of these fields.

    :param controller: registered controller name
    :param experiment: experiment id
    :param point: sample index (Monte Carlo; -1 the nominal plant) or grid index (sweep)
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


def _episode(case: Case):
    from pam_gym.eval.runner import run_episode

    return run_episode(case.controller, case.experiment, case.noise_seed,
                       fidelity=case.lab, params=case.params, control_hz=case.control_hz,
                       controller_overrides=dict(case.overrides))


def _classify(err: Exception) -> str:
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
        trace = _episode(case)
        row.update(score(trace, case.experiment, case.params))
        row["sim_time_s"] = trace.duration_s
    except Exception as err:  # noqa: BLE001  (recorded; the study goes on)
        row["status"], row["error"] = _classify(err), _one_line(err)
    row["wall_s"] = time.perf_counter() - start
    row["noise_seed"] = int(case.noise_seed)
    row.update(parameter_values(case.params, case.lab))
    return row


def trace_case(case: Case):
    """The :class:`pam_gym.eval.runner.Trace` of a case (for figures); raises as the run does."""
    return _episode(case)


# --- samples and sweeps ---------------------------------------------------------------
def _noise_seed(*entropy: int) -> int:
    return int(np.random.SeedSequence(list(entropy)).generate_state(1)[0])


def draw_sample(seed: int, index: int, distribution: DomainRandomization | None = None,
                params: PAMParams | None = None,
                lab: LabConfig | None = None) -> tuple[PAMParams, LabConfig, int]:
    """Sample ``index`` of a Monte Carlo study with seed ``seed`` (module docs, "Seeds").

    :param distribution: default :data:`STUDY_RANDOMIZATION`
    :param params: nominal plant (default ``reconstructed``)
    :param lab: nominal lab (default the ``lab`` rig)
    :return: (plant, lab, noise seed); ``index = -1`` gives the nominal plant and lab
    """
    params = resolve_params(params)
    lab = LabConfig.lab() if lab is None else lab
    if index == NOMINAL_POINT:
        return params, lab, _noise_seed(seed, 0, 2)
    if index < 0:
        raise ValueError(f"sample index {index} must be >= 0 (or -1: the nominal plant)")
    dist = STUDY_RANDOMIZATION if distribution is None else distribution
    rng = np.random.default_rng(np.random.SeedSequence([seed, index]))
    p, lb = dist.sample(rng, params, lab)
    return p, lb, _noise_seed(seed, index, 1)


@dataclass(frozen=True)
class Sweep:
    """A one-parameter grid: ``n`` points from ``low`` to ``high`` (``numpy.linspace``).

    :param name: a key of :data:`PARAMETERS`
    :param low: first value (report units)
    :param high: last value
    :param n: number of points (>= 2)
    """

    name: str
    low: float
    high: float
    n: int

    @property
    def values(self) -> list[float]:
        """The grid, report units."""
        return [float(v) for v in np.linspace(self.low, self.high, self.n)]

    def __str__(self) -> str:
        return f"{self.name}={self.low:g}:{self.high:g}:{self.n}"


def parse_sweep(text: str) -> Sweep:
    """``"NAME=LO:HI:N"`` -> :class:`Sweep`.

    :raises ValueError: malformed text, an unknown name (the valid ones are listed),
        N < 2, LO >= HI or non-finite bounds
    """
    example = "e.g. payload_kg=0.45:3.0:12"
    name, sep, grid = str(text).partition("=")
    parts = grid.split(":")
    if not sep or len(parts) != 3:
        raise ValueError(f"--sweep {text!r} must read NAME=LO:HI:N, {example}")
    name = name.strip()
    if name not in PARAMETERS:
        raise ValueError(f"unknown sweep parameter {name!r}; valid: {', '.join(PARAMETERS)}")
    try:
        low, high = float(parts[0]), float(parts[1])
        n = int(parts[2])
    except ValueError:
        raise ValueError(f"--sweep {text!r}: LO and HI must be numbers and N an integer, "
                         f"{example}") from None
    if not (math.isfinite(low) and math.isfinite(high)):
        raise ValueError(f"--sweep {text!r}: LO and HI must be finite")
    if n < 2:
        raise ValueError(f"--sweep {text!r}: N = {n} must be >= 2 (the number of points)")
    if not low < high:
        raise ValueError(f"--sweep {text!r}: LO = {low:g} must be below HI = {high:g}")
    return Sweep(name, low, high, n)


# --- the study ------------------------------------------------------------------------
@dataclass(frozen=True)
class StudySpec:
    """What a study computes. Build it with :func:`monte_carlo` or :func:`sweep`.

    :param kind: ``"monte_carlo"`` or ``"sweep"``
    :param controllers: controller names
    :param experiments: experiment ids
    :param n: samples (Monte Carlo) or grid points (sweep)
    :param seed: study seed
    :param params: nominal plant
    :param lab: nominal rig
    :param fidelity: label of the rig (``lab``, ``ideal`` or ``custom``)
    :param control_hz: control rate, Hz
    :param distribution: Monte Carlo distribution (None for a sweep)
    :param grid: the sweep (None for Monte Carlo)
    :param controller_overrides: controller name -> overrides for ``controllers.make``
    """

    kind: str
    controllers: tuple[str, ...]
    experiments: tuple[str, ...]
    n: int
    seed: int
    params: PAMParams
    lab: LabConfig
    fidelity: str
    control_hz: float
    distribution: DomainRandomization | None = None
    grid: Sweep | None = None
    controller_overrides: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)

    @property
    def points(self) -> list[int]:
        """Point indices in run order (the nominal plant first in a Monte Carlo study)."""
        first = [NOMINAL_POINT] if self.kind == "monte_carlo" else []
        return first + list(range(self.n))

    def plant(self, point: int) -> tuple[PAMParams, LabConfig, int]:
        """(plant, lab, noise seed) of a point."""
        if self.kind == "monte_carlo":
            return draw_sample(self.seed, point, self.distribution, self.params, self.lab)
        params, lab = PARAMETERS[self.grid.name].apply(self.params, self.lab,
                                                      self.grid.values[point])
        return params, lab, _noise_seed(self.seed, 0, 2)

    def cases(self) -> list[Case]:
        """Every case, ordered point by point (a partial study holds whole, paired points)."""
        out = []
        for point in self.points:
            params, lab, noise = self.plant(point)
            for exp in self.experiments:
                for ctrl in self.controllers:
                    ov = tuple(sorted(dict(self.controller_overrides.get(ctrl, {})).items()))
                    out.append(Case(ctrl, exp, point, params, lab, noise, self.control_hz, ov))
        return out

    def settings(self) -> dict[str, Any]:
        """What defines the cases (JSON-able); the fingerprint hashes it."""
        s: dict[str, Any] = {
            "format": _FORMAT_VERSION,
            "kind": self.kind,
            "seed": self.seed,
            "params": {k: float(v) for k, v in dataclasses.asdict(self.params).items()},
            "lab": {k: float(v) for k, v in dataclasses.asdict(self.lab).items()},
            "control_hz": float(self.control_hz),
            "controller_overrides": {c: {k: repr(v) for k, v in sorted(dict(o).items())}
                                     for c, o in sorted(self.controller_overrides.items())},
        }
        if self.kind == "monte_carlo":
            s["distribution"] = {k: (list(v) if v is not None else None)
                                 for k, v in self.distribution.ranges().items()}
        else:
            s["sweep"] = {"name": self.grid.name, "values": self.grid.values}
        return s

    def fingerprint(self) -> str:
        """16 hex digits of the SHA-256 of :meth:`settings`."""
        text = json.dumps(self.settings(), sort_keys=True, allow_nan=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def describe(self) -> str:
        """One line: what the study is."""
        what = (f"Monte Carlo, {self.n} sampled plants + nominal" if self.kind == "monte_carlo"
                else f"sweep {self.grid}")
        return (f"{what}; {', '.join(self.controllers)} on {', '.join(self.experiments)}; "
                f"{self.fidelity} rig, seed {self.seed}")


def _common(controllers, experiments, fidelity, params, control_hz, seed, overrides):
    ctrl_list = [controllers] if isinstance(controllers, str) else list(controllers)
    if any(not isinstance(c, str) for c in ctrl_list):
        raise ValueError("a study's controllers must be registered names (each case is "
                         "rebuilt by name in its worker); register a factory with "
                         "controllers.register")
    ctrls, exps, plant = validate(ctrl_list, experiments, 1, fidelity, params, control_hz)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"study seed = {seed!r} must be an integer >= 0")
    unknown = sorted(set(overrides or {}) - set(ctrls))
    if unknown:
        raise ValueError(f"controller overrides for {', '.join(unknown)}, which the study "
                         f"does not run ({', '.join(ctrls)})")
    lab = resolve_fidelity(fidelity)
    label = fidelity if isinstance(fidelity, str) else "custom"
    return (tuple(ctrls), tuple(e.id for e in exps), plant, lab, label, float(control_hz),
            int(seed), {k: dict(v) for k, v in (overrides or {}).items()})


def _count(n: Any, what: str) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"{what} = {n!r} must be an integer >= 1")
    return int(n)


def monte_carlo(
    controllers: Sequence[str] | str,
    n: int,
    *,
    experiments: Sequence[str] | None = None,
    seed: int = 0,
    distribution: DomainRandomization | None = None,
    fidelity: str | LabConfig = "lab",
    params: str | Mapping[str, float] | PAMParams | None = None,
    control_hz: float = 1000.0,
    controller_overrides: Mapping[str, Mapping[str, Any]] | None = None,
) -> StudySpec:
    """A Monte Carlo study of ``n`` sampled plants (module docs).

    :param controllers: registered controller names
    :param n: number of samples (>= 1)
    :param experiments: experiment ids; None: all five
    :param seed: study seed (>= 0)
    :param distribution: default :data:`STUDY_RANDOMIZATION`; lab elements the nominal
        rig switches off are not randomised
    :param fidelity: nominal rig: ``"lab"``, ``"ideal"`` or a LabConfig
    :param params: nominal plant (preset, overrides or PAMParams; None ``reconstructed``)
    :param control_hz: control rate, Hz
    :param controller_overrides: name -> keyword overrides for ``controllers.make``
    :raises ValueError: bad arguments, or a distribution that reaches an impossible plant
    """
    n = _count(n, "the number of samples (--robustness)")
    ctrls, exps, plant, lab, label, hz, seed, ov = _common(
        controllers, experiments, fidelity, params, control_hz, seed, controller_overrides)
    dist = STUDY_RANDOMIZATION if distribution is None else distribution
    off = {"valve_bandwidth_hz": math.isinf(lab.valve_bandwidth_hz),
           "position_noise_scale": lab.position_noise_m == 0.0,
           "pressure_noise_scale": lab.pressure_noise_pa == 0.0,
           "position_quantum_scale": lab.position_quantum_m == 0.0,
           "pressure_quantum_scale": lab.pressure_quantum_pa == 0.0}
    dist = dist.replace(**{k: None for k, is_off in off.items() if is_off})
    dist.check(plant)
    return StudySpec("monte_carlo", ctrls, exps, n, seed, plant, lab, label, hz,
                     distribution=dist, controller_overrides=ov)


def sweep(
    controllers: Sequence[str] | str,
    grid: str | Sweep,
    *,
    experiments: Sequence[str] | None = None,
    seed: int = 0,
    fidelity: str | LabConfig = "lab",
    params: str | Mapping[str, float] | PAMParams | None = None,
    control_hz: float = 1000.0,
    controller_overrides: Mapping[str, Mapping[str, Any]] | None = None,
) -> StudySpec:
    """A one-parameter sweep, everything else nominal (module docs).

    :param grid: ``"NAME=LO:HI:N"`` or a :class:`Sweep`; NAME a key of :data:`PARAMETERS`
    :raises ValueError: bad arguments, or a grid point that is not a valid plant or rig
    """
    g = parse_sweep(grid) if isinstance(grid, str) else grid
    if g.name not in PARAMETERS:
        raise ValueError(f"unknown sweep parameter {g.name!r}; valid: {', '.join(PARAMETERS)}")
    ctrls, exps, plant, lab, label, hz, seed, ov = _common(
        controllers, experiments, fidelity, params, control_hz, seed, controller_overrides)
    for v in g.values:
        try:
            PARAMETERS[g.name].apply(plant, lab, v)
        except ValueError as err:
            raise ValueError(f"--sweep {g}: {g.name} = {v:g} is not possible: "
                             f"{' '.join(str(err).split())}") from None
    return StudySpec("sweep", ctrls, exps, g.n, seed, plant, lab, label, hz, grid=g,
                     controller_overrides=ov)


# --- the folder: study.json + cases.jsonl ---------------------------------------------
_CASE_CODE = ("runner.py", "suite.py", "metrics.py", "experiments.py", "robustness.py")


def code_fingerprint() -> str:
    """16 hex digits of the SHA-256 of the source that computes a case: the packages
    ``pam_gym`` and ``pam_gym.controllers`` and the eval modules of a case (runner,
    suite, metrics, experiments, robustness). Files are named by import path, so the
    fingerprint is the same for an editable and a wheel install of the same source."""
    import pam_gym
    from pam_gym import controllers
    from pam_gym import eval as harness

    def folder(module: Any) -> Path:
        return Path(module.__file__).resolve().parent

    named = [(f"pam_gym/{f.name}", f) for f in sorted(folder(pam_gym).glob("*.py"))]
    named += [(f"pam_gym.controllers/{f.name}", f)
              for f in sorted(folder(controllers).glob("*.py"))]
    named += [(f"pam_gym.eval/{name}", folder(harness) / name) for name in _CASE_CODE]
    h = hashlib.sha256()
    for name, f in named:
        if f.exists():
            h.update(name.encode() + b"\0" + f.read_bytes())
    return h.hexdigest()[:16]


def _open_folder(spec: StudySpec, out: Path,
                 warn: Callable[[str], None]) -> dict[tuple[str, str, int], dict[str, Any]]:
    """Check or write ``study.json``; read the finished cases; repair a torn last line."""
    out.mkdir(parents=True, exist_ok=True)
    meta, cases = out / "study.json", out / "cases.jsonl"
    mine = {"fingerprint": spec.fingerprint(), "settings": spec.settings(),
            "code": code_fingerprint()}
    if meta.exists():
        try:
            theirs = json.loads(meta.read_text(encoding="utf-8"))
        except (OSError, ValueError) as err:
            raise ValueError(f"--out {out}: cannot read study.json ({err}); pass another "
                             "--out or delete that folder") from None
        if theirs.get("fingerprint") != mine["fingerprint"]:
            old = theirs.get("settings", {})
            diff = sorted(k for k in set(old) | set(mine["settings"])
                          if old.get(k) != mine["settings"].get(k))
            raise ValueError(
                f"--out {out} holds a different study (fingerprint "
                f"{theirs.get('fingerprint')}, this one {mine['fingerprint']}; they differ "
                f"in: {', '.join(diff) or '?'}); pass another --out or delete that folder")
        if theirs.get("code") != mine["code"] and cases.exists():
            warn(f"the simulator or controller code changed since the study in {out} "
                 f"began (code {theirs.get('code')}, now {mine['code']}): its finished "
                 "cases were computed by the old code; delete the folder to recompute them")
    elif cases.exists():
        raise ValueError(f"--out {out} has cases.jsonl but no study.json: it is not a "
                         "study folder this code wrote; pass another --out")
    else:
        import pam_gym

        meta.write_text(json.dumps({**mine, "pam_gym": pam_gym.__version__}, indent=1,
                                   allow_nan=True) + "\n", encoding="utf-8")
    done: dict[tuple[str, str, int], dict[str, Any]] = {}
    if cases.exists():
        raw = cases.read_bytes()
        end = raw.rfind(b"\n") + 1
        if end < len(raw):  # killed in the middle of a line: drop the torn tail
            with open(cases, "r+b") as fh:
                fh.truncate(end)
        for line in raw[:end].decode("utf-8").splitlines():
            if line.strip():
                row = json.loads(line)
                done[(row["controller"], row["experiment"], int(row["point"]))] = row
    return done


# --- running --------------------------------------------------------------------------
@dataclass
class StudyResult:
    """What :func:`run_study` returns.

    :param spec: the study
    :param frame: the finished cases of the study, columns :data:`CASE_COLUMNS`, sorted
    :param out: the study's folder
    :param n_total: cases the study has
    :param n_computed: cases computed by this run
    :param n_reused: cases found finished in the folder
    :param lost: ``(key, message)`` of cases the executor lost (not recorded: a rerun
        computes them)
    :param wall_s: wall-clock time of this run's computing, s
    :param sim_s: simulated time of the cases this run computed, s
    :param interrupted: stopped by Ctrl-C
    :param executor: the executor's one-line description
    """

    spec: StudySpec
    frame: pd.DataFrame
    out: Path
    n_total: int
    n_computed: int = 0
    n_reused: int = 0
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


def _sorted_frame(rows: Sequence[Mapping[str, Any]], spec: StudySpec) -> pd.DataFrame:
    frame = pd.DataFrame(list(rows), columns=list(CASE_COLUMNS))
    if frame.empty:
        return frame
    c_rank = {c: i for i, c in enumerate(spec.controllers)}
    e_rank = {e: i for i, e in enumerate(spec.experiments)}
    order = np.lexsort((frame["point"].to_numpy(),
                        frame["controller"].map(c_rank).to_numpy(),
                        frame["experiment"].map(e_rank).to_numpy()))
    frame = frame.iloc[order].reset_index(drop=True)
    frame["point"] = frame["point"].astype("int64")
    frame["noise_seed"] = frame["noise_seed"].astype("int64")
    frame["error"] = frame["error"].fillna("")
    return frame


def run_study(
    spec: StudySpec,
    out: str | os.PathLike[str],
    *,
    executor: Any = "local",
    workers: int | None = None,
    address: str | None = None,
    max_cases: int | None = None,
    progress: bool | None = None,
    on_case: Callable[[dict[str, Any]], None] | None = None,
    on_warning: Callable[[str], None] | None = None,
) -> StudyResult:
    """Run the study's missing cases into ``out`` (module docs, "Files").

    :param spec: from :func:`monte_carlo` or :func:`sweep`
    :param out: the study's folder (created)
    :param executor: ``"local"``, ``"ray"`` (:mod:`pam_gym.eval.executors`) or an open
        :class:`pam_gym.eval.executors.Executor` (left open; ``workers`` and ``address`` unused)
    :param workers: processes / Ray CPUs; None all cores; 1 with ``local``: this process
    :param address: a Ray cluster's address
    :param max_cases: compute at most this many missing cases, then stop (a budget)
    :param progress: tqdm bar on stderr; None: only on a terminal
    :param on_case: called with each finished row, in completion order
    :param on_warning: called with a one-line warning (the code changed since the study
        began); default ``warnings.warn``
    :raises ValueError: bad executor settings, Ray missing, or ``out`` holding another study
    """
    from tqdm.auto import tqdm

    from pam_gym.eval.executors import Executor, LostCase, make_executor

    if max_cases is not None:
        max_cases = _count(max_cases, "max_cases")
    own = not isinstance(executor, Executor)
    ex = make_executor(executor, workers, address) if own else executor  # fails early
    out = Path(out)
    warn = on_warning or (lambda m: warnings.warn(m, RuntimeWarning, stacklevel=3))
    done = _open_folder(spec, out, warn)
    cases = spec.cases()
    wanted = {c.key for c in cases}
    reused = [done[c.key] for c in cases if c.key in done]
    todo = [c for c in cases if c.key not in done]
    if max_cases is not None:
        todo = todo[:max_cases]
    result = StudyResult(spec, pd.DataFrame(columns=list(CASE_COLUMNS)), out, len(wanted),
                         n_reused=len(reused), executor=ex.describe())
    rows = list(reused)
    bar = tqdm(total=len(todo), unit="case", disable=(None if progress is None
               else not progress), leave=False, dynamic_ncols=True)
    n_failed = 0
    start = time.perf_counter()
    try:
        with open(out / "cases.jsonl", "a", encoding="utf-8") as fh:
            for i, outcome in ex.map_unordered(run_case, todo):
                if isinstance(outcome, LostCase):
                    result.lost.append((todo[i].key, outcome.message))
                else:
                    fh.write(json.dumps(outcome, allow_nan=True) + "\n")
                    fh.flush()
                    rows.append(outcome)
                    result.n_computed += 1
                    if math.isfinite(outcome["sim_time_s"]):
                        result.sim_s += outcome["sim_time_s"]
                    n_failed += outcome["status"] != "ok"
                    if on_case is not None:
                        on_case(outcome)
                bar.update(1)
                bar.set_postfix_str(f"{n_failed} failed", refresh=False)
    except KeyboardInterrupt:
        result.interrupted = True
    finally:
        bar.close()
        if own:
            ex.close()
    result.wall_s = time.perf_counter() - start
    result.frame = _sorted_frame(
        [r for r in rows if (r["controller"], r["experiment"], int(r["point"])) in wanted],
        spec)
    return result


# --- aggregation ----------------------------------------------------------------------
SUMMARY_METRICS: tuple[str, ...] = ("max_error_mm", "ss_error_mm")
"""The metrics :func:`summarize` gives quantiles of."""


def summarize(frame: pd.DataFrame) -> pd.DataFrame:
    """Per controller and experiment: failures and the spread of the errors.

    Rows with ``point = -1`` (the nominal plant) are left out of the statistics; their
    metrics appear as ``<metric>_nominal``. Columns: ``controller, experiment, n``
    (sampled cases), ``n_ok, n_terminated, n_diverged, n_error, failure_rate`` (failed /
    n), and for each of :data:`SUMMARY_METRICS`: ``_nominal, _median, _p95`` (numpy's
    linear percentile), ``_worst`` and ``_worst_point`` (the sample that gave it; -2 if
    none), over the ``ok`` cases with a finite value (NaN if none).
    """
    out = []
    for (ctrl, exp), g in frame.groupby(["controller", "experiment"], sort=False):
        nominal = g[g["point"] == NOMINAL_POINT]
        s = g[g["point"] != NOMINAL_POINT]
        ok = s[s["status"] == "ok"]
        row: dict[str, Any] = {"controller": ctrl, "experiment": exp, "n": len(s),
                               "n_ok": len(ok)}
        for status in STATUSES[1:]:
            row[f"n_{status}"] = int((s["status"] == status).sum())
        row["failure_rate"] = (len(s) - len(ok)) / len(s) if len(s) else math.nan
        for m in SUMMARY_METRICS:
            nom = nominal[nominal["status"] == "ok"][m]
            row[f"{m}_nominal"] = float(nom.iloc[0]) if len(nom) else math.nan
            vals = ok[m].to_numpy(dtype=float)
            finite = np.isfinite(vals)
            v = vals[finite]
            row[f"{m}_median"] = float(np.median(v)) if v.size else math.nan
            row[f"{m}_p95"] = float(np.percentile(v, 95)) if v.size else math.nan
            row[f"{m}_worst"] = float(v.max()) if v.size else math.nan
            row[f"{m}_worst_point"] = (int(ok["point"].to_numpy()[finite][np.argmax(v)])
                                       if v.size else -2)
        out.append(row)
    return pd.DataFrame(out)


def sensitivity(frame: pd.DataFrame, min_samples: int = 10) -> pd.DataFrame:
    """Spearman rank correlation of each case's headline error with each varied parameter.

    Over the ``ok`` sampled cases of each controller and experiment (at least
    ``min_samples``); parameters that do not vary are left out. Columns:
    ``controller, experiment, parameter, rho``.
    """
    rows = []
    params = [p for p in PARAMETERS if p in frame and frame[p].nunique() > 1]
    for (ctrl, exp), g in frame.groupby(["controller", "experiment"], sort=False):
        ok = g[(g["status"] == "ok") & (g["point"] != NOMINAL_POINT)]
        y = ok[primary_metric(exp)]
        if y.notna().sum() < min_samples:
            continue
        ry = y.rank()
        for p in params:
            rho = float(ry.corr(ok[p].rank()))
            if math.isfinite(rho):
                rows.append({"controller": ctrl, "experiment": exp, "parameter": p,
                             "rho": rho})
    return pd.DataFrame(rows, columns=["controller", "experiment", "parameter", "rho"])
