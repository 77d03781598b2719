"""The files of a robustness study: ``cases.csv``, ``summary.csv``, ``report.md``, figures.

:func:`write_outputs` writes them from a :class:`pam_gym.eval.robustness.StudyResult`.
What differs between the two kinds of study is chosen by the study's class
(``functools.singledispatch`` on :class:`pam_gym.eval.studies.MonteCarloStudy` and
:class:`pam_gym.eval.studies.SweepStudy`), so that the study classes say what a study
computes and this module how it is shown:

- :func:`summary_frame`: ``summary.csv``. Monte Carlo: the statistics of
  :func:`pam_gym.eval.study_summary.summarize`; sweep: the headline columns of each case.
- :func:`results_table`: the table the CLI prints. Monte Carlo: :func:`summary_table`,
  cells "median / p95 / worst (#sample)"; sweep: :func:`sweep_table`, one row per grid
  value with a finished case.
- the sections of ``report.md`` (:func:`report_markdown`). Monte Carlo: the table, the
  distribution and "what hurts" (:func:`pam_gym.eval.study_summary.sensitivity`); sweep:
  the table.

A Monte Carlo study of a policy family's training seeds (``ppo_rig@0`` ...
``ppo_rig@4``, :func:`pam_gym.eval.studies.expand_seeds`) also gets the family's row
pooled over its seeds (:func:`family_summary`): the median, 95th percentile and worst
over every seed on every sampled plant (a random seed on a random plant), printed
after the table, in ``report.md`` and in ``summary_families.csv``.

Errors are in mm.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from functools import singledispatch
from pathlib import Path
from typing import Any

import pandas as pd

from pam_gym.eval.cases import NOMINAL_POINT, primary_metric, registered_name
from pam_gym.eval.envs import quantities
from pam_gym.eval.report import format_table
from pam_gym.eval.robustness import StudyResult
from pam_gym.eval.studies import MonteCarloStudy, Study, SweepStudy, distribution_ranges
from pam_gym.eval.study_summary import sensitivity, summarize
from pam_gym.eval.suite import _one_line
from pam_gym.randomization import Relative

__all__ = ["family_summary", "report_markdown", "results_table", "summary_frame",
           "summary_table", "sweep_table", "write_outputs"]


def _fmt(v: float) -> str:
    """mm: three decimals, or three significant digits below 0.1 (0.00328)."""
    if v is None or not math.isfinite(v):
        return "-"
    return f"{v:.3f}" if abs(v) >= 0.0995 else f"{v:.3g}"


def _spread(r: Mapping[str, Any], m: str) -> str:
    if not math.isfinite(r[f"{m}_median"]):
        return "-"
    return (f"{_fmt(r[f'{m}_median'])} / {_fmt(r[f'{m}_p95'])} / {_fmt(r[f'{m}_worst'])} "
            f"(#{r[f'{m}_worst_point']})")


def summary_table(summary: pd.DataFrame, markdown: bool = False) -> str:
    """The Monte Carlo table: per experiment and controller, nominal and median / p95 /
    worst (sample) of the max and S.S. errors (mm), and the failure rate."""
    header = ["experiment", "controller", "failed", "max err nominal",
              "max err median / p95 / worst (#sample)", "S.S. nominal",
              "S.S. median / p95 / worst (#sample)"]
    rows = []
    for _, r in summary.iterrows():
        failed = r["n"] - r["n_ok"]
        rows.append([r["experiment"], r["controller"],
                     f"{failed}/{r['n']} ({100 * r['failure_rate']:.0f} %)" if r["n"] else "-",
                     _fmt(r["max_error_mm_nominal"]), _spread(r, "max_error_mm"),
                     _fmt(r["ss_error_mm_nominal"]), _spread(r, "ss_error_mm")])
    return format_table(header, rows, markdown)


def sweep_table(frame: pd.DataFrame, study: SweepStudy, markdown: bool = False) -> str:
    """The sweep tables, one per experiment: a row per grid value with a finished case,
    the headline error (mm) of each controller as columns (``.``: not finished yet); a
    failed case shows how it ended. The grid values with no finished case are counted
    under the table, not listed (a partial sweep of 10^5 values has 10^5 of them)."""
    name = study.grid.name
    index = {(r["controller"], r["experiment"], int(r["point"])): r
             for _, r in frame.iterrows()}
    blocks = []
    for e in study.experiments:
        metric = primary_metric(e)
        points = sorted({int(p) for p in frame.loc[frame["experiment"] == e, "point"]})
        rows = []
        for j in points:
            cells = [f"{study.grid.value(j):.4g}"]
            for c in study.controllers:
                r = index.get((c, e, j))
                cells.append("." if r is None else _fmt(r[metric]) if r["status"] == "ok"
                             else r["status"])
            rows.append(cells)
        what = "max error" if metric == "max_error_mm" else "S.S. error"
        table = format_table([name, *study.controllers], rows, markdown)
        missing = study.grid.n - len(points)
        if missing:
            table += (f"\n\n{missing} of {study.grid.n} values not computed yet (rerun the "
                      "same command)" if markdown else f"\n({missing} of {study.grid.n} "
                      "values not computed yet)")
        blocks.append(f"### {e}: {what} (mm)\n\n{table}" if markdown
                      else f"{e}: {what} (mm)\n{table}")
    return "\n\n".join(blocks)


def family_summary(frame: pd.DataFrame) -> pd.DataFrame:
    """Per policy family run as several training seeds (labels ``ppo_rig@<s>``) and
    experiment: :func:`~pam_gym.eval.study_summary.summarize` over the cases of all its
    seeds together (``n`` is seeds x samples), with ``n_seeds`` and, as the nominal
    value, the median over the seeds of each one's nominal-plant value. Empty (no rows)
    if the frame has no seed labels.
    """
    fam = frame["controller"].map(registered_name) if len(frame) else frame["controller"]
    seeds = frame[fam != frame["controller"]].copy()
    if not len(seeds):
        return pd.DataFrame()
    seeds["family"] = seeds["controller"].map(registered_name)
    pooled = summarize(seeds.assign(controller=seeds["family"]))
    nominal = seeds[(seeds["point"] == NOMINAL_POINT) & (seeds["status"] == "ok")]
    for m in ("max_error_mm", "ss_error_mm"):
        med = nominal.groupby(["family", "experiment"])[m].median()
        pooled[f"{m}_nominal"] = [med.get((c, e), math.nan) for c, e in
                                  zip(pooled["controller"], pooled["experiment"], strict=True)]
    n_seeds = seeds.groupby("family")["controller"].nunique()
    pooled.insert(2, "n_seeds", pooled["controller"].map(n_seeds).astype(int))
    return pooled


def _family_table(frame: pd.DataFrame, markdown: bool) -> str | None:
    """The pooled rows of :func:`family_summary` as a table, or None without seeds."""
    fams = family_summary(frame)
    if not len(fams):
        return None
    return summary_table(fams.assign(controller=[
        f"{c} ({k} seeds)" for c, k in zip(fams["controller"], fams["n_seeds"], strict=True)]),
        markdown)


@singledispatch
def summary_frame(study: Study, frame: pd.DataFrame) -> pd.DataFrame:
    """What ``summary.csv`` holds for this kind of study (module docs)."""
    raise TypeError(f"no summary for a {type(study).__name__}")


@summary_frame.register
def _(study: MonteCarloStudy, frame: pd.DataFrame) -> pd.DataFrame:
    return summarize(frame)


@summary_frame.register
def _(study: SweepStudy, frame: pd.DataFrame) -> pd.DataFrame:
    degrees = [c for c in ("max_error_deg", "ss_error_deg") if c in frame]
    return frame[["controller", "experiment", "point", study.grid.name, "status",
                  "max_error_mm", "ss_error_mm", *degrees]].copy()


@singledispatch
def results_table(study: Study, frame: pd.DataFrame) -> str:
    """A caption line and the study's table, as the CLI prints it (module docs)."""
    raise TypeError(f"no table for a {type(study).__name__}")


@results_table.register
def _(study: MonteCarloStudy, frame: pd.DataFrame) -> str:
    text = ("Headline errors over the sampled plants, mm (median / 95th percentile / "
            "worst, #sample); failures left the range, diverged or raised\n"
            + summary_table(summarize(frame)))
    pooled = _family_table(frame, False)
    if pooled is not None:
        text += ("\n\nEach family over its training seeds: every seed on every sampled "
                 "plant; nominal: the seeds' median\n" + pooled)
    return text


@results_table.register
def _(study: SweepStudy, frame: pd.DataFrame) -> str:
    return (f"Max error (S.S. for the step), mm, against {study.grid.name}\n"
            + sweep_table(frame, study))


def _nominal(study: MonteCarloStudy, name: str) -> float:
    """The nominal value of a distribution's quantity ``name`` (the rig's quantities; on
    the joint, :data:`_JOINT_DRAWN`'s and ``muscle.<rig quantity>``)."""
    if study.env == "PAM-Track-v0":
        return quantities(study.env)[name].of(study.params, study.lab)
    column, factor = _JOINT_DRAWN.get(name, (name.removeprefix("muscle."), 1.0))
    return quantities(study.env)[column].of(study.params, study.lab) * factor


#: A JointRandomization field -> (the joint quantity it draws, factor to the field's unit)
_JOINT_DRAWN = {"link_mass_kg": ("m", 1.0), "pulley_radius_mm": ("r", 1e3),
                "joint_damping_n_m_s_per_rad": ("b_j", 1.0),
                "angle_noise_urad": ("angle_noise_rad", 1e6)}


def _distribution_rows(study: MonteCarloStudy) -> list[list[str]]:
    rows = []
    for name, bounds in distribution_ranges(study.distribution).items():
        nominal = _nominal(study, name)
        if bounds is None:
            text = "nominal (not varied)"
        elif isinstance(bounds, Relative):
            text = (f"uniform {bounds} = {bounds.low * nominal:.4g} .. "
                    f"{bounds.high * nominal:.4g}")
        else:
            text = f"uniform {bounds[0]:.4g} .. {bounds[1]:.4g}"
        rows.append([name, f"{nominal:.4g}", text])
    return rows


@singledispatch
def _sections(study: Study, frame: pd.DataFrame, summary: pd.DataFrame) -> list[str]:
    raise TypeError(f"no report for a {type(study).__name__}")


@_sections.register
def _(study: MonteCarloStudy, frame: pd.DataFrame, summary: pd.DataFrame) -> list[str]:
    joint = study.env != "PAM-Track-v0"
    what = ("of cable at the pulley, r (theta - theta_D) (the angles in degrees are in "
            "`cases.csv`)" if joint else "(true contraction minus reference)")
    why = "`pam_gym.joint_randomization`" if joint else "`pam_gym.eval.studies`"
    parts = ["## Errors over the sampled plants", "",
             f"Errors in mm {what}. Statistics over the "
             "cases that finished (`ok`); `failed` counts the others (left the range, "
             "diverged or raised), which the statistics therefore do not see. "
             "`nominal`: the unperturbed plant. `#`: the sample that gave the worst "
             "value (`cases.csv`, column `point`).", "",
             summary_table(summary, markdown=True), "",
             "## The distribution", "",
             f"Every sample draws each quantity independently ({why} "
             "says why these ranges). Sample i is the same plant for every controller "
             "and experiment; `xA .. xB`: factors on the nominal value.", "",
             format_table(["quantity", "nominal", "distribution"],
                          _distribution_rows(study), True), ""]
    pooled = _family_table(frame, True)
    if pooled is not None:
        parts[6:6] = ["## Over training seeds", "",
                      "Each policy family run as several training seeds, pooled: the "
                      "statistics are over every seed on every sampled plant (`n` = seeds "
                      "x samples: a random seed on a random plant), `nominal` is the "
                      "seeds' median on the nominal plant, `#` the sample of the worst "
                      "value (`summary_families.csv` holds the numbers).", "",
                      pooled, ""]
    sens = sensitivity(frame, quantities=quantities(study.env))
    lines = []
    for (c, e), g in sens.groupby(["controller", "experiment"], sort=False):
        top = g.reindex(g["rho"].abs().sort_values(ascending=False).index).head(3)
        top = top[top["rho"].abs() >= 0.3]
        if len(top):
            lines.append(f"- {c}, {e}: " + ", ".join(
                f"{q} {rho:+.2f}" for q, rho in zip(top["quantity"], top["rho"],
                                                    strict=True)))
    if lines:
        parts += ["## What hurts", "", "Spearman rank correlation of the headline "
                  "error with each drawn quantity (|rho| >= 0.3, strongest three; "
                  "+ means the error grows with the quantity).", ""] + lines + [""]
    return parts


@_sections.register
def _(study: SweepStudy, frame: pd.DataFrame, summary: pd.DataFrame) -> list[str]:
    name = study.grid.name
    return [f"## Headline error against {name}", "",
            f"{quantities(study.env)[name].doc}; everything else nominal. Max error (S.S. "
            "error for the step), mm" + ("" if study.env == "PAM-Track-v0" else
                                        " of cable at the pulley")
            + "; a failed case shows how it ended.", "",
            sweep_table(frame, study, markdown=True), ""]


def report_markdown(result: StudyResult, summary: pd.DataFrame | None = None,
                    images: Sequence[str] = (), command: str | None = None) -> str:
    """``report.md``: settings, the study's sections (module docs), failures, figures.

    :param summary: the study's :func:`summary_frame` (computed if None)
    """
    study, frame = result.study, result.frame
    summary = summary_frame(study, frame) if summary is None else summary
    settings = [["study", study.describe()], ["fingerprint", study.fingerprint()],
                ["cases", f"{len(frame)} of {result.n_total} finished"
                 + ("" if result.complete else " (INCOMPLETE: rerun the same command)")],
                ["this run", f"{result.n_computed} computed, {result.n_reused} reused, "
                 f"{result.wall_s:.1f} s wall ({result.executor}); "
                 f"{result.cases_per_s:.2f} cases/s, real-time factor "
                 f"{result.real_time_factor:.1f}x"],
                ["control rate", f"{study.control_hz:g} Hz"]]
    if command:
        settings.insert(0, ["command", f"`{command}`"])
    if study.controller_overrides:
        settings.append(["controller overrides", "; ".join(
            f"{c}: {', '.join(f'{k}={v}' for k, v in o.items())}"
            for c, o in study.controller_overrides.items())])
    parts = [f"# {study.title}", "", format_table(["setting", "value"], settings, True), ""]
    parts += _sections(study, frame, summary)
    failed = frame[frame["status"] != "ok"]
    if len(failed):
        rows = [[r["controller"], r["experiment"], str(r["point"]), r["status"],
                 r["error"].replace("|", "/")[:160]] for _, r in failed.head(20).iterrows()]
        parts += ["## Failures", "", f"{len(failed)} failed cases"
                  + (" (first 20)" if len(failed) > 20 else "") + ".", "",
                  format_table(["controller", "experiment", "point", "status", "error"],
                               rows, True), ""]
    if result.lost:
        parts += ["## Lost cases", "", f"{len(result.lost)} cases were lost by the executor "
                  f"(first: {result.lost[0][1]}); rerun the same command to compute them.", ""]
    if images:
        parts += ["## Figures", ""] + [f"![{Path(p).stem}]({Path(p).name})\n" for p in images]
    return "\n".join(parts) + "\n"


def write_outputs(result: StudyResult, plots: bool = True, command: str | None = None,
                  on_failure: Callable[[str], None] | None = None,
                  executor: Any = None) -> list[Path]:
    """Write ``cases.csv``, ``summary.csv`` (and ``summary_families.csv`` for a Monte
    Carlo study of training seeds, :func:`family_summary`), the PNG figures and
    ``report.md``.

    :param plots: also the figures (the worst cases are re-run to get their traces)
    :param on_failure: called with a one-line message if a figure fails (default: ignored)
    :param executor: an open :class:`pam_gym.eval.executors.Executor` for re-running the worst
        cases (default: this process)
    :return: the paths written
    """
    out = result.out
    frame = result.frame
    written = [out / "cases.csv", out / "summary.csv"]
    frame.to_csv(written[0], index=False)
    summary = summary_frame(result.study, frame)
    summary.to_csv(written[1], index=False)
    if isinstance(result.study, MonteCarloStudy):
        fams = family_summary(frame)
        if len(fams):
            written.append(out / "summary_families.csv")
            fams.to_csv(written[-1], index=False)
    images: list[Path] = []
    if plots and len(frame):
        from pam_gym.eval.robustness_plots import save_figures

        try:
            images = save_figures(result, out, executor=executor)
        except Exception as err:  # noqa: BLE001  (the numbers matter more than a plot)
            if on_failure is not None:
                on_failure(f"plotting failed, report written without figures: "
                           f"{_one_line(err)}")
        written += images
    md = out / "report.md"
    md.write_text(report_markdown(result, summary, [p.name for p in images], command),
                  encoding="utf-8")
    written.append(md)
    return written
