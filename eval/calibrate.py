"""``pam-calibrate``: the bench's one calibration, against the only hardware data there is.

The paper's hardware gives eight figures for its PISMC (Table 4's six, and the text's
step: "no overshoot", "sub 100 um accuracy in less than 0.5 s"). Several quantities of
the simulated rig are chosen rather than measured (the docs' model page says which and
why): the mechanics' damping ``c`` and stiffness ``k``, the pressure-proportional
friction ``mu``, the valve's discharge coefficient ``Cf``, PISMC's restoration constant
``G`` (``gain_v_per_m_s3``) and the position sensor's white noise. This command fits
those, and only those, once, with PISMC at the paper's gains (Table 3), so that every
other controller then meets the calibrated plant with no change of its own.

**Objective.** For a candidate, PISMC runs the five experiments over ``seeds`` seeds
(0 .. seeds-1) and each figure is averaged over them. Each target contributes a squared
log ratio, and J is their mean (dimensionless; 0 = every target met):

- the six Table 4 figures (max error of the four tracking experiments, steady-state
  error of ``poly7_rest`` and of the ``step``): ``ln^2(measured / paper)``, so 25 % off
  either way costs about 0.05;
- the step's overshoot, at most 0.1 mm ("no overshoot", read at the 0.1 mm band the
  text quotes): ``ln^2(max(overshoot, 0.1 mm) / 0.1 mm)``;
- the step's settling time into the 0.1 mm band, at most 0.5 s:
  ``ln^2(max(t_settle, 0.5 s) / 0.5 s)``; a step that never settles counts as settling
  at the end of the run.

A candidate whose plant is refused or on which PISMC fails scores :data:`FAILED_J`.

**Search.** Optuna's TPE sampler (seeded; the shipped values are the first trial) over
the quantities of :data:`DEFAULT_FREE` (``--free`` chooses others of :data:`SPACE`), in
the ranges in which each is plausible (their reasons are in :data:`SPACE`);
``--storage sqlite:///FILE`` keeps the study so that an interrupted run continues where
it stopped. The default budget is :data:`DEFAULT_TRIALS` trials of
:data:`DEFAULT_SEEDS` seeds. Each trial's eight figures are kept with it
(``trials.csv``).

**Lab.** ``pam-calibrate --fidelity lab`` reruns the lab tier's calibration, where
only the position noise is free (:mod:`pam_gym.eval.calibration`: a grid over 0-8 um).

Outputs (``--out DIR``, a folder of this command's own): ``calibration.json`` (the
calibrated values, objective, budget, command), ``residuals.csv`` and ``residuals.md``
(every target: paper, shipped values, calibrated, ratio, and the range of the ratio over
the trials near the best) and ``trials.csv`` (every trial and its eight figures).
"""

from __future__ import annotations

import contextlib
import json
import math
import shlex
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from pam_gym.eval.paper import PAPER_STEP, TABLE4

__all__ = ["DEFAULT_FREE", "DEFAULT_SEEDS", "DEFAULT_TRIALS", "FAILED_J", "NEAR_BEST",
           "SPACE", "TARGETS", "Calibration", "Quantity", "Target", "calibrate",
           "candidate_setup", "main", "near_best_ranges", "objective", "residuals"]

DEFAULT_TRIALS = 300
"""Trials of the default budget."""

DEFAULT_SEEDS = 3
"""Evaluation seeds per trial (0 .. 2)."""

FAILED_J = 100.0
"""J of a candidate whose plant is refused or on which PISMC fails (dimensionless)."""

SETTLING_LIMIT_S = PAPER_STEP["settling_time_s"]
OVERSHOOT_LIMIT_MM = 0.1


@dataclass(frozen=True)
class Target:
    """One hardware figure the calibration aims at.

    :param experiment: experiment id
    :param metric: column of the evaluation frame (mm or s)
    :param value: the paper's figure (mm or s)
    :param kind: ``"match"``: ``ln^2(measured / value)``; ``"at_most"``:
        ``ln^2(max(measured, value) / value)`` (the paper gives a bound)
    """

    experiment: str
    metric: str
    value: float
    kind: str

    @property
    def label(self) -> str:
        """``experiment metric`` as the residual table prints it."""
        return f"{self.experiment} {self.metric}"

    def cost(self, measured: float) -> float:
        """This target's term of J for a measured figure (NaN: the term of a step that
        never settles, measured as the value's 100-fold)."""
        if not math.isfinite(measured):
            measured = 100.0 * self.value
        if self.kind == "at_most":
            return math.log(max(measured, self.value) / self.value) ** 2
        return math.log(max(measured, 1e-9) / self.value) ** 2


def _table4_targets() -> tuple[Target, ...]:
    out = []
    for exp_id, fig in TABLE4.items():
        if fig.max_error_mm is not None:
            out.append(Target(exp_id, "max_error_mm", fig.max_error_mm, "match"))
        if fig.ss_error_mm is not None:
            out.append(Target(exp_id, "ss_error_mm", fig.ss_error_mm, "match"))
    return tuple(out)


TARGETS: tuple[Target, ...] = (
    *_table4_targets(),
    Target("step", "overshoot_mm", OVERSHOOT_LIMIT_MM, "at_most"),
    Target("step", "settling_time_s", SETTLING_LIMIT_S, "at_most"),
)
"""The eight targets: Table 4's six figures, the step's overshoot and settling."""


@dataclass(frozen=True)
class Quantity:
    """One calibrated quantity and the range it is searched in.

    :param name: its name in ``calibration.json``
    :param unit: the unit of ``low``/``high`` (as a user reads it)
    :param low: lower bound, in ``unit``
    :param high: upper bound, in ``unit``
    :param log: search on a log scale
    :param to_si: factor from ``unit`` to the SI value the bench uses
    :param where: ``"params"`` (a PAMParams field of the same name), ``"noise"`` (the
        position sensor's white noise) or ``"pismc"`` (a PISMC gain)
    :param field: the field it sets there
    :param why: why the range is what it is
    """

    name: str
    unit: str
    low: float
    high: float
    log: bool
    to_si: float
    where: str
    field: str
    why: str


SPACE: tuple[Quantity, ...] = (
    Quantity("c", "N s/mm", 0.2, 2.0, True, 1e3, "params", "c",
             "identified three-element PAM damping is of the order 1 N s/mm; shipped 1.31"),
    Quantity("k", "N/mm", 5.0, 15.0, False, 1e3, "params", "k",
             "the DMSP-20 force-map fit gives 9.5; above about 15 the muscle cannot hold "
             "the top of the paper's stroke at supply pressure"),
    Quantity("mu", "mm s", 0.05, 5.0, True, 1e-3, "params", "mu",
             "shipped 1.51 (a tenth of the printed 15.1, which cannot slew 40 mm/s)"),
    Quantity("Cf", "1", 0.3, 0.8, False, 1.0, "params", "Cf",
             "sharp-edged orifices 0.6-0.8; the printed 0.28-0.29 vents too slowly"),
    Quantity("G", "V/(m/s^3)", 3e-4, 3e-3, True, 1.0, "pismc", "gain_v_per_m_s3",
             "the restoration constant, shipped 1e-3; a decade around it"),
    Quantity("position_noise", "um", 0.0, 8.0, False, 1e-6, "noise", "position_noise_m",
             "the lab tier's calibration gives 3.5; the quantum alone is 9.69 um"),
)
"""What can be calibrated, and in which ranges."""

DEFAULT_FREE: tuple[str, ...] = ("c", "k", "mu", "Cf")
"""What ``pam-calibrate`` searches by default: the plant's chosen mechanics and valve.
PISMC's G and the position noise keep the values the lab tier's calibration gave them,
so that PISMC and the sensors are the same on both tiers (``--free`` frees them)."""


def candidate_setup(values: Mapping[str, float], fidelity: Any, params: Any
                    ) -> tuple[Any, Any, dict[str, float]]:
    """The plant, the fidelity and PISMC's overrides a candidate stands for.

    :param values: quantity name -> value in its :attr:`Quantity.unit`; missing names
        keep the base value
    :param fidelity: the base fidelity (name or config object with ``replace``)
    :param params: the base plant (preset name, PAMParams or None)
    :return: ``(PAMParams, fidelity config, {gain: value})``
    :raises ValueError: an unknown quantity name, or a plant the bench refuses
    """
    from pam_gym.eval.suite import resolve_fidelity, resolve_params

    unknown = sorted(set(values) - {q.name for q in SPACE})
    if unknown:
        raise ValueError(f"calibration quantities {unknown} are unknown; the quantities "
                         f"are {[q.name for q in SPACE]}")
    plant = resolve_params(params)
    tier = resolve_fidelity(fidelity)
    gains: dict[str, float] = {}
    plant_changes: dict[str, float] = {}
    for q in SPACE:
        if q.name not in values:
            continue
        si = float(values[q.name]) * q.to_si
        if q.where == "params":
            plant_changes[q.field] = si
        elif q.where == "noise":
            tier = tier.replace(**{q.field: si})
        else:
            gains[q.field] = si
    if plant_changes:
        plant = plant.replace(**plant_changes)
    return plant, tier, gains


def shipped_values(fidelity: Any, params: Any) -> dict[str, float]:
    """Every quantity of :data:`SPACE` as the bench ships it, in its unit."""
    from pam_gym.controllers.pismc import PISMCGains
    from pam_gym.eval.suite import resolve_fidelity, resolve_params

    plant, tier = resolve_params(params), resolve_fidelity(fidelity)
    out = {}
    for q in SPACE:
        if q.where == "params":
            si = getattr(plant, q.field)
        elif q.where == "noise":
            si = getattr(tier, q.field)
        else:
            si = getattr(PISMCGains(), q.field)
        out[q.name] = float(si) / q.to_si
    return out


def measure(values: Mapping[str, float], fidelity: Any, params: Any, seeds: int
            ) -> dict[str, float]:
    """PISMC at the paper's gains on the candidate's rig: every target's figure, each
    the mean over seeds 0 .. seeds-1 (mm or s, keyed by :attr:`Target.label`).

    :raises RuntimeError: PISMC failed on some experiment and seed (the message says
        which)
    """
    from pam_gym.eval.suite import evaluate

    plant, tier, gains = candidate_setup(values, fidelity, params)
    frame = evaluate(["pismc"], sorted({t.experiment for t in TARGETS}), seeds=seeds,
                     fidelity=tier, params=plant, controller_overrides={"pismc": gains},
                     progress=False, on_failure="record")
    bad = frame[frame["status"] != "ok"]
    if len(bad):
        row = bad.iloc[0]
        raise RuntimeError(f"pismc failed on {row['experiment']} seed {row['seed']}: "
                           f"{row['error']}")
    out = {}
    for t in TARGETS:
        col = frame.loc[frame["experiment"] == t.experiment, t.metric].to_numpy(float)
        out[t.label] = math.nan if np.isnan(col).any() else float(col.mean())
    return out


def objective(measured: Mapping[str, float]) -> float:
    """J: the mean over :data:`TARGETS` of each target's cost (module docs)."""
    return float(np.mean([t.cost(measured[t.label]) for t in TARGETS]))


NEAR_BEST = 2.0
"""A trial is near the best when its J is at most this many times the best J."""


def residuals(shipped: Mapping[str, float], calibrated: Mapping[str, float],
              trials: pd.DataFrame | None = None) -> pd.DataFrame:
    """The residual table: one row per target with the paper's figure, the figures with
    the shipped and the calibrated values, the calibrated one's ratio to the paper and
    its cost (its term of J). With the study's ``trials`` (their ``value`` and
    ``user_attrs_<target>`` columns), also the range of each target's ratio over the
    trials near the best (J <= :data:`NEAR_BEST` x the best): how tightly the
    calibration pins each figure, and how close to the paper's any good fit comes."""
    near = None
    if trials is not None and len(trials):
        done = trials[np.isfinite(trials["value"].to_numpy(float))]
        near = done[done["value"] <= NEAR_BEST * done["value"].min()]
    rows = []
    for t in TARGETS:
        m = calibrated[t.label]
        row = {"target": t.label, "kind": "= paper" if t.kind == "match" else "<= paper",
               "paper": t.value, "shipped": shipped[t.label], "calibrated": m,
               "ratio": m / t.value if math.isfinite(m) else math.nan,
               "cost": t.cost(m)}
        col = f"user_attrs_{t.label}"
        if near is not None and col in near:
            ratios = near[col].to_numpy(float) / t.value
            row["near_best_ratio_min"] = float(np.nanmin(ratios))
            row["near_best_ratio_max"] = float(np.nanmax(ratios))
        rows.append(row)
    return pd.DataFrame(rows)


def near_best_ranges(trials: pd.DataFrame) -> pd.DataFrame:
    """Over the trials near the best (J <= :data:`NEAR_BEST` x the best J): the range of
    every searched quantity (its ``params_<name>`` column), one row each, with the
    number of such trials. A wide range means the targets do not pin the quantity."""
    done = trials[np.isfinite(trials["value"].to_numpy(float))]
    near = done[done["value"] <= NEAR_BEST * done["value"].min()]
    units = {q.name: q.unit for q in SPACE}
    rows = []
    for col in [c for c in trials.columns if c.startswith("params_")]:
        name = col[len("params_"):]
        rows.append({"quantity": name, "unit": units.get(name, ""),
                     "near_best_min": float(near[col].min()),
                     "near_best_max": float(near[col].max()), "trials": len(near)})
    return pd.DataFrame(rows)


@dataclass(frozen=True)
class Calibration:
    """What :func:`calibrate` found.

    :param best: the calibrated values, quantity name -> value in its unit
    :param best_j: their J
    :param shipped: the shipped values (the first trial)
    :param shipped_j: their J
    :param residuals: :func:`residuals` of the shipped and the calibrated values
    :param trials: one row per trial (number, J, every quantity, state)
    """

    best: dict[str, float]
    best_j: float
    shipped: dict[str, float]
    shipped_j: float
    residuals: pd.DataFrame
    trials: pd.DataFrame


def calibrate(fidelity: Any = "rig", params: Any = None, trials: int = DEFAULT_TRIALS,
              seeds: int = DEFAULT_SEEDS, sampler_seed: int = 0, storage: str | None = None,
              study_name: str = "pam-calibrate",
              on_trial: Callable[[int, float], None] | None = None,
              free: Sequence[str] | None = None) -> Calibration:
    """Fit :data:`SPACE` to :data:`TARGETS` with Optuna's TPE (module docs).

    :param fidelity: the rig tier the plant runs at (its other elements as they ship)
    :param params: the base plant (preset name or PAMParams; None: the default preset)
    :param trials: total trials of the study (a resumed study runs only the missing ones)
    :param seeds: evaluation seeds per trial
    :param sampler_seed: TPE's seed (same seed, same storage state: same trials)
    :param storage: an Optuna storage URL (``sqlite:///calibration.db``) or None (memory)
    :param study_name: the study's name in ``storage``
    :param on_trial: called after each trial with (trial number, J)
    :param free: the quantities searched (names of :data:`SPACE`; None:
        :data:`DEFAULT_FREE`); the others keep their shipped values
    :raises ValueError: trials or seeds below 1, or an unknown or repeated quantity
    """
    from pam_gym.extras import require_extra

    require_extra("tune", "pam-calibrate")
    import optuna
    for name, value in (("trials", trials), ("seeds", seeds)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} = {value!r} must be an integer >= 1")
    names = [q.name for q in SPACE]
    free = list(DEFAULT_FREE if free is None else free)
    if not free or len(set(free)) != len(free) or set(free) - set(names):
        raise ValueError(f"free = {free!r} must name each searched quantity once, out of "
                         f"{names}")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    sampler = optuna.samplers.TPESampler(seed=sampler_seed)
    study = optuna.create_study(study_name=study_name, storage=storage, sampler=sampler,
                                direction="minimize", load_if_exists=True)
    shipped = shipped_values(fidelity, params)
    if not study.trials:
        study.enqueue_trial({k: v for k, v in shipped.items() if k in free})

    def run(trial: Any) -> float:
        values = dict(shipped)
        values.update({q.name: trial.suggest_float(q.name, q.low, q.high,
                                                   log=q.log and q.low > 0)
                       for q in SPACE if q.name in free})
        try:
            measured = measure(values, fidelity, params, seeds)
            for label, value in measured.items():
                trial.set_user_attr(label, value)
            j = objective(measured)
        except (RuntimeError, ValueError) as err:
            trial.set_user_attr("error", str(err))
            j = FAILED_J
        if on_trial is not None:
            on_trial(trial.number, j)
        return j

    done = sum(t.state.is_finished() for t in study.trials)
    if trials > done:
        study.optimize(run, n_trials=trials - done)
    best = dict(shipped)
    best.update({k: float(v) for k, v in study.best_params.items()})
    m_best = measure(best, fidelity, params, seeds)
    m_shipped = measure(shipped, fidelity, params, seeds)
    table = study.trials_dataframe(attrs=("number", "value", "params", "user_attrs",
                                          "state"))
    return Calibration(best=best, best_j=objective(m_best), shipped=shipped,
                       shipped_j=objective(m_shipped),
                       residuals=residuals(m_shipped, m_best, table), trials=table)


def _markdown(frame: pd.DataFrame) -> str:
    cols = list(frame.columns)
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, row in frame.iterrows():
        cells = [f"{v:.4g}" if isinstance(v, float) else str(v) for v in row]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write(result: Calibration, out: Path, meta: Mapping[str, Any]) -> list[Path]:
    """Write the calibration's files into ``out`` (see the module docs); return them."""
    units = {q.name: q.unit for q in SPACE}
    doc = {"calibrated": result.best, "units": units, "objective": result.best_j,
           "shipped": result.shipped, "shipped_objective": result.shipped_j, **meta}
    files = {"calibration.json": json.dumps(doc, indent=2) + "\n",
             "residuals.md": _markdown(result.residuals)}
    paths = []
    for name, text in files.items():
        (out / name).write_text(text)
        paths.append(out / name)
    result.residuals.to_csv(out / "residuals.csv", index=False)
    result.trials.to_csv(out / "trials.csv", index=False)
    return [*paths, out / "residuals.csv", out / "trials.csv"]


def main(argv: Sequence[str] | None = None) -> int:
    """``pam-calibrate``: run the calibration, print the residual table, write ``--out``."""
    from pam_gym.cli_args import ArgumentParser, int_at_least

    parser = ArgumentParser(prog="pam-calibrate", description=__doc__.split("\n\n")[0])
    parser.add_argument("--fidelity", default="rig",
                        help="rig (default: fit c, k, mu, Cf, G and the noise) or lab "
                             "(the lab tier's noise-only grid)")
    parser.add_argument("--params", default=None, help="base plant preset (default: "
                        "the default preset)")
    parser.add_argument("--trials", type=int_at_least(1), default=DEFAULT_TRIALS,
                        help=f"total Optuna trials (default {DEFAULT_TRIALS})")
    parser.add_argument("--seeds", type=int_at_least(1), default=None,
                        help=f"evaluation seeds per trial (default {DEFAULT_SEEDS}; "
                             "lab: per noise level, default 10)")
    parser.add_argument("--sampler-seed", type=int_at_least(0), default=0,
                        help="TPE's seed (default 0)")
    parser.add_argument("--storage", default=None,
                        help="Optuna storage URL, e.g. sqlite:///calibration.db: an "
                             "interrupted calibration continues where it stopped")
    parser.add_argument("--study-name", default="pam-calibrate",
                        help="the study's name in --storage (default pam-calibrate)")
    parser.add_argument("--free", default=None,
                        help="comma-separated quantities to search, of "
                             + ",".join(q.name for q in SPACE) + " (default "
                             + ",".join(DEFAULT_FREE) + "); the others keep their "
                             "shipped values")
    parser.add_argument("--out", type=Path, default=None,
                        help="folder for calibration.json, residuals.csv/.md, trials.csv")
    parser.add_argument("--summarize", type=Path, default=None, metavar="DIR",
                        help="run nothing: print the range of every searched quantity "
                             "over the near-best trials of DIR/trials.csv")
    args = parser.parse_args(argv)
    if args.summarize is not None:
        path = args.summarize / "trials.csv"
        if not path.is_file():
            parser.error(f"--summarize {str(args.summarize)!r}: no trials.csv there; pass "
                         "a folder pam-calibrate --out wrote")
        table = near_best_ranges(pd.read_csv(path))
        print(f"{path}: the searched quantities over the trials with J <= "
              f"{NEAR_BEST:g} x the best")
        print(table.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
        return 0
    if args.fidelity == "lab":
        from pam_gym.eval.calibration import main as lab_main

        return lab_main(["--seeds", str(10 if args.seeds is None else args.seeds)])
    if args.seeds is None:
        args.seeds = DEFAULT_SEEDS
    from pam_gym.eval.suite import resolve_fidelity, resolve_params

    try:
        resolve_fidelity(args.fidelity), resolve_params(args.params)
    except (TypeError, ValueError) as err:
        parser.error(str(err))
    free = None if args.free is None else [n.strip() for n in args.free.split(",")]
    names = [q.name for q in SPACE]
    if free is not None and (not all(free) or len(set(free)) != len(free)
                             or set(free) - set(names)):
        parser.error(f"--free {args.free!r}: must list quantities of {','.join(names)}, "
                     "each once, e.g. --free c,k,mu,Cf")
    from pam_gym.eval.folder_owner import own_folder

    meta = {"fidelity": args.fidelity, "params": args.params, "trials": args.trials,
            "free": free or list(DEFAULT_FREE),
            "seeds": args.seeds, "sampler_seed": args.sampler_seed,
            "command": shlex.join(["pam-calibrate", *(sys.argv[1:] if argv is None
                                                      else argv)])}
    try:
        import pam_gym

        meta["version"] = pam_gym.__version__
    except AttributeError:
        pass

    def progress(number: int, j: float) -> None:
        print(f"trial {number:4d}  J = {j:.4f}", file=sys.stderr, flush=True)

    def run() -> int:
        result = calibrate(args.fidelity, args.params, args.trials, args.seeds,
                           args.sampler_seed, args.storage, args.study_name, progress,
                           free)
        print(f"{args.fidelity} tier, PISMC at the paper's gains, seeds 0-{args.seeds - 1}, "
              f"{args.trials} trials: J {result.shipped_j:.4f} shipped -> "
              f"{result.best_j:.4f} calibrated")
        for q in SPACE:
            print(f"  {q.name:15s} {result.shipped[q.name]:10.4g} -> "
                  f"{result.best[q.name]:10.4g} {q.unit}")
        print(result.residuals.to_string(index=False, float_format=lambda v: f"{v:.4f}"))
        if args.out is not None:
            for path in write(result, args.out, meta):
                print(f"wrote {path}")
        return 0

    with contextlib.ExitStack() as stack:
        if args.out is not None:
            try:
                stack.enter_context(own_folder(args.out, "calibration"))
            except ValueError as err:
                parser.error(str(err))
        return run()


if __name__ == "__main__":
    raise SystemExit(main())
