"""Figures like the paper's Figures 3-8, from recorded traces (matplotlib, Agg backend).

- :func:`plot_experiment`: reference and TRUE position above, tracking error below (mm
  against s; on the joint the angle in deg above and the error as cable at the pulley in
  mm, each with the other unit on the right), every controller overlaid; the step gets
  a third, zoomed error panel (Figure 7). The scoring windows are shaded and the paper's
  Table 4 figure is drawn as dotted +- lines on the error.
- :func:`plot_phase_plane`: the step's error against error rate after the step (Figure 8).
- :func:`save_all`: all of them as PNGs into a folder.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.figure import Figure  # noqa: E402

from pam_gym.eval.experiments import Experiment, get_experiment  # noqa: E402
from pam_gym.eval.joint_runner import JointTrace  # noqa: E402
from pam_gym.eval.metrics import SETTLING_BAND_M, window_mask  # noqa: E402
from pam_gym.eval.paper import TABLE4  # noqa: E402
from pam_gym.eval.runner import Trace  # noqa: E402
from pam_gym.references import make_reference  # noqa: E402

__all__ = ["plot_experiment", "plot_phase_plane", "save_all"]

_MM = 1e3
_ZOOM_MM = 0.5  # half-height of the step's zoomed error panel
_SYMLOG_SPREAD = 10.0  # peak-error ratio between controllers above which the axis is symlog
_SLOPE_LAMBDA = 10.0  # 1/s: the "typical slope -lambda" of a sliding mode (PISMC lambda)


def _colors(n: int) -> list:
    cmap = plt.get_cmap("tab10")
    return [cmap(i % 10) for i in range(n)]


def _shade(ax, exp: Experiment, t_end: float) -> None:
    if exp.max_error_from_s is not None:
        ax.axvspan(exp.max_error_from_s, t_end, color="0.93", zorder=0,
                   label="max-error window")
    for i, (a, b) in enumerate(exp.ss_windows_s):
        ax.axvspan(a, b, color="#ffe6a8", zorder=0,
                   label="steady-state window" if i == 0 else None)


def _paper_lines(ax, value_mm: float, label: str) -> None:
    for sign in (1, -1):
        ax.axhline(sign * value_mm, color="k", ls=":", lw=1.0,
                   label=label if sign == 1 else None)


def _symlog_if_spread(ax, peaks_mm: Sequence[float], paper_mm: float,
                      label: str = "error $x - x_D$ (mm)") -> None:
    """A symmetric-log error axis when the controllers' errors differ by more than
    :data:`_SYMLOG_SPREAD`, so that a good controller stays visible beside a bad one."""
    good = min(peaks_mm)
    if good > 0.0 and max(peaks_mm) / good > _SYMLOG_SPREAD:
        ax.set_yscale("symlog", linthresh=max(paper_mm, good, 0.05), linscale=1.5)
        ax.set_ylabel(label.replace("(mm)", "(mm, symlog)"))


@dataclass(frozen=True)
class _Axes:
    """What the panels show of a trace: the rig's contraction, or the joint's angle."""

    position: Callable[[Any], np.ndarray]  # top panel, display units
    reference: Callable[[Any], np.ndarray]
    position_label: str
    reference_label: str
    error_label: str
    r_m: float | None = None  # the joint's pulley: the second axis, mm <-> deg


def _axes(trace: Trace | JointTrace) -> _Axes:
    if isinstance(trace, JointTrace):
        return _Axes(lambda tr: np.degrees(tr.theta), lambda tr: np.degrees(tr.theta_ref),
                     "angle $\\theta$ (deg)", "reference $\\theta_D$",
                     "error $r(\\theta - \\theta_D)$ (mm)", trace.r_m)
    return _Axes(lambda tr: tr.x * _MM, lambda tr: tr.x_ref * _MM, "contraction $x$ (mm)",
                 "reference $x_D$", "error $x - x_D$ (mm)")


def _second_axis(ax, r_m: float | None, deg_of_mm: bool) -> None:
    """The joint's other unit on the right: deg beside mm (error), mm of cable beside
    deg (angle)."""
    if r_m is None:
        return
    per_mm = math.degrees(1e-3 / r_m)  # deg per mm of cable
    k = per_mm if deg_of_mm else 1.0 / per_mm
    sec = ax.secondary_yaxis("right", functions=(lambda v: v * k, lambda v: v / k))
    sec.set_ylabel("deg" if deg_of_mm else "cable $r\\theta$ (mm)")
    if ax.get_yscale() == "symlog":  # the same scale, its linear part in the other unit
        sec.set_yscale("symlog", linthresh=ax.yaxis.get_transform().linthresh * k)


def plot_experiment(traces: Sequence[Trace | JointTrace], experiment: str | Experiment,
                    subtitle: str = "") -> Figure:
    """Reference vs measured (true) position with the error beneath, all controllers.

    A joint's traces (:class:`~pam_gym.eval.joint_runner.JointTrace`) show the angle in
    degrees (cable at the pulley in mm on the right) and the error as cable at the
    pulley in mm (degrees on the right).

    :param traces: one trace per controller, all of this experiment
    :param experiment: the experiment id
    :param subtitle: appended to the title (e.g. fidelity and seed)
    """
    exp = get_experiment(experiment)
    if not traces:
        raise ValueError(f"no traces to plot for {exp.id}")
    n_axes = 3 if exp.is_step else 2
    fig, axes = plt.subplots(n_axes, 1, figsize=(8.0, 1.6 + 2.3 * n_axes),
                             layout="constrained",
                             gridspec_kw={"height_ratios": [1.3, 1.0, 1.0][:n_axes]})
    ax_x, ax_e = axes[0], axes[1]
    t_end = max(float(tr.t[-1]) for tr in traces)
    ref = traces[0]
    kind = _axes(ref)
    ax_x.plot(ref.t, kind.reference(ref), color="k", lw=2.4, alpha=0.35,
              label=kind.reference_label)
    colors = _colors(len(traces))
    for tr, c in zip(traces, colors, strict=True):
        ax_x.plot(tr.t, kind.position(tr), color=c, lw=1.0, label=tr.controller)
        ax_e.plot(tr.t, tr.error * _MM, color=c, lw=0.9)
    paper = TABLE4.get(exp.id)
    _shade(ax_e, exp, t_end)
    if paper is not None and paper.max_error_mm is not None:
        _paper_lines(ax_e, paper.max_error_mm, f"paper max error $\\pm${paper.max_error_mm:g} mm")
    ax_e.axhline(0.0, color="0.5", lw=0.6)
    ax_x.set_ylabel(kind.position_label)
    ax_e.set_ylabel(kind.error_label)
    _second_axis(ax_x, kind.r_m, deg_of_mm=False)
    title = f"Fig. {exp.figure}: {exp.title}" + (f"  ({subtitle})" if subtitle else "")
    fig.suptitle(title, fontsize=11)
    ax_x.legend(loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=min(len(traces) + 1, 5),
                fontsize=8, frameon=False)
    if exp.is_step:
        # scale the full error panel to what follows the step's first 50 ms
        after = window_mask(ref.t, exp.step_time_s + 0.05)
        peak = max(float(np.max(np.abs(tr.error[after]))) if after.any() else 0.0
                   for tr in traces) * _MM
        lim = max(2.0, 1.2 * peak)
        ax_e.set_ylim(-lim, lim)
        ax_z = axes[2]
        for tr, c in zip(traces, colors, strict=True):
            ax_z.plot(tr.t, tr.error * _MM, color=c, lw=0.9)
        _shade(ax_z, exp, t_end)
        band = SETTLING_BAND_M * _MM
        for sign in (1, -1):
            ax_z.axhline(sign * band, color="tab:red", ls="--", lw=0.8,
                         label=f"$\\pm${band:g} mm settling band" if sign == 1 else None)
        if paper is not None and paper.ss_error_mm is not None:
            _paper_lines(ax_z, paper.ss_error_mm,
                         f"paper S.S. error $\\pm${paper.ss_error_mm:g} mm")
        ax_z.set_ylim(-_ZOOM_MM, _ZOOM_MM)
        ax_z.set_ylabel("error, zoomed (mm)")
        _second_axis(ax_z, kind.r_m, deg_of_mm=True)
        ax_z.legend(loc="lower right", fontsize=7, ncol=3)
    else:
        win = [tr.error[window_mask(tr.t, exp.rmse_from_s)] for tr in traces]
        peaks = [float(np.max(np.abs(w))) * _MM if w.size else 0.0 for w in win]
        paper_mm = paper.max_error_mm if paper is not None and paper.max_error_mm else 0.0
        lim = 1.25 * max(*peaks, paper_mm, 0.05)
        if math.isfinite(lim):
            ax_e.set_ylim(-lim, lim)  # the start-up transient may go off the scale
            _symlog_if_spread(ax_e, peaks, paper_mm, kind.error_label)
    _second_axis(ax_e, kind.r_m, deg_of_mm=True)
    if ax_e.get_legend_handles_labels()[0]:
        ax_e.legend(loc="lower right", fontsize=7, ncol=2)
    for ax in axes:
        ax.grid(True, lw=0.4, alpha=0.6)
        ax.set_xlabel("time $t$ (s)")
        ax.set_xlim(0.0, t_end)
    if exp.is_step:
        axes[2].set_xlim(exp.step_time_s, t_end)
    return fig


def plot_phase_plane(traces: Sequence[Trace], experiment: str | Experiment = "step",
                     subtitle: str = "") -> Figure:
    """The step's phase plane: error (mm) against error rate (mm/s) after the step.

    The error rate is the TRUE contraction rate minus the reference's analytic velocity
    (``x_dot - v_D``; zero after a step), so the step's jump is not differentiated.
    A dashed line of slope -lambda = -10 1/s (de/dt = -lambda e) shows the "typical"
    sliding line the paper says PISMC does not follow (Figure 8).

    :param traces: step-response traces, one per controller
    """
    exp = get_experiment(experiment)
    if not exp.is_step:
        raise ValueError(f"the phase plane is for a step experiment, got {exp.id!r}")
    fig, ax = plt.subplots(figsize=(6.5, 5.0), layout="constrained")
    lim_e = 0.0
    for tr, c in zip(traces, _colors(len(traces)), strict=True):
        m = window_mask(tr.t, exp.step_time_s)
        v_ref = make_reference(exp.reference_id).evaluate(tr.t[m])[:, 1]
        e = tr.error[m] * _MM
        de = (tr.x_dot[m] - v_ref) * _MM
        ax.plot(e, de, color=c, lw=1.0, label=tr.controller)
        ax.plot(e[:1], de[:1], "o", color=c, ms=5)
        lim_e = max(lim_e, float(np.max(np.abs(e))))
    e_line = np.array([-lim_e, lim_e])
    ax.plot(e_line, -_SLOPE_LAMBDA * e_line, color="k", ls="--", lw=0.8,
            label=f"slope $-\\lambda$ = -{_SLOPE_LAMBDA:g} 1/s")
    ax.axhline(0.0, color="0.5", lw=0.6)
    ax.axvline(0.0, color="0.5", lw=0.6)
    cable = " at the pulley" if traces and isinstance(traces[0], JointTrace) else ""
    ax.set_xlabel(f"error $e = x - x_D$ (mm{cable})")
    ax.set_ylabel(f"error rate $de/dt$ (mm/s{cable})")
    title = "Fig. 8: phase plane of the step response (o: at the step)"
    ax.set_title(title + (f"\n({subtitle})" if subtitle else ""), fontsize=10)
    ax.grid(True, lw=0.4, alpha=0.6)
    ax.legend(loc="best", fontsize=8)
    return fig


def save_all(traces: Mapping[tuple[str, str], Trace], out_dir: str | Path,
             subtitle: str = "", dpi: int = 110) -> list[Path]:
    """One PNG per experiment (``<id>.png``) and the step's phase plane
    (``step_phase_plane.png``); returns the paths written.

    :param traces: ``(controller, experiment) -> Trace``, as
        :class:`~pam_gym.eval.suite.SuiteResult`
    :param out_dir: an existing folder
    """
    out = Path(out_dir)
    by_exp: dict[str, list[Trace]] = {}
    for (_, exp_id), tr in traces.items():
        by_exp.setdefault(exp_id, []).append(tr)
    written = []
    for exp_id, trs in by_exp.items():
        fig = plot_experiment(trs, exp_id, subtitle)
        path = out / f"{exp_id}.png"
        fig.savefig(path, dpi=dpi)
        plt.close(fig)
        written.append(path)
        if get_experiment(exp_id).is_step:
            fig = plot_phase_plane(trs, exp_id, subtitle)
            path = out / f"{exp_id}_phase_plane.png"
            fig.savefig(path, dpi=dpi)
            plt.close(fig)
            written.append(path)
    return written
