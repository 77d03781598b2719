"""Several training seeds of an agent, aggregated: interquartile mean and 95 % interval.

An RL agent is one draw from its training: a second seed of the same algorithm and budget
can track several times worse. A claim about an algorithm therefore rests on several
training seeds, summarised as in Agarwal et al., "Deep RL at the edge of the statistical
precipice" (NeurIPS 2021, the ``rliable`` library): for one experiment and one figure, the
scores form a matrix ``(training seeds, evaluation seeds)``, and

- the **IQM** is the interquartile mean of all its entries: the mean of the middle 50 %
  (``scipy.stats.trim_mean(scores, 0.25, axis=None)``, rliable's ``aggregate_iqm``,
  written out in NumPy so that pam-eval imports no more than it did),
  robust to one bad seed yet using more than the median;
- the **95 % interval** is the stratified percentile bootstrap: each of
  :data:`BOOTSTRAP_REPS` replicates resamples the training seeds with replacement
  within each evaluation seed (the strata: a column is resampled on its own), and the
  interval is the 2.5 and 97.5 percentiles of the replicates' IQMs (rliable's
  ``StratifiedBootstrap`` with ``method="percentile"``).

The resampling is this module's own (numpy, a fixed seed: the same scores give the same
interval bit for bit): rliable 1.2 pins ``arch < 8``, whose 7.x releases do not import
under pandas 3 (this project's environment), and arch 8 changed the bootstrap's
arguments rliable passes. The computation is the one above, checked on hand-countable
numbers in ``tests/test_aggregate.py``.

A classical controller is deterministic given the evaluation seed: it has one
"training seed", and its IQM and interval are over the evaluation seeds alone.

Labels: a policy family's seeds are scored as ``<family>@<seed>`` (``ppo@3``,
``pismc+ppo@0``: :func:`pam_gym.baselines.files.shipped_seeds`; the families are
:data:`pam_gym.baselines.families.FAMILIES`), and :func:`family` maps a label to its
family, so the rows of a pam-eval ``results.csv`` group by family.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = [
    "BOOTSTRAP_REPS",
    "BOOTSTRAP_SEED",
    "CONFIDENCE",
    "FIGURES",
    "family",
    "iqm",
    "iqm_interval",
    "aggregate_frame",
    "aggregate_table",
    "format_interval",
    "seed_specs",
    "write_aggregate",
]

#: Bootstrap replicates per interval.
BOOTSTRAP_REPS = 2000
#: Seed of the bootstrap's generator.
BOOTSTRAP_SEED = 0
#: Coverage of the interval.
CONFIDENCE = 0.95
#: The figures aggregated: the paper's Table 4 pair (max error, steady-state error), mm.
FIGURES = ("max_error_mm", "ss_error_mm")


def family(label: str) -> str:
    """The family of a seed's label: ``"ppo@3"`` -> ``"ppo"``; other labels as they are."""
    return label.split("@", 1)[0]


def _trimmed_means(rows: np.ndarray) -> np.ndarray:
    """The 25 % trimmed mean of each row of a 2-D array: sorted, ``int(0.25 n)`` entries
    cut from each end, the rest averaged (``scipy.stats.trim_mean(row, 0.25)``)."""
    n = rows.shape[1]
    cut = int(0.25 * n)
    return np.sort(rows, axis=1)[:, cut:n - cut].mean(axis=1)


def iqm(scores: np.ndarray) -> float:
    """Interquartile mean of every entry of ``scores`` (the mean of the middle 50 %)."""
    return float(_trimmed_means(np.asarray(scores, dtype=np.float64).reshape(1, -1))[0])


def iqm_interval(scores: Sequence[Sequence[float]] | np.ndarray, *,
                 reps: int = BOOTSTRAP_REPS, confidence: float = CONFIDENCE,
                 seed: int = BOOTSTRAP_SEED) -> tuple[float, float, float]:
    """``(IQM, low, high)`` of a ``(runs, tasks)`` matrix (module docs).

    :param scores: rows = training seeds, columns = evaluation seeds (a 1-D array is one
        column: runs of a single task), every entry finite.
    :param reps: bootstrap replicates. :param confidence: coverage, in (0, 1).
    :param seed: the bootstrap's generator seed.
    :raises ValueError: an empty matrix, a non-finite entry, or a bad ``reps`` or
        ``confidence``.
    """
    arr = np.asarray(scores, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.size == 0:
        raise ValueError(f"scores of shape {arr.shape}: pass a non-empty (runs, tasks) matrix")
    if not np.isfinite(arr).all():
        raise ValueError("scores hold a NaN or inf; drop the failed runs before aggregating")
    if isinstance(reps, bool) or not isinstance(reps, int) or reps < 1:
        raise ValueError(f"reps = {reps!r} must be an integer >= 1")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence = {confidence!r} must lie in (0, 1), e.g. 0.95")
    n_runs, n_tasks = arr.shape
    rng = np.random.default_rng(seed)
    # replicate r, run i, task j: a run index drawn within task j's column
    idx = rng.integers(0, n_runs, size=(reps, n_runs, n_tasks))
    samples = np.take_along_axis(np.broadcast_to(arr, (reps, n_runs, n_tasks)), idx, axis=1)
    boot = _trimmed_means(samples.reshape(reps, -1))
    tail = 50.0 * (1.0 - confidence)
    low, high = np.percentile(boot, [tail, 100.0 - tail])
    return iqm(arr), float(low), float(high)


def aggregate_frame(frame: Any, figures: Sequence[str] = FIGURES) -> Any:
    """The IQM and interval of each family, experiment and figure of a pam-eval frame.

    :param frame: ``SuiteResult.frame`` or a read ``results.csv``: one row per
        controller label, experiment and evaluation seed (columns ``controller``,
        ``experiment``, ``seed``, ``status`` and the figures).
    :return: a DataFrame with columns ``family``, ``experiment``, ``figure``, ``iqm``,
        ``low``, ``high``, ``n_training_seeds``, ``n_eval_seeds`` and ``labels`` (the
        seeds' labels, space-separated), in the frame's order; failed runs are left out
        (a figure no run of a family produced is left out).
    """
    import pandas as pd

    ok = frame[frame["status"] == "ok"]
    rows = []
    families = list(dict.fromkeys(family(c) for c in frame["controller"]))
    for fam in families:
        part = ok[ok["controller"].map(family) == fam]
        labels = list(dict.fromkeys(part["controller"]))
        for exp in dict.fromkeys(part["experiment"]):
            sub = part[part["experiment"] == exp]
            for fig in figures:
                if fig not in sub or sub[fig].isna().all():
                    continue
                wide = sub.pivot_table(index="controller", columns="seed", values=fig,
                                       aggfunc="first").reindex(labels).dropna(axis=1)
                wide = wide.dropna(axis=0)
                if wide.size == 0:
                    continue
                scores = wide.to_numpy()
                if scores.shape[0] == 1:  # one run (a classical controller): over the
                    scores = scores.T     # evaluation seeds, resampled as the runs
                m, lo, hi = iqm_interval(scores)
                rows.append({"family": fam, "experiment": exp, "figure": fig, "iqm": m,
                             "low": lo, "high": hi, "n_training_seeds": wide.shape[0],
                             "n_eval_seeds": wide.shape[1], "labels": " ".join(wide.index)})
    return pd.DataFrame(rows, columns=["family", "experiment", "figure", "iqm", "low", "high",
                                       "n_training_seeds", "n_eval_seeds", "labels"])


def format_interval(m: float, low: float, high: float, digits: int = 3) -> str:
    """``"IQM [low, high]"``, e.g. ``"0.152 [0.140, 0.171]"`` (mm)."""
    if not all(math.isfinite(v) for v in (m, low, high)):
        return "-"
    return f"{m:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def aggregate_table(agg: Any) -> str:
    """A markdown table of :func:`aggregate_frame`: one row per family, one column per
    experiment and figure, each cell "IQM [low, high]" in mm, and the seeds counted."""
    short = {"max_error_mm": "max", "ss_error_mm": "S.S."}
    cols = list(dict.fromkeys(zip(agg["experiment"], agg["figure"], strict=True)))
    header = ["controller", "training seeds"] + [f"{e} {short.get(f, f)}" for e, f in cols]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for fam in dict.fromkeys(agg["family"]):
        part = agg[agg["family"] == fam]
        cells = {(r.experiment, r.figure): format_interval(r.iqm, r.low, r.high)
                 for r in part.itertuples()}
        n = int(part["n_training_seeds"].max())
        lines.append("| " + " | ".join([fam, str(n)] + [cells.get(c, "-") for c in cols]) + " |")
    return "\n".join(lines)


def seed_specs(names: Sequence[str], overrides: dict[str, dict[str, Any]]
               ) -> tuple[list[Any], dict[str, list[str]]]:
    """pam-eval's controller names with each policy family's shipped seeds spelled out.

    A policy family (:data:`pam_gym.baselines.families.FAMILIES`: ``ppo``, ``ppo_rig``,
    ``pismc+ppo``, ...) with shipped seed folders
    (:func:`pam_gym.baselines.files.shipped_seeds`) and no ``--model`` becomes one
    ``("<family>@<s>", factory)`` pair per seed; ``ppo@3`` becomes that seed's pair; a
    family that ships only its one agent stays as it is, and one with nothing shipped is
    refused (the message names its folder and how to train and ship it); every other
    name stays as it is. Each seed's model is built once here, so a broken one stops the
    command before anything runs.

    :param names: the ``--controller`` names. :param overrides: their overrides (a name
        with a ``model_path`` is not expanded).
    :return: ``(specs for run_suite, {family: its seeds' labels})`` for the expanded ones.
    :raises ValueError: ``family@s`` of an unknown family, a seed that is not shipped, a
        ``--model`` given to a seed label, or a seed's model that does not load.
    :raises FileNotFoundError: a family with nothing shipped.
    """
    from functools import partial

    from pam_gym.baselines.families import FAMILIES, FAMILY_NAMES
    from pam_gym.baselines.files import (
        seed_label,
        shipped_model_folder,
        shipped_seed_folder,
        shipped_seeds,
    )

    specs: list[Any] = []
    expanded: dict[str, list[str]] = {}
    for name in names:
        fam, at, seed_text = name.partition("@")
        if at:
            if fam not in FAMILIES:
                raise ValueError(f"{name!r}: {fam!r} is not a trained policy family; the "
                                 f"form <family>@<seed> takes one of {', '.join(FAMILY_NAMES)}")
            if not seed_text.isdigit() or (seed_text != "0" and seed_text.startswith("0")):
                raise ValueError(f"{name!r}: the seed {seed_text!r} must be a whole number, "
                                 f"e.g. {fam}@3")
            if overrides.get(name):
                raise ValueError(f"{name!r} names a shipped seed; --model applies to {fam!r}")
            seeds = [int(seed_text)]
        elif name in FAMILIES and "model_path" not in overrides.get(name, {}):
            seeds = shipped_seeds(name)
            if not seeds:
                shipped_model_folder(name)  # nothing shipped at all: refused here
                specs.append(name)
                continue
        else:
            specs.append(name)
            continue
        for s in seeds:
            label = seed_label(fam, s)
            folder = shipped_seed_folder(fam, s)
            from pam_gym import controllers

            factory = partial(controllers.make, fam, model_path=str(folder))
            factory()  # built once now: a model that does not load stops the command here
            specs.append((label, factory))
            expanded.setdefault(fam, []).append(label)
    return specs, expanded


def write_aggregate(agg: Any, out: Any, command: str | None = None) -> list[Any]:
    """Write ``aggregate.csv`` (:func:`aggregate_frame`) and ``aggregate.md`` (its table,
    the method and the command) into ``out``; returns the two paths."""
    from pathlib import Path

    out = Path(out)
    csv = out / "aggregate.csv"
    agg.to_csv(csv, index=False)
    md = out / "aggregate.md"
    lines = ["# Over training seeds", ""]
    if command:
        lines += ["```text", command, "```", ""]
    lines += ["Interquartile mean [95 % stratified bootstrap interval] of each figure, mm, "
              f"over training seeds x evaluation seeds ({BOOTSTRAP_REPS} replicates, "
              "training seeds resampled within each evaluation seed; "
              "`pam_gym.eval.aggregate`). A classical controller has one result per "
              "evaluation seed: its interval is over those.", "", aggregate_table(agg), ""]
    md.write_text("\n".join(lines))
    return [csv, md]
