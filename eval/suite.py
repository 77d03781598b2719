"""The suite: every controller x experiment x seed, scored into one tidy frame.

:func:`run_suite` runs every combination, scores each run (:func:`score`,
:mod:`pam_gym.eval.metrics`) into one row and never lets one failure lose the others;
:func:`evaluate` is ``run_suite(...).frame``. The runs go through the batched engine
(:func:`pam_gym.eval.batched.run_jobs`): the rigs of all experiments and seeds of the
batched controllers share native vector envs of up to ``batch_size`` rigs, one
``act_batch`` per controller per control step, and each run's trace is bit for bit the
one :func:`pam_gym.eval.runner.run_episode` gives (a controller that is not batched runs
through ``run_episode`` itself). Several seeds are summarised by their mean and sample
standard deviation (ddof = 1, :func:`summarize`).
"""

from __future__ import annotations

import dataclasses
import math
import time
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from pam_gym.eval import metrics
from pam_gym.eval.experiments import EXPERIMENT_IDS, Experiment, get_experiment
from pam_gym.eval.runner import Trace, controller_label, make_env
from pam_gym.lab import LabConfig, resolve_fidelity
from pam_gym.params import PAMParams, resolve_params

__all__ = [
    "COLUMNS",
    "METRIC_COLUMNS",
    "SuiteResult",
    "evaluate",
    "run_suite",
    "score",
    "summarize",
    "validate",
]

METRIC_COLUMNS: tuple[str, ...] = (
    "max_error_mm",
    "ss_error_mm",
    "rmse_mm",
    "overshoot_mm",
    "settling_time_s",
    "mean_abs_voltage_v",
    "valve_reversals_per_s",
    "air_used_g",
)
"""The scored quantities of one run (see :func:`score` for their definitions)."""

COLUMNS: tuple[str, ...] = (
    ("controller", "experiment", "seed", "status", "error")
    + METRIC_COLUMNS
    + ("sim_time_s", "fidelity", "params", "control_hz")
)
"""Columns of the tidy results frame, one row per controller x experiment x seed."""


# --- scoring --------------------------------------------------------------------------
def score(trace: Trace, experiment: str | Experiment, params: PAMParams) -> dict[str, float]:
    """Every metric of :data:`METRIC_COLUMNS` for one trace (:mod:`pam_gym.eval.metrics`).

    - ``max_error_mm``: max |x - x_D| over the experiment's max-error window (NaN if none)
    - ``ss_error_mm``: max |x - x_D| over its steady-state windows (NaN if none)
    - ``rmse_mm``: RMSE over the max-error window, or the WHOLE run if none (the step)
    - ``overshoot_mm``, ``settling_time_s``: step only (NaN otherwise); settling NaN if
      the error is still >= 0.1 mm at the end
    - ``mean_abs_voltage_v``, ``valve_reversals_per_s`` (deadband 0.05 V): over the
      commands of steps 1..n
    - ``air_used_g``: supply air over the run, from the sampled spool opening and
      chamber pressure (:func:`pam_gym.eval.metrics.air_used_g`)

    :param params: the plant's parameters (for the air used)
    """
    exp = get_experiment(experiment)
    t, e = trace.t, trace.error
    u = trace.voltage[1:]
    out = {
        "max_error_mm": metrics.max_error_mm(t, e, exp.max_error_from_s),
        "ss_error_mm": metrics.ss_error_mm(t, e, exp.ss_windows_s),
        "rmse_mm": metrics.rmse_mm(t, e, exp.rmse_from_s),
        "overshoot_mm": math.nan,
        "settling_time_s": math.nan,
        "mean_abs_voltage_v": metrics.mean_abs_voltage_v(u),
        "valve_reversals_per_s": metrics.valve_reversals_per_s(u, trace.duration_s),
        "air_used_g": metrics.air_used_g(trace.spool_voltage, trace.pressure, trace.dt_s,
                                         params),
    }
    if exp.is_step:
        out["overshoot_mm"] = metrics.overshoot_mm(
            t, trace.x, exp.step_time_s, exp.step_from_m, exp.step_target_m
        )
        out["settling_time_s"] = metrics.settling_time_s(t, e, exp.step_time_s)
    return out


# --- the suite ------------------------------------------------------------------------
@dataclass
class SuiteResult:
    """What :func:`run_suite` returns.

    :param frame: tidy results, columns :data:`COLUMNS`
    :param traces: ``(controller, experiment) -> Trace`` of the first seed (for plots)
    :param settings: the run's settings (controllers, experiments, seeds, fidelity, ...)
    :param wall_s: wall-clock time of the whole suite, s
    :param sim_s: simulated time of the completed episodes, s
    :param interrupted: True if stopped by KeyboardInterrupt (the frame is partial)
    """

    frame: pd.DataFrame
    traces: dict[tuple[str, str], Trace] = field(default_factory=dict)
    settings: dict[str, Any] = field(default_factory=dict)
    wall_s: float = 0.0
    sim_s: float = 0.0
    interrupted: bool = False

    @property
    def real_time_factor(self) -> float:
        """Simulated seconds per wall-clock second."""
        return self.sim_s / self.wall_s if self.wall_s > 0 else math.nan


def _one_line(err: BaseException) -> str:
    text = " ".join(str(err).split())
    text = f"{type(err).__name__}: {text}" if text else type(err).__name__
    return text if len(text) <= 300 else text[:297] + "..."


def _describe(value: Any, names: Iterable[str]) -> str:
    if value is None:
        return "reconstructed"
    if isinstance(value, str) and value in names:
        return value
    return "custom"


def validate(
    controllers: Sequence[Any],
    experiments: Sequence[str] | None,
    seeds: int,
    fidelity: str | LabConfig,
    params: Any,
    control_hz: float,
) -> tuple[list[Any], list[Experiment], PAMParams]:
    """Check a suite's arguments before anything runs.

    :raises ValueError: an unknown controller or experiment, one given twice, seeds < 1,
        a bad fidelity, parameter set or control rate; the message says what is valid.
    """
    ctrl_list = [controllers] if isinstance(controllers, str) else list(controllers)
    if not ctrl_list:
        raise ValueError("no controller given; pass at least one, e.g. ['pismc']")
    names = [c for c in ctrl_list if isinstance(c, str)]
    if names:
        from pam_gym import controllers as registry

        known = registry.available()
        unknown = [c for c in names if c not in known]
        if unknown:
            raise ValueError(
                f"unknown controller {', '.join(map(repr, unknown))}; valid: "
                f"{', '.join(known)}"
            )
    labels = [controller_label(c) for c in ctrl_list]
    if len(set(labels)) != len(labels):
        raise ValueError(f"controller labels must be unique, got {labels}")
    exp_ids = EXPERIMENT_IDS if experiments is None else (
        [experiments] if isinstance(experiments, str) else list(experiments))
    if not exp_ids:
        raise ValueError(f"no experiment given; valid: {', '.join(EXPERIMENT_IDS)}")
    exps = [get_experiment(e) for e in exp_ids]
    twice = [e.id for i, e in enumerate(exps) if e.id in [x.id for x in exps[:i]]]
    if twice:  # each would be run and counted twice
        raise ValueError(f"experiment {twice[0]!r} given twice; list each experiment once")
    if isinstance(seeds, bool) or not isinstance(seeds, (int, np.integer)) or seeds < 1:
        raise ValueError(f"seeds = {seeds!r} must be an integer >= 1 (the number of seeds)")
    resolve_fidelity(fidelity)
    p = resolve_params(params)
    if not (isinstance(control_hz, (int, float)) and math.isfinite(control_hz)
            and control_hz > 0):
        raise ValueError(f"control_hz = {control_hz!r} must be a positive number (Hz)")
    return ctrl_list, exps, p


def run_suite(
    controllers: Sequence[Any] | str = ("pismc",),
    experiments: Sequence[str] | str | None = None,
    seeds: int = 1,
    *,
    seed_start: int = 0,
    fidelity: str | LabConfig = "lab",
    params: str | Mapping[str, float] | PAMParams | None = None,
    control_hz: float = 1000.0,
    controller_overrides: Mapping[str, Mapping[str, Any]] | None = None,
    keep_traces: bool = True,
    progress: bool | None = None,
    on_failure: Callable[[str], None] | None = None,
    batch_size: int | None = None,
    batched: bool = True,
) -> SuiteResult:
    """Run every controller x experiment x seed and score each run.

    A failure (an exception while making the controller or the env, in ``act`` or in
    ``step``, or an early termination) gives a row with ``status = "failed"``, the
    one-line message in ``error`` and NaN metrics, and a one-line warning; the other
    runs go on. Rows and warnings come in the order controller within experiment, seed
    within controller. Ctrl-C stops the suite and returns the rows of the batches that
    finished (``interrupted``).

    :param controllers: names in ``controllers.available()``, ``(label, factory)``
        pairs, or controller instances
    :param experiments: experiment ids; None for all five (Table 4 order)
    :param seeds: number of seeds (>= 1): ``seed_start .. seed_start + seeds - 1``
    :param seed_start: first seed
    :param fidelity: ``"lab"`` (default), ``"ideal"`` or a LabConfig
    :param params: plant parameters: preset name, overrides dict, PAMParams; None is
        ``reconstructed``
    :param control_hz: control rate, Hz
    :param controller_overrides: controller label -> keyword overrides for
        ``controllers.make`` (e.g. ``{"sac": {"model_path": "runs/sac0"}}``)
    :param keep_traces: keep the first seed's trace of each run (for plots)
    :param progress: show a tqdm bar on stderr; None: only on a terminal
    :param on_failure: called with the one-line warning of each failure; default
        ``warnings.warn``
    :param batch_size: rigs per vector env (None:
        :data:`pam_gym.eval.batched.DEFAULT_BATCH_SIZE`); the results do not depend on it
    :param batched: False runs every run alone through
        :func:`pam_gym.eval.runner.run_episode`, one after the other (the same results;
        for comparisons and timings)
    :raises ValueError: bad arguments, before anything runs (:func:`validate`)
    """
    from tqdm.auto import tqdm

    from pam_gym.eval.batched import DEFAULT_BATCH_SIZE, Job, Rig, check_batch_size, run_jobs

    ctrl_list, exps, p = validate(controllers, experiments, seeds, fidelity, params,
                                  control_hz)
    size = check_batch_size(DEFAULT_BATCH_SIZE if batch_size is None else batch_size)
    overrides = dict(controller_overrides or {})
    seed_list = [int(seed_start) + i for i in range(int(seeds))]
    fid_label = fidelity if isinstance(fidelity, str) else "custom"
    from pam_gym.params import PRESET_NAMES

    par_label = _describe(params, PRESET_NAMES)
    warn = on_failure or (lambda msg: warnings.warn(msg, RuntimeWarning, stacklevel=3))
    common = {"fidelity": fid_label, "params": par_label, "control_hz": float(control_hz)}

    rows: list[dict[str, Any]] = []
    traces: dict[tuple[str, str], Trace] = {}
    total_sim = sum(e.duration_s for e in exps) * len(ctrl_list) * len(seed_list)
    bar = tqdm(total=total_sim, unit="sim s", disable=None if progress is None else not progress,
               leave=False, dynamic_ncols=True,
               bar_format="{l_bar}{bar}| {n:.0f}/{total:.0f} sim s "
                          "[{elapsed}<{remaining}{postfix}]")
    sim_s = 0.0
    interrupted = False
    start = time.perf_counter()
    env_errors: dict[str, str] = {}
    for exp in exps:  # a setting the env refuses fails every run of the experiment
        try:
            make_env(exp, fidelity, params, control_hz).close()
        except Exception as err:  # noqa: BLE001  (reported, not lost)
            env_errors[exp.id] = f"building the env failed: {_one_line(err)}"
    lab = resolve_fidelity(fidelity)
    runnable = [e for e in exps if e.id not in env_errors]
    jobs = [Job(spec, tuple(Rig(e, seed, p, lab) for e in runnable for seed in seed_list),
                overrides.get(controller_label(spec))) for spec in ctrl_list]
    outcomes: list[list[Any]] | None = None
    try:
        bar.set_postfix_str(", ".join(controller_label(c) for c in ctrl_list), refresh=False)
        outcomes = run_jobs(jobs, control_hz=control_hz, batch_size=size,
                            on_progress=bar.update, batched=batched)
    except KeyboardInterrupt as stop:
        interrupted = True
        outcomes = getattr(stop, "results", None)  # the batches that finished
    finally:
        bar.close()
    if outcomes is not None:
        for exp in exps:
            for c, spec in enumerate(ctrl_list):
                label = controller_label(spec)
                for s, seed in enumerate(seed_list):
                    row: dict[str, Any] = {"controller": label, "experiment": exp.id,
                                           "seed": seed, "status": "ok", "error": ""}
                    row.update(dict.fromkeys(METRIC_COLUMNS, math.nan))
                    row["sim_time_s"] = math.nan
                    if exp.id in env_errors:
                        outcome: Any = None
                        msg = env_errors[exp.id]
                    else:
                        outcome = outcomes[c][runnable.index(exp) * len(seed_list) + s]
                        if outcome is None:  # not run: interrupted
                            continue
                        msg = _one_line(outcome) if isinstance(outcome, Exception) else ""
                    if msg:
                        row["status"], row["error"] = "failed", msg
                        warn(f"{label} on {exp.id} (seed {seed}) failed: {msg}")
                    else:
                        row.update(score(outcome, exp, p))
                        row["sim_time_s"] = outcome.duration_s
                        sim_s += outcome.duration_s
                        if keep_traces and s == 0:
                            traces[(label, exp.id)] = _own_copy(outcome)
                    row.update(common)
                    rows.append(row)
    wall_s = time.perf_counter() - start
    frame = pd.DataFrame(rows, columns=list(COLUMNS))
    frame["seed"] = frame["seed"].astype("int64")
    settings = {
        "controllers": [controller_label(c) for c in ctrl_list],
        "experiments": [e.id for e in exps],
        "seeds": seed_list,
        "fidelity": fid_label,
        "params": par_label,
        "control_hz": float(control_hz),
        "controller_overrides": overrides,
    }
    return SuiteResult(frame, traces, settings, wall_s, sim_s, interrupted)


def _own_copy(trace: Trace) -> Trace:
    """The trace with arrays of its own (a batch's traces share one block of memory)."""
    return dataclasses.replace(trace, **{f.name: getattr(trace, f.name).copy()
                                         for f in dataclasses.fields(trace)
                                         if isinstance(getattr(trace, f.name), np.ndarray)})


def evaluate(
    controllers: Sequence[Any] | str = ("pismc",),
    experiments: Sequence[str] | str | None = None,
    seeds: int = 1,
    fidelity: str | LabConfig = "lab",
    params: str | Mapping[str, float] | PAMParams | None = None,
    **kwargs: Any,
) -> pd.DataFrame:
    """Tidy results, one row per controller x experiment x seed (:data:`COLUMNS`).

    ``evaluate(["pismc", "pid"], ["step"], seeds=3)``. The same arguments give the same
    frame bit for bit. Further keywords go to :func:`run_suite` (``seed_start``,
    ``control_hz``, ``controller_overrides``, ``progress``, ``on_failure``).
    """
    kwargs.setdefault("keep_traces", False)
    return run_suite(controllers, experiments, seeds, fidelity=fidelity, params=params,
                     **kwargs).frame


def summarize(frame: pd.DataFrame) -> pd.DataFrame:
    """Mean and spread over seeds per controller x experiment.

    Columns: ``controller, experiment, n_ok, n_failed, error`` (the first failure's
    message), and ``<metric>_mean``, ``<metric>_std`` (sample std, ddof = 1; NaN for a
    single seed) for every metric, over the rows with status ``ok``. Rows keep the
    order of first appearance.
    """
    out = []
    for (ctrl, exp), g in frame.groupby(["controller", "experiment"], sort=False):
        ok = g[g["status"] == "ok"]
        failed = g[g["status"] != "ok"]
        row: dict[str, Any] = {
            "controller": ctrl, "experiment": exp, "n_ok": len(ok), "n_failed": len(failed),
            "error": failed["error"].iloc[0] if len(failed) else "",
        }
        for m in METRIC_COLUMNS:
            vals = ok[m].to_numpy(dtype=float)  # a NaN (e.g. never settled) stays NaN
            row[f"{m}_mean"] = float(vals.mean()) if vals.size else math.nan
            row[f"{m}_std"] = float(vals.std(ddof=1)) if vals.size > 1 else math.nan
        out.append(row)
    return pd.DataFrame(out)
