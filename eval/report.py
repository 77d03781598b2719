"""Tables and files from a suite's results: the Table 4 comparison, report.md, results.csv.

Cell format: the mean over seeds, ``+-`` the sample standard deviation (ddof = 1) when
there are several seeds (``±`` in Markdown); ``-`` where the experiment has no such
figure; ``failed`` where every seed failed, ``[k failed]`` appended where some did. The
ratio is controller / paper.
"""

from __future__ import annotations

import datetime as _dt
import math
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path

import pandas as pd

from pam_gym.eval.experiments import EXPERIMENTS
from pam_gym.eval.paper import LITERATURE, PAPER_STEP, TABLE4
from pam_gym.eval.suite import (
    DEGREE_COLUMNS,
    SuiteResult,
    _metrics_of,
    _one_line,
    summarize,
)
from pam_gym.registration import ENV_ID

__all__ = [
    "angle_table",
    "comparison_table",
    "format_table",
    "headline_table",
    "metrics_table",
    "report_markdown",
    "step_table",
    "write_outputs",
]

_UNITS = {
    "max_error_mm": "max error (mm)",
    "ss_error_mm": "S.S. error (mm)",
    "rmse_mm": "RMSE (mm)",
    "overshoot_mm": "overshoot (mm)",
    "settling_time_s": "settling (s)",
    "mean_abs_voltage_v": "mean abs(u) (V)",
    "valve_reversals_per_s": "reversals (1/s)",
    "air_used_g": "air (g)",
    "max_error_deg": "max error (deg)",
    "ss_error_deg": "S.S. error (deg)",
    "rmse_deg": "RMSE (deg)",
    "overshoot_deg": "overshoot (deg)",
}


def _num(value: float, digits: int = 3) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def _cell(row: pd.Series | None, metric: str, pm: str, digits: int = 3) -> str:
    if row is None:
        return "-"
    if row["n_ok"] == 0:
        return "failed"
    mean, std = row[f"{metric}_mean"], row[f"{metric}_std"]
    if not math.isfinite(mean):
        # a NaN settling time on a step: some seed never settled within the run
        exp = EXPERIMENTS.get(row["experiment"])
        text = "never" if metric == "settling_time_s" and exp and exp.is_step else "-"
    else:
        text = f"{mean:.{digits}f}"
        if math.isfinite(std):
            text += f"{pm}{std:.{digits}f}"
    if row["n_failed"]:
        text += f" [{row['n_failed']} failed]"
    return text


def _ratio(row: pd.Series | None, metric: str, paper: float | None) -> str:
    if row is None or paper is None or row["n_ok"] == 0:
        return "-"
    mean = row[f"{metric}_mean"]
    return "-" if not math.isfinite(mean) else f"{mean / paper:.2f}x"


def format_table(header: Sequence[str], rows: Sequence[Sequence[str]], markdown: bool) -> str:
    """Aligned plain-text table, or a Markdown pipe table."""
    if markdown:
        lines = ["| " + " | ".join(header) + " |",
                 "|" + "|".join("---" for _ in header) + "|"]
        lines += ["| " + " | ".join(r) + " |" for r in rows]
        return "\n".join(lines)
    widths = [max(len(str(c)) for c in col) for col in zip(header, *rows, strict=True)]
    def fmt(cells: Sequence[str]) -> str:
        return "  ".join(str(c).rjust(w) if i else str(c).ljust(w)
                         for i, (c, w) in enumerate(zip(cells, widths, strict=True)))
    return "\n".join([fmt(header), "  ".join("-" * w for w in widths)] + [fmt(r) for r in rows])


def _index(summary: pd.DataFrame) -> dict[tuple[str, str], pd.Series]:
    return {(r["controller"], r["experiment"]): r for _, r in summary.iterrows()}


def comparison_table(frame: pd.DataFrame, markdown: bool = False) -> str:
    """The Table 4 comparison: one row per experiment; for each controller its max error
    and its steady-state error (mm), each followed by the ratio to the paper's figure,
    ``0.678 (0.96x)``, beside the paper's own column."""
    idx = _index(summarize(frame))
    ctrls = list(dict.fromkeys(frame["controller"]))
    pm = "±" if markdown else "+-"
    header = (["experiment", "paper max"] + [f"{c} max" for c in ctrls]
              + ["paper S.S."] + [f"{c} S.S." for c in ctrls])
    rows = []
    for e in dict.fromkeys(frame["experiment"]):
        paper = TABLE4.get(e)
        row = [e]
        for metric, figure in (("max_error_mm", paper.max_error_mm if paper else None),
                               ("ss_error_mm", paper.ss_error_mm if paper else None)):
            row.append(_num(figure, 2) if figure is not None else "-")
            for c in ctrls:
                r = idx.get((c, e))
                cell, ratio = _cell(r, metric, pm), _ratio(r, metric, figure)
                row.append(cell if ratio == "-" else f"{cell} ({ratio})")
        rows.append(row)
    return format_table(header, rows, markdown)


def angle_table(frame: pd.DataFrame, markdown: bool = False) -> str | None:
    """The joint's Table 4 figures as angles: one row per experiment, each controller's
    max and steady-state error in degrees (:data:`pam_gym.eval.suite.DEGREE_COLUMNS`);
    None for a frame without them (the rig's)."""
    if DEGREE_COLUMNS["max_error_mm"] not in frame:
        return None
    idx = _index(summarize(frame))
    ctrls = list(dict.fromkeys(frame["controller"]))
    pm = "±" if markdown else "+-"
    header = (["experiment"] + [f"{c} max" for c in ctrls] + [f"{c} S.S." for c in ctrls])
    rows = []
    for e in dict.fromkeys(frame["experiment"]):
        rows.append([e] + [_cell(idx.get((c, e)), m, pm) for m in ("max_error_deg",
                                                                   "ss_error_deg")
                           for c in ctrls])
    return format_table(header, rows, markdown)


def headline_table(frame: pd.DataFrame, markdown: bool = False) -> str:
    """Table 4 transposed: one row per controller (the paper's first), one column per
    Table 4 figure (mm, mean over seeds) plus the step's overshoot, for the experiments
    that were run."""
    idx = _index(summarize(frame))
    pm = "±" if markdown else "+-"
    columns = []  # (experiment, metric, header, paper figure)
    for e in dict.fromkeys(frame["experiment"]):
        paper = TABLE4.get(e)
        if paper is not None and paper.max_error_mm is not None:
            columns.append((e, "max_error_mm", f"{e} max", paper.max_error_mm))
        if paper is not None and paper.ss_error_mm is not None:
            columns.append((e, "ss_error_mm", f"{e} S.S.", paper.ss_error_mm))
        if EXPERIMENTS[e].is_step:
            columns.append((e, "overshoot_mm", f"{e} overshoot", PAPER_STEP["overshoot_mm"]))
    header = ["controller"] + [c[2] for c in columns]
    rows = [["paper (Table 4)"] + [_num(c[3], 2) for c in columns]]
    for ctrl in dict.fromkeys(frame["controller"]):
        rows.append([ctrl] + [_cell(idx.get((ctrl, e)), metric, pm)
                              for e, metric, _, _ in columns])
    return format_table(header, rows, markdown)


def step_table(frame: pd.DataFrame, markdown: bool = False) -> str | None:
    """Overshoot and settling time of every controller on the step, beside the paper's
    (no overshoot, < 0.1 mm within 0.5 s); None if no step experiment was run."""
    steps = [e for e in dict.fromkeys(frame["experiment"]) if EXPERIMENTS[e].is_step]
    if not steps:
        return None
    idx = _index(summarize(frame))
    pm = "±" if markdown else "+-"
    header = ["controller", "overshoot (mm)", "settling to 0.1 mm (s)", "S.S. error (mm)"]
    rows = [["paper", _num(PAPER_STEP["overshoot_mm"], 2),
             f"< {PAPER_STEP['settling_time_s']:g}", _num(TABLE4["step"].ss_error_mm, 2)]]
    for c in dict.fromkeys(frame["controller"]):
        r = idx.get((c, steps[0]))
        rows.append([c, _cell(r, "overshoot_mm", pm), _cell(r, "settling_time_s", pm),
                     _cell(r, "ss_error_mm", pm)])
    return format_table(header, rows, markdown)


def metrics_table(frame: pd.DataFrame, markdown: bool = True) -> str:
    """Every metric, one row per controller x experiment (mean over seeds +- std)."""
    pm = "±" if markdown else "+-"
    names = _metrics_of(frame)
    header = ["controller", "experiment"] + [_UNITS[m] for m in names]
    rows = []
    for _, r in summarize(frame).iterrows():
        rows.append([r["controller"], r["experiment"]]
                    + [_cell(r, m, pm, 2 if m == "valve_reversals_per_s" else 3)
                       for m in names])
    return format_table(header, rows, markdown)


def _settings_rows(result: SuiteResult, command: str | None) -> list[list[str]]:
    s = result.settings
    seeds = s.get("seeds", [])
    import pam_gym

    rows = [
        *([["env", str(s["env"])]] if s.get("env", ENV_ID) != ENV_ID else []),
        ["controllers", ", ".join(s.get("controllers", []))],
        ["experiments", ", ".join(s.get("experiments", []))],
        ["seeds", (f"{seeds[0]}..{seeds[-1]} ({len(seeds)})" if len(seeds) > 1
                   else str(seeds[0]) if seeds else "-")],
        ["fidelity", str(s.get("fidelity"))],
        ["plant parameters", str(s.get("params"))],
        ["control rate", f"{s.get('control_hz', math.nan):g} Hz"],
        ["simulated time", f"{result.sim_s:.1f} s"],
        ["wall time", f"{result.wall_s:.1f} s"],
        ["real-time factor", f"{result.real_time_factor:.1f}x"],
        ["pam-gym", getattr(pam_gym, "__version__", "?")],
        ["date", _dt.datetime.now().isoformat(timespec="seconds")],
    ]
    overrides = s.get("controller_overrides")
    if overrides:
        rows.insert(1, ["controller overrides", "; ".join(
            f"{k}: {', '.join(f'{a}={b}' for a, b in v.items())}" for k, v in overrides.items())])
    if command:
        rows.insert(0, ["command", f"`{command}`"])
    if result.interrupted:
        rows.append(["interrupted", "yes: Ctrl-C; the results are partial"])
    return rows


def report_markdown(result: SuiteResult, command: str | None = None,
                    images: Sequence[str] = ()) -> str:
    """The Markdown report: settings, the Table 4 comparison, the step response, every
    metric, the literature figures, failures, figures and definitions."""
    frame = result.frame
    joint = result.settings.get("env", ENV_ID) != ENV_ID
    parts = ["# pam-eval report", "",
             format_table(["setting", "value"], _settings_rows(result, command), True), "",
             "## Comparison with the paper (Table 4)", "",
             "Mean over seeds (± sample standard deviation, ddof = 1, when seeds > 1); "
             "ratio = controller / paper. The paper's figures were measured on hardware.",
             "", comparison_table(frame, markdown=True), "",
             "## Headline: one row per controller", "",
             "The Table 4 figures in mm (mean over seeds ± sample standard deviation), and "
             "the step's overshoot.", "", headline_table(frame, markdown=True), ""]
    angles = angle_table(frame, markdown=True)
    if angles:
        parts += ["## The same figures as angles (deg)", "",
                  "Max and steady-state error of the true joint angle, degrees (the mm "
                  "above are cable at the pulley, r (theta - theta_D)).", "", angles, ""]
    st = step_table(frame, markdown=True)
    if st:
        parts += ["## Step response", "", "The paper: \"no overshoot yet the actuator "
                  "achieves sub 100 μm accuracy in less than 0.5 s. After 5 s, 50 μm "
                  "accuracy is achieved.\"", "", st, ""]
    parts += ["## All metrics", "", metrics_table(frame, markdown=True), ""]
    lit_rows = [[f.source, f.controller, f.quantity, f"{f.value_mm:g} mm"] for f in LITERATURE]
    parts += ["## Literature figures the paper cites", "",
              format_table(["source", "controller", "quantity", "figure"], lit_rows, True), ""]
    failed = frame[frame["status"] != "ok"]
    if len(failed):
        rows = [[r["controller"], r["experiment"], str(r["seed"]), r["error"].replace("|", "/")]
                for _, r in failed.iterrows()]
        parts += ["## Failures", "",
                  format_table(["controller", "experiment", "seed", "error"], rows, True), ""]
    if images:
        what = ("true angle minus reference, as cable at the pulley (mm) and in degrees"
                if joint else "true contraction minus reference")
        parts += ["## Figures", "", f"First seed of each run; error = {what}. Shaded: the "
                  "scoring windows."]
        parts += [f"\n![{Path(p).stem}]({Path(p).name})" for p in images]
        parts.append("")
    parts += ["## Definitions", "", (_JOINT_DEFINITIONS if joint else "") + _DEFINITIONS]
    return "\n".join(parts) + "\n"


_DEFINITIONS = """\
- Error e = TRUE contraction x (the simulator's state, not the sensor) minus x_D, in mm.
- Max error: max |e| for t >= 2 s (sine 0.5 Hz), 1 s (sine 1 Hz), 0.5 s (both 7th-order
  trajectories); the step has none. S.S. error: max |e| over [12, 13) s and [24.5, 25.5) s
  (7th-order with rests: the last second of each rest) and [5.0, 5.5) s (step).
- RMSE: over the max-error window; over the whole run for the step (includes the step).
- Overshoot: how far x goes beyond the step's target, in the step's direction (0 if never).
- Settling: time after the step (0.5 s) until |e| stays below 0.1 mm; "never" (NaN in
  results.csv) if it is not below at the end of the run.
- mean abs(u): mean |command| over the run, V. Reversals: sign changes of the command per
  second, commands with |u| < 0.05 V ignored.
- Air: supply air drawn, g: the filling mass flow (pam_gym.valve.mass_flow, eqs 7-13)
  through the valve's actual (lagged) spool opening at the chamber pressure, sampled
  every control period and integrated by the trapezoid rule; venting is not counted.
"""


_JOINT_DEFINITIONS = """\
- PAM-Joint-v0 (docs/joint_evaluation.md): the paper's references mapped onto the angle,
  theta_D = (x_D - x0) / r. Every mm below is cable at the pulley: x = x0 + r theta is
  muscle 1's contraction, so e = r (theta - theta_D) and x_D is the paper's; r is the
  task's pulley (20 mm by default). The `_deg` figures are the same as angles. Both
  valves count: mean abs(u) over both valves' commands, their reversals added, both
  muscles' air added.
"""


def write_outputs(result: SuiteResult, out_dir: str | Path, plots: bool = True,
                  command: str | None = None,
                  on_failure: Callable[[str], None] | None = None) -> list[Path]:
    """Write ``results.csv``, the PNG figures (if ``plots``) and ``report.md``.

    The CSV is written first; a failing plot is reported (``on_failure``, default
    ``warnings.warn``) and the report is written without it.

    :param out_dir: folder, created if missing
    :return: the paths written
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    csv = out / "results.csv"
    result.frame.to_csv(csv, index=False)
    written = [csv]
    images: list[Path] = []
    if plots and result.traces:
        from pam_gym.eval.plots import save_all

        s = result.settings
        seeds = s.get("seeds") or [0]
        try:
            env = s.get("env", ENV_ID)
            images = save_all(result.traces, out, ("" if env == ENV_ID else f"{env}, ")
                              + f"{s.get('fidelity')} fidelity, {s.get('params')} plant, "
                              f"seed {seeds[0]}")
        except Exception as err:  # noqa: BLE001  (the numbers matter more than a plot)
            msg = f"plotting failed, report written without figures: {_one_line(err)}"
            (on_failure or (lambda m: warnings.warn(m, RuntimeWarning, stacklevel=3)))(msg)
        written += images
    md = out / "report.md"
    md.write_text(report_markdown(result, command, [p.name for p in images]),
                  encoding="utf-8")
    written.append(md)
    return written
