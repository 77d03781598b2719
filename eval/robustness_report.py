"""The files of a robustness study: ``cases.csv``, ``summary.csv``, ``report.md``, figures.

:func:`write_outputs` writes them from a :class:`pam_gym.eval.robustness.StudyResult`;
:func:`summary_table` and :func:`sweep_table` are the tables the CLI prints and the report
holds. Errors in mm; the Monte Carlo cells read "median / p95 / worst (#sample)".
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from pam_gym.eval.report import format_table
from pam_gym.eval.robustness import (
    DISTRIBUTION_PARAMETER,
    PARAMETERS,
    StudyResult,
    StudySpec,
    primary_metric,
    sensitivity,
    summarize,
)
from pam_gym.eval.suite import _one_line

__all__ = ["report_markdown", "summary_table", "sweep_table", "write_outputs"]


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


def sweep_table(frame: pd.DataFrame, spec: StudySpec, markdown: bool = False) -> str:
    """The sweep tables, one per experiment: a row per grid value, the headline error
    (mm) of each controller as columns; a failed case shows how it ended."""
    name = spec.grid.name
    index = {(r["controller"], r["experiment"], int(r["point"])): r
             for _, r in frame.iterrows()}
    blocks = []
    for e in spec.experiments:
        metric = primary_metric(e)
        rows = []
        for j, v in enumerate(spec.grid.values):
            cells = [f"{v:.4g}"]
            for c in spec.controllers:
                r = index.get((c, e, j))
                cells.append("." if r is None else _fmt(r[metric]) if r["status"] == "ok"
                             else r["status"])
            rows.append(cells)
        what = "max error" if metric == "max_error_mm" else "S.S. error"
        table = format_table([name, *spec.controllers], rows, markdown)
        blocks.append(f"### {e}: {what} (mm)\n\n{table}" if markdown
                      else f"{e}: {what} (mm)\n{table}")
    return "\n\n".join(blocks)


def _distribution_rows(spec: StudySpec) -> list[list[str]]:
    rows = []
    for dname, bounds in spec.distribution.ranges().items():
        p = PARAMETERS[DISTRIBUTION_PARAMETER[dname]]
        nominal = p.value(spec.params, spec.lab)
        if bounds is None:
            rows.append([p.name, f"{nominal:.4g}", "nominal (not varied)"])
            continue
        if dname.endswith("_scale"):
            lo, hi = bounds[0] * nominal, bounds[1] * nominal
            text = f"uniform x{bounds[0]:g} .. x{bounds[1]:g} = {lo:.4g} .. {hi:.4g}"
        else:
            lo = bounds[0] / p.to_si - (spec.params.Patm / p.to_si if p.gauge else 0.0)
            hi = bounds[1] / p.to_si - (spec.params.Patm / p.to_si if p.gauge else 0.0)
            text = f"uniform {lo:.4g} .. {hi:.4g}"
        rows.append([p.name, f"{nominal:.4g}", text])
    return rows


def report_markdown(result: StudyResult, summary: pd.DataFrame | None = None,
                    images: Sequence[str] = (), command: str | None = None) -> str:
    """``report.md``: settings, the table (Monte Carlo or sweep), failures, figures."""
    spec, frame = result.spec, result.frame
    title = "Robustness study" if spec.kind == "monte_carlo" else f"Sweep of {spec.grid.name}"
    settings = [["study", spec.describe()], ["fingerprint", spec.fingerprint()],
                ["cases", f"{len(frame)} of {result.n_total} finished"
                 + ("" if result.complete else " (INCOMPLETE: rerun the same command)")],
                ["this run", f"{result.n_computed} computed, {result.n_reused} reused, "
                 f"{result.wall_s:.1f} s wall ({result.executor}); "
                 f"{result.cases_per_s:.2f} cases/s, real-time factor "
                 f"{result.real_time_factor:.1f}x"],
                ["control rate", f"{spec.control_hz:g} Hz"]]
    if command:
        settings.insert(0, ["command", f"`{command}`"])
    if spec.controller_overrides:
        settings.append(["controller overrides", "; ".join(
            f"{c}: {', '.join(f'{k}={v}' for k, v in o.items())}"
            for c, o in spec.controller_overrides.items())])
    parts = [f"# {title}", "", format_table(["setting", "value"], settings, True), ""]
    if spec.kind == "monte_carlo":
        summary = summarize(frame) if summary is None else summary
        parts += ["## Errors over the sampled plants", "",
                  "Errors in mm (true contraction minus reference). Statistics over the "
                  "cases that finished (`ok`); `failed` counts the others (left the range, "
                  "diverged or raised), which the statistics therefore do not see. "
                  "`nominal`: the unperturbed plant. `#`: the sample that gave the worst "
                  "value (`cases.csv`, column `point`).", "",
                  summary_table(summary, markdown=True), "",
                  "## The distribution", "",
                  "Every sample draws each parameter independently (`eval.robustness`, "
                  "module docs: why these ranges). Sample i is the same plant for every "
                  "controller and experiment.", "",
                  format_table(["parameter", "nominal", "distribution"],
                               _distribution_rows(spec), True), ""]
        sens = sensitivity(frame)
        if len(sens):
            lines = []
            for (c, e), g in sens.groupby(["controller", "experiment"], sort=False):
                top = g.reindex(g["rho"].abs().sort_values(ascending=False).index).head(3)
                top = top[top["rho"].abs() >= 0.3]
                if len(top):
                    lines.append(f"- {c}, {e}: " + ", ".join(
                        f"{p} {rho:+.2f}" for p, rho in zip(top["parameter"], top["rho"],
                                                            strict=True)))
            if lines:
                parts += ["## What hurts", "", "Spearman rank correlation of the headline "
                          "error with each drawn parameter (|rho| >= 0.3, strongest three; "
                          "+ means the error grows with the parameter).", ""] + lines + [""]
    else:
        parts += [f"## Headline error against {spec.grid.name}", "",
                  f"{PARAMETERS[spec.grid.name].doc}; everything else nominal. Max error "
                  "(S.S. error for the step), mm; a failed case shows how it ended.", "",
                  sweep_table(frame, spec, markdown=True), ""]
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
    """Write ``cases.csv``, ``summary.csv``, the PNG figures and ``report.md``.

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
    if result.spec.kind == "monte_carlo":
        summary = summarize(frame)
    else:
        summary = frame[["controller", "experiment", "point", result.spec.grid.name,
                         "status", "max_error_mm", "ss_error_mm"]].copy()
    summary.to_csv(written[1], index=False)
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
    md.write_text(report_markdown(result, summary if result.spec.kind == "monte_carlo"
                                  else None, [p.name for p in images], command),
                  encoding="utf-8")
    written.append(md)
    return written
