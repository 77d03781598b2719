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
from pam_gym.eval.envs import check_env, resolve_controllers, resolve_lab, resolve_plant
from pam_gym.eval.experiments import EXPERIMENT_IDS, Experiment, get_experiment
from pam_gym.eval.joint_runner import JointPlant, JointTrace, make_joint_env
from pam_gym.eval.runner import Trace, controller_label, make_env
from pam_gym.lab import LabConfig, resolve_fidelity  # noqa: F401  (pam_gym.eval.calibrate)
from pam_gym.params import PAMParams, resolve_params  # noqa: F401  (the same)
from pam_gym.registration import ENV_ID

__all__ = [
    "COLUMNS",
    "DEGREE_COLUMNS",
    "JOINT_METRIC_COLUMNS",
    "METRIC_COLUMNS",
    "SuiteResult",
    "columns",
    "evaluate",
    "metric_columns",
    "run_suite",
    "score",
    "score_joint",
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

DEGREE_COLUMNS: dict[str, str] = {
    "max_error_mm": "max_error_deg",
    "ss_error_mm": "ss_error_deg",
    "rmse_mm": "rmse_deg",
    "overshoot_mm": "overshoot_deg",
}
"""The joint's angle columns: each mm figure of cable at the pulley as an angle, deg."""

JOINT_METRIC_COLUMNS: tuple[str, ...] = METRIC_COLUMNS + tuple(DEGREE_COLUMNS.values())
"""The scored quantities of a run on PAM-Joint-v0: the rig's and the angles in degrees."""

COLUMNS: tuple[str, ...] = (
    ("controller", "experiment", "seed", "status", "error")
    + METRIC_COLUMNS
    + ("sim_time_s", "fidelity", "params", "control_hz")
)
"""Columns of the tidy results frame, one row per controller x experiment x seed."""


def metric_columns(env: str = ENV_ID) -> tuple[str, ...]:
    """The scored quantities of a run on ``env``: :data:`METRIC_COLUMNS`, or on
    PAM-Joint-v0 :data:`JOINT_METRIC_COLUMNS`."""
    return METRIC_COLUMNS if check_env(env) == ENV_ID else JOINT_METRIC_COLUMNS


def columns(env: str = ENV_ID) -> tuple[str, ...]:
    """Columns of the results frame of a suite on ``env`` (:data:`COLUMNS` on the rig;
    the joint's hold :data:`JOINT_METRIC_COLUMNS`)."""
    return (COLUMNS[:5] + metric_columns(env) + COLUMNS[5 + len(METRIC_COLUMNS):])


# --- scoring --------------------------------------------------------------------------
def _tracking(t: np.ndarray, e: np.ndarray, x: np.ndarray, exp: Experiment
              ) -> dict[str, float]:
    """The tracking metrics of one run from its times, error and position (m)."""
    out = {
        "max_error_mm": metrics.max_error_mm(t, e, exp.max_error_from_s),
        "ss_error_mm": metrics.ss_error_mm(t, e, exp.ss_windows_s),
        "rmse_mm": metrics.rmse_mm(t, e, exp.rmse_from_s),
        "overshoot_mm": math.nan,
        "settling_time_s": math.nan,
    }
    if exp.is_step:
        out["overshoot_mm"] = metrics.overshoot_mm(
            t, x, exp.step_time_s, exp.step_from_m, exp.step_target_m
        )
        out["settling_time_s"] = metrics.settling_time_s(t, e, exp.step_time_s)
    return out


def score(trace: Trace | JointTrace, experiment: str | Experiment,
          params: PAMParams | JointPlant) -> dict[str, float]:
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

    A :class:`~pam_gym.eval.joint_runner.JointTrace` (PAM-Joint-v0) is scored by
    :func:`score_joint`.

    :param params: the plant's parameters (for the air used); a JointPlant for a
        JointTrace
    """
    exp = get_experiment(experiment)
    if isinstance(trace, JointTrace):
        return score_joint(trace, exp, params)
    u = trace.voltage[1:]
    out = _tracking(trace.t, trace.error, trace.x, exp)
    out["mean_abs_voltage_v"] = metrics.mean_abs_voltage_v(u)
    out["valve_reversals_per_s"] = metrics.valve_reversals_per_s(u, trace.duration_s)
    out["air_used_g"] = metrics.air_used_g(trace.spool_voltage, trace.pressure, trace.dt_s,
                                           params)
    return out


def score_joint(trace: JointTrace, experiment: str | Experiment,
                plant: JointPlant) -> dict[str, float]:
    """Every metric of :data:`JOINT_METRIC_COLUMNS` for one run on the joint.

    The tracking metrics are :func:`score`'s on the cable at the pulley: the error
    ``r (theta - theta_D)`` and the position ``x0 + r theta`` (muscle 1's contraction;
    :class:`~pam_gym.eval.joint_runner.JointTrace`), in mm, with the settling band
    0.1 mm of cable. The ``_deg`` columns are the same figures as angles: mm / (r in mm)
    rad, in degrees. Both valves count: ``mean_abs_voltage_v`` is the mean |u| over both
    valves' commands (per valve, as the rig's one), ``valve_reversals_per_s`` the two
    valves' reversals added, ``air_used_g`` the two muscles' supply air added (each
    :func:`pam_gym.eval.metrics.air_used_g` on its own spool and pressure).

    :param plant: the run's plant (its muscles: the air used)
    """
    exp = get_experiment(experiment)
    out = _tracking(trace.t, trace.error, trace.x, exp)
    u1, u2 = trace.voltage1[1:], trace.voltage2[1:]
    d = trace.duration_s
    out["mean_abs_voltage_v"] = metrics.mean_abs_voltage_v(np.concatenate([u1, u2]))
    out["valve_reversals_per_s"] = (metrics.valve_reversals_per_s(u1, d)
                                    + metrics.valve_reversals_per_s(u2, d))
    out["air_used_g"] = sum(
        metrics.air_used_g(spool, pressure, trace.dt_s, plant.muscle)
        for spool, pressure in ((trace.spool_voltage1, trace.pressure1),
                                (trace.spool_voltage2, trace.pressure2)))
    deg_per_mm = math.degrees(1e-3 / trace.r_m)
    for mm, deg in DEGREE_COLUMNS.items():
        out[deg] = out[mm] * deg_per_mm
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
    env: str = ENV_ID,
) -> tuple[list[Any], list[Experiment], Any]:
    """Check a suite's arguments before anything runs.

    :param env: ``PAM-Track-v0`` (default) or ``PAM-Joint-v0`` (:mod:`pam_gym.eval.envs`):
        the controllers must be the env's (a joint controller is refused on the rig, a
        rig controller on the joint, naming the joint's), the plant and fidelity the
        env's (:func:`pam_gym.eval.envs.resolve_plant`, ``resolve_lab``)
    :return: the controllers, the experiments, and the plant (a PAMParams, or a
        :class:`~pam_gym.eval.joint_runner.JointPlant` on the joint)
    :raises ValueError: an unknown controller or experiment, one given twice, seeds < 1,
        a bad fidelity, parameter set or control rate; the message says what is valid.
    """
    check_env(env)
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
        resolved = resolve_controllers(names, env, known)
        other = [(a, b) for a, b in zip(names, resolved, strict=True) if a != b]
        if other:
            raise ValueError(f"{other[0][0]!r} is a controller of the linear rig; on {env} "
                             f"pass {other[0][1]!r}")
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
    resolve_lab(env, fidelity)
    p = resolve_plant(env, params)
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
    env: str = ENV_ID,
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
    :param env: ``PAM-Track-v0`` (default) or ``PAM-Joint-v0``: on the joint the
        controllers are the joint's (``pismc_joint``, ...), ``params`` a joint's plant
        (:func:`pam_gym.eval.joint_runner.resolve_joint_plant`), ``fidelity`` ``lab``,
        ``ideal`` or a JointLabConfig, and the frame has :func:`columns` ``(env)``
        (:func:`score_joint`: mm of cable at the pulley and degrees)
    :raises ValueError: bad arguments, before anything runs (:func:`validate`)
    """
    from tqdm.auto import tqdm

    from pam_gym.eval.batched import DEFAULT_BATCH_SIZE, Job, Rig, check_batch_size, run_jobs

    ctrl_list, exps, p = validate(controllers, experiments, seeds, fidelity, params,
                                  control_hz, env)
    metric_names = metric_columns(env)
    build_env = make_env if env == ENV_ID else make_joint_env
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
            build_env(exp, fidelity, p if env != ENV_ID else params, control_hz).close()
        except Exception as err:  # noqa: BLE001  (reported, not lost)
            env_errors[exp.id] = f"building the env failed: {_one_line(err)}"
    lab = resolve_lab(env, fidelity)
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
                    row.update(dict.fromkeys(metric_names, math.nan))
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
    frame = pd.DataFrame(rows, columns=list(columns(env)))
    frame["seed"] = frame["seed"].astype("int64")
    settings = {
        "env": env,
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


def _metrics_of(frame: pd.DataFrame) -> tuple[str, ...]:
    """The metric columns a results frame holds (the rig's, or the joint's)."""
    return JOINT_METRIC_COLUMNS if DEGREE_COLUMNS["max_error_mm"] in frame else METRIC_COLUMNS


def summarize(frame: pd.DataFrame) -> pd.DataFrame:
    """Mean and spread over seeds per controller x experiment.

    Columns: ``controller, experiment, n_ok, n_failed, error`` (the first failure's
    message), and ``<metric>_mean``, ``<metric>_std`` (sample std, ddof = 1; NaN for a
    single seed) for every metric the frame holds (the joint's have the ``_deg`` ones),
    over the rows with status ``ok``. Rows keep the order of first appearance.
    """
    out = []
    for (ctrl, exp), g in frame.groupby(["controller", "experiment"], sort=False):
        ok = g[g["status"] == "ok"]
        failed = g[g["status"] != "ok"]
        row: dict[str, Any] = {
            "controller": ctrl, "experiment": exp, "n_ok": len(ok), "n_failed": len(failed),
            "error": failed["error"].iloc[0] if len(failed) else "",
        }
        for m in _metrics_of(frame):
            vals = ok[m].to_numpy(dtype=float)  # a NaN (e.g. never settled) stays NaN
            row[f"{m}_mean"] = float(vals.mean()) if vals.size else math.nan
            row[f"{m}_std"] = float(vals.std(ddof=1)) if vals.size > 1 else math.nan
        out.append(row)
    return pd.DataFrame(out)
