"""Figures of a robustness study (matplotlib, Agg backend, PNG).

- :func:`plot_distributions`: per experiment, the headline error of every sampled plant,
  a box per controller (box: quartiles; whiskers: 5th to 95th percentile; dots: every
  sample; diamond: the nominal plant); the number of failed cases under each name.
- :func:`plot_sweep`: per experiment, the headline error against the swept quantity,
  one curve per controller; a failed case is a cross on the top edge; the dotted line
  is the nominal value.
- :func:`plot_worst`: per experiment, each controller's worst sample re-run and drawn
  like the suite's figures (:func:`pam_gym.eval.plots.plot_experiment`): position and reference
  above, error below.
- :func:`save_figures`: all of them into the study's folder; :func:`overview_figure`
  picks the first figure by the study's class (``functools.singledispatch``).

"Headline error": the max error, or the steady-state error for the step
(:func:`pam_gym.eval.cases.primary_metric`).
"""

from __future__ import annotations

import dataclasses
import math
from functools import singledispatch
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from pam_gym.eval.cases import NOMINAL_POINT, Case, primary_metric, trace_case  # noqa: E402
from pam_gym.eval.envs import quantities  # noqa: E402
from pam_gym.eval.experiments import get_experiment  # noqa: E402
from pam_gym.eval.robustness import StudyResult  # noqa: E402
from pam_gym.eval.studies import MonteCarloStudy, Study, SweepStudy  # noqa: E402

__all__ = ["overview_figure", "plot_distributions", "plot_sweep", "plot_worst",
           "save_figures", "worst_cases"]

_LOG_SPREAD = 20.0  # max/min ratio of the plotted errors above which the axis is log
_LABEL = {"max_error_mm": "max error (mm)", "ss_error_mm": "S.S. error (mm)"}


def _colors(n: int) -> list:
    cmap = plt.get_cmap("tab10")
    return [cmap(i % 10) for i in range(n)]


def _grid(n: int) -> tuple[Figure, list]:
    ncols = min(n, 3)
    nrows = math.ceil(n / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(4.4 * ncols, 3.6 * nrows),
                             layout="constrained", squeeze=False)
    flat = list(axes.ravel())
    for ax in flat[n:]:
        ax.set_visible(False)
    return fig, flat[:n]


def _log_if_spread(ax, values: np.ndarray) -> None:
    v = values[np.isfinite(values) & (values > 0)]
    if v.size and v.max() / v.min() > _LOG_SPREAD:
        ax.set_yscale("log")


def plot_distributions(frame: pd.DataFrame, study: MonteCarloStudy) -> Figure:
    """Box plots of the headline error per controller, one panel per experiment."""
    fig, axes = _grid(len(study.experiments))
    colors = _colors(len(study.controllers))
    rng = np.random.default_rng(0)  # jitter of the dots only
    sampled = frame[frame["point"] != NOMINAL_POINT]
    for ax, exp in zip(axes, study.experiments, strict=True):
        metric = primary_metric(exp)
        data, labels, nominal = [], [], []
        for ctrl in study.controllers:
            g = sampled[(sampled["controller"] == ctrl) & (sampled["experiment"] == exp)]
            ok = g[g["status"] == "ok"][metric].to_numpy(dtype=float)
            data.append(ok[np.isfinite(ok)])
            n_failed = int((g["status"] != "ok").sum())
            labels.append(f"{ctrl}\n{n_failed}/{len(g)} failed" if n_failed else ctrl)
            nom = frame[(frame["point"] == NOMINAL_POINT) & (frame["controller"] == ctrl)
                        & (frame["experiment"] == exp) & (frame["status"] == "ok")][metric]
            nominal.append(float(nom.iloc[0]) if len(nom) else math.nan)
        pos = np.arange(1, len(data) + 1)
        filled = [d if d.size else np.array([np.nan]) for d in data]
        box = ax.boxplot(filled, positions=pos, widths=0.55, whis=(5, 95),
                         showfliers=False, patch_artist=True)
        for patch, c in zip(box["boxes"], colors, strict=True):
            patch.set_facecolor((*c[:3], 0.25))
            patch.set_edgecolor(c)
        for x, d, c in zip(pos, data, colors, strict=True):
            ax.plot(x + rng.uniform(-0.18, 0.18, d.size), d, ".", color=c, ms=3, alpha=0.6)
        ax.plot(pos, nominal, "D", color="k", ms=5, mfc="none", label="nominal plant")
        ax.set_xticks(pos, labels, fontsize=8)
        ax.set_title(f"{exp}: {_LABEL[metric]}", fontsize=10)
        ax.set_ylabel(_LABEL[metric])
        allv = np.concatenate([*data, np.asarray(nominal)])
        _log_if_spread(ax, allv)
        ax.grid(True, axis="y", lw=0.4, alpha=0.6)
    axes[0].legend(loc="upper left", fontsize=7)
    fig.suptitle(f"Robustness: {study.n} sampled plants ({study.fidelity} rig, seed "
                 f"{study.seed}); box quartiles, whiskers 5-95 %", fontsize=11)
    return fig


def plot_sweep(frame: pd.DataFrame, study: SweepStudy) -> Figure:
    """Headline error against the swept quantity, one curve per controller."""
    name = study.grid.name
    quantity = quantities(study.env)[name]
    nominal = quantity.of(study.params, study.lab)
    fig, axes = _grid(len(study.experiments))
    colors = _colors(len(study.controllers))
    for ax, exp in zip(axes, study.experiments, strict=True):
        metric = primary_metric(exp)
        plotted = []
        fails = []
        for ctrl, c in zip(study.controllers, colors, strict=True):
            g = frame[(frame["controller"] == ctrl) & (frame["experiment"] == exp)]
            g = g.sort_values("point")
            ok = g[g["status"] == "ok"]
            ax.plot(ok[name], ok[metric], "o-", color=c, ms=3.5, lw=1.2, label=ctrl)
            plotted.append(ok[metric].to_numpy(dtype=float))
            bad = g[g["status"] != "ok"]
            if len(bad):
                fails.append((bad[name].to_numpy(dtype=float), c))
        allv = np.concatenate(plotted) if plotted else np.array([])
        _log_if_spread(ax, allv)
        if fails:
            top = ax.get_ylim()[1]
            for xs, c in fails:
                ax.plot(xs, np.full(xs.size, top), "x", color=c, ms=7, mew=1.8,
                        clip_on=False)
            ax.plot([], [], "x", color="k", label="failed")
        ax.axvline(nominal, color="k", ls=":", lw=1.0, label=f"nominal {nominal:.4g}")
        ax.set_title(f"{exp}: {_LABEL[metric]}", fontsize=10)
        ax.set_xlabel(quantity.doc)
        ax.set_ylabel(_LABEL[metric])
        ax.grid(True, lw=0.4, alpha=0.6)
    axes[0].legend(fontsize=7, loc="best")
    fig.suptitle(f"Sweep of {quantity.doc}, everything else nominal ({study.fidelity} rig)",
                 fontsize=11)
    return fig


def worst_cases(frame: pd.DataFrame, study: Study) -> list[Case]:
    """Each controller's worst finished case on each experiment (by headline error).

    Monte Carlo: over the sampled plants (not the nominal one); sweep: over the grid.
    """
    out = []
    for exp in study.experiments:
        metric = primary_metric(exp)
        for ctrl in study.controllers:
            g = frame[(frame["controller"] == ctrl) & (frame["experiment"] == exp)
                      & (frame["status"] == "ok") & (frame["point"] != NOMINAL_POINT)]
            g = g[np.isfinite(g[metric].to_numpy(dtype=float))]
            if len(g):
                point = int(g.loc[g[metric].idxmax(), "point"])
                out.append(study.case((ctrl, exp, point)))
    return out


def plot_worst(traces: list[Any], experiment: str, study: Study) -> Figure:
    """:func:`pam_gym.eval.plots.plot_experiment` of each controller's worst trace; the
    title names what a point is and the legend which point it was
    (``Study.point_name`` and ``Study.point_label`` of :mod:`pam_gym.eval.studies`)."""
    from pam_gym.eval.plots import plot_experiment

    return plot_experiment(traces, get_experiment(experiment),
                           f"each controller's worst {study.point_name}, {study.fidelity} rig")


@singledispatch
def overview_figure(study: Study, frame: pd.DataFrame) -> tuple[Figure, str]:
    """The study's first figure and its file name: ``distributions.png`` (Monte Carlo)
    or ``sweep_<name>.png``."""
    raise TypeError(f"no figure for a {type(study).__name__}")


@overview_figure.register
def _(study: MonteCarloStudy, frame: pd.DataFrame) -> tuple[Figure, str]:
    return plot_distributions(frame, study), "distributions.png"


@overview_figure.register
def _(study: SweepStudy, frame: pd.DataFrame) -> tuple[Figure, str]:
    return plot_sweep(frame, study), f"sweep_{study.grid.name}.png"


def save_figures(result: StudyResult, out_dir: str | Path, executor: Any = None,
                 dpi: int = 110) -> list[Path]:
    """Write ``distributions.png`` (Monte Carlo) or ``sweep_<name>.png``, and
    ``worst_<experiment>.png``; returns the paths.

    :param executor: an open :class:`pam_gym.eval.executors.Executor` to re-run the worst cases
        with (default: one after the other in this process)
    """
    study, frame = result.study, result.frame
    out = Path(out_dir)
    written = []
    fig, name = overview_figure(study, frame)
    path = out / name
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    written.append(path)
    cases = worst_cases(frame, study)
    if executor is None:
        outcomes = [(i, trace_case(c)) for i, c in enumerate(cases)]
    else:
        outcomes = list(executor.map_unordered(trace_case, cases))
    traces: dict[str, list[tuple[int, Any]]] = {}
    for i, tr in outcomes:
        if hasattr(tr, "t"):  # a Trace, not a LostCase
            case = cases[i]
            traces.setdefault(case.experiment, []).append(
                (i, dataclasses.replace(
                    tr, controller=f"{case.controller} ({study.point_label(case.point)})")))
    for exp in study.experiments:
        if exp not in traces:
            continue
        fig = plot_worst([tr for _, tr in sorted(traces[exp], key=lambda p: p[0])], exp, study)
        path = out / f"worst_{exp}.png"
        fig.savefig(path, dpi=dpi)
        plt.close(fig)
        written.append(path)
    return written
