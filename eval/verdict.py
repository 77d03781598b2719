"""The verdict: every controller family, each tuned with the same budget, on both tiers.

``python -m pam_gym.eval.verdict --out docs/verdict`` scores the five experiments for
one block of rows per tier and writes them side by side:

- **lab**: fidelity ``lab``, the ``reconstructed`` plant (the controllers' own nominal
  model plus the lab's valve lag and sensors);
- **rig (calibrated)**: fidelity ``rig`` (the lab plus what real rigs have and the
  paper's model lacks: braid hysteresis, guide friction, the line, heat transfer, valve
  non-idealities) on the ``rig_calibrated`` plant (``pam-calibrate``).

Rows of each block (:func:`default_rows`): the paper's Table 4; the classical rows
(:data:`CLASSICAL_ROWS`: PISMC at the paper's gains; PISMC, the model-based SMC and the
PID with the gains ``pam-tune`` found for that tier on its nominal plant,
``eval/tuned/<tier>/<controller>.json``, the same trial budget for each; the SMC at its
registered gains); then one row per trained-policy family that has an agent shipped
(:func:`agent_rows`, in the order of :data:`pam_gym.baselines.families.FAMILIES`: ``ppo``,
``sac``, ``td3``, ``ppo_rig``, ``pismc+ppo``, ...), each scored as trained (whatever
tier it was trained on). The same evaluation seeds for every row.

A classical row is deterministic given the evaluation seed: its cells are the mean ±
sample std over the evaluation seeds. An agent row is every shipped training seed of its
family (``baselines/policies/<family>/seed_<s>/``, expanded as ``pam-eval --controller
<family>`` expands them, :func:`pam_gym.eval.aggregate.seed_specs`): its cells are the
interquartile mean [95 % stratified bootstrap interval] over training seeds x evaluation
seeds (:func:`pam_gym.eval.aggregate.aggregate_frame`); a family that ships only its one
agent is that agent, its interval over the evaluation seeds.
"""

from __future__ import annotations

import shlex
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

__all__ = ["CLASSICAL_ROWS", "STEP_FIGURES", "TABLE_FIGURES", "TIERS", "Row", "Tier",
           "agent_rows", "default_rows", "main", "run_verdict", "verdict_markdown"]


@dataclass(frozen=True)
class Tier:
    """One block of the verdict.

    :param label: the block's name in tables
    :param fidelity: the env's fidelity
    :param params: the plant preset
    :param gains: the folder of ``pam-tune``'s shipped gains for this tier
        (``eval/tuned/<gains>/``)
    """

    label: str
    fidelity: str
    params: str
    gains: str


TIERS: tuple[Tier, ...] = (
    Tier("lab", "lab", "reconstructed", "lab"),
    Tier("rig (calibrated)", "rig", "rig_calibrated", "rig"),
)
"""The two tiers, in table order."""


@dataclass(frozen=True)
class Row:
    """One row of a block.

    :param label: its label in tables (an agent row: its family's name, which its seeds'
        labels ``<family>@<s>`` start with)
    :param controller: the registered controller (an agent row: the policy family)
    :param tuned: True: with its tier's shipped ``pam-tune`` gains
    :param agent: True: a trained-policy family, scored over all its shipped seeds and
        shown as IQM [95 % interval]
    """

    label: str
    controller: str
    tuned: bool = False
    agent: bool = False


CLASSICAL_ROWS: tuple[Row, ...] = (
    Row("pismc (paper gains)", "pismc"),
    Row("pismc (tuned)", "pismc", tuned=True),
    Row("smc (shipped)", "smc"),
    Row("smc (tuned)", "smc", tuned=True),
    Row("pid (tuned)", "pid", tuned=True),
)
"""The classical rows of every block, in table order (after the paper's row)."""

#: The figures of the headline table (per experiment, where it has them): Table 4's
#: pair and the step's overshoot, mm.
TABLE_FIGURES = ("max_error_mm", "ss_error_mm", "overshoot_mm")
#: The figures of the step table: overshoot (mm), settling time to 0.1 mm (s), S.S. (mm).
STEP_FIGURES = ("overshoot_mm", "settling_time_s", "ss_error_mm")


def agent_rows(root: Path | None = None) -> tuple[Row, ...]:
    """One agent row per PAM-Track-v0 policy family with an agent shipped, in the
    families' order (the joint's families act on another env and have no row).

    A family counts as shipped when ``<root>/<family>/`` holds seed folders
    (:func:`pam_gym.baselines.files.shipped_seeds`) or its one agent's ``model.zip``;
    a family not shipped yet has no row.

    :param root: the policies folder (default :data:`pam_gym.baselines.POLICIES_DIR`,
        read when called).
    """
    from pam_gym.baselines.families import families_of_env
    from pam_gym.baselines.files import FINAL_MODEL, shipped_seeds
    from pam_gym.registration import ENV_ID

    if root is None:
        from pam_gym import baselines

        root = baselines.POLICIES_DIR
    root = Path(root)
    return tuple(Row(name, name, agent=True) for name in families_of_env(ENV_ID)
                 if shipped_seeds(name, root) or (root / name / FINAL_MODEL).is_file())


def default_rows(root: Path | None = None) -> tuple[Row, ...]:
    """The verdict's rows: :data:`CLASSICAL_ROWS`, then :func:`agent_rows`."""
    return CLASSICAL_ROWS + agent_rows(root)


class _Make:
    """A picklable factory: ``controllers.make(name, **gains)``."""

    def __init__(self, name: str, gains: dict[str, Any]) -> None:
        self.name, self.gains = name, gains

    def __call__(self) -> Any:
        from pam_gym import controllers

        return controllers.make(self.name, **self.gains)


def _specs(tier: Tier, rows: Sequence[Row]) -> tuple[list[tuple[str, Any]], dict[str, Row]]:
    """The suite's ``(label, factory)`` pairs of ``rows`` and the row of each label (an
    agent row has one label per shipped seed)."""
    from pam_gym.eval.aggregate import seed_specs
    from pam_gym.eval.gains import read_gains

    specs: list[tuple[str, Any]] = []
    row_of: dict[str, Row] = {}
    for row in rows:
        if row.agent:
            expanded, _ = seed_specs([row.controller], {})
            pairs = [(row.label, _Make(s, {})) if isinstance(s, str) else tuple(s)
                     for s in expanded]
        else:
            gains = (read_gains(f"{tier.gains}/{row.controller}", row.controller).gains
                     if row.tuned else {})
            pairs = [(row.label, _Make(row.controller, gains))]
        for label, factory in pairs:
            specs.append((label, factory))
            row_of[label] = row
    return specs, row_of


def run_verdict(seeds: int = 3, rows: Sequence[Row] | None = None,
                tiers: Sequence[Tier] = TIERS, progress: bool = False,
                experiments: Sequence[str] | None = None) -> pd.DataFrame:
    """Score every row of every tier on the five experiments (or ``experiments``),
    evaluation seeds 0 .. seeds-1.

    :param rows: the rows (default :func:`default_rows`: an agent row runs every shipped
        seed of its family).
    :return: the tidy frame of :func:`pam_gym.eval.evaluate` (``controller`` is the
        row's label, or ``<family>@<s>`` for an agent's seed) with the columns ``tier``,
        ``row`` (the row's label) and ``kind`` (``classical`` or ``agent``) in front
    :raises ValueError: a tuned row whose shipped gains file is missing (the message
        names it), or an agent seed that does not load
    :raises FileNotFoundError: an agent row whose family has nothing shipped
    """
    from pam_gym.eval.suite import evaluate

    rows = default_rows() if rows is None else tuple(rows)
    frames = []
    for tier in tiers:
        specs, row_of = _specs(tier, rows)
        frame = evaluate(specs, experiments, seeds=seeds, fidelity=tier.fidelity,
                         params=tier.params, progress=progress, on_failure="record")
        frame.insert(0, "kind", [("agent" if row_of[c].agent else "classical")
                                 for c in frame["controller"]])
        frame.insert(0, "row", [row_of[c].label for c in frame["controller"]])
        frame.insert(0, "tier", tier.label)
        frames.append(frame)
    return pd.concat(frames, ignore_index=True)


def _columns(frame: pd.DataFrame) -> list[tuple[str, str, str, float | None]]:
    """The headline table's columns, ``(experiment, figure, header, paper figure)``: per
    experiment run, Table 4's max and S.S. error where the paper has them, and the
    step's overshoot."""
    from pam_gym.eval.experiments import EXPERIMENTS
    from pam_gym.eval.paper import PAPER_STEP, TABLE4

    columns = []
    for e in dict.fromkeys(frame["experiment"]):
        paper = TABLE4.get(e)
        if paper is not None and paper.max_error_mm is not None:
            columns.append((e, "max_error_mm", f"{e} max", paper.max_error_mm))
        if paper is not None and paper.ss_error_mm is not None:
            columns.append((e, "ss_error_mm", f"{e} S.S.", paper.ss_error_mm))
        if EXPERIMENTS[e].is_step:
            columns.append((e, "overshoot_mm", f"{e} overshoot", PAPER_STEP["overshoot_mm"]))
    return columns


def _agent_cells(runs: pd.DataFrame, figures: Sequence[str]) -> dict[tuple[str, str], str]:
    """``{(experiment, figure): "IQM [low, high]"}`` of one agent row's runs (every seed's
    label), by :func:`pam_gym.eval.aggregate.aggregate_frame` over the family.

    A figure with a NaN in some run that finished (a settling time never reached) is
    ``never in k of n runs``; ``[k failed]`` is appended where runs failed, ``failed``
    where all did.
    """
    from pam_gym.eval.aggregate import aggregate_frame, format_interval

    agg = aggregate_frame(runs, figures)  # the labels <family>@<s>: one family
    cells: dict[tuple[str, str], str] = {}
    for exp in dict.fromkeys(runs["experiment"]):
        sub = runs[runs["experiment"] == exp]
        ok = sub[sub["status"] == "ok"]
        n_failed = len(sub) - len(ok)
        for fig in figures:
            if ok.empty:
                cells[(exp, fig)] = "failed"
                continue
            values = ok[fig] if fig in ok else pd.Series(dtype=float)
            missing = int(values.isna().sum())
            settling = fig == "settling_time_s"
            if missing == len(ok):
                text = "never" if settling else "-"
            elif missing:
                text = (f"never in {missing} of {len(ok)} runs" if settling
                        else f"NaN in {missing} of {len(ok)} runs")
            else:
                r = agg[(agg["experiment"] == exp) & (agg["figure"] == fig)].iloc[0]
                text = format_interval(r["iqm"], r["low"], r["high"])
            cells[(exp, fig)] = text + (f" [{n_failed} failed]" if n_failed else "")
    return cells


def _row_labels(block: pd.DataFrame) -> list[tuple[str, bool, pd.DataFrame]]:
    """``(label shown, is agent, its runs)`` per row of a tier's block, in table order."""
    if "row" not in block:  # a frame without the verdict's columns: every label a row
        block = block.assign(row=block["controller"], kind="classical")
    out = []
    for label in dict.fromkeys(block["row"]):
        runs = block[block["row"] == label]
        agent = bool((runs["kind"] == "agent").all())
        if agent:
            n = runs["controller"].nunique()
            shown = f"{label} ({n} seeds)" if n > 1 else f"{label} (1 agent)"
        else:
            shown = label
        out.append((shown, agent, runs))
    return out


def _block_tables(block: pd.DataFrame) -> tuple[str, str | None]:
    """The headline table and the step table of one tier's block (markdown)."""
    from pam_gym.eval.experiments import EXPERIMENTS
    from pam_gym.eval.paper import PAPER_STEP, TABLE4
    from pam_gym.eval.report import _cell, _num, format_table
    from pam_gym.eval.suite import summarize

    columns = _columns(block)
    steps = [e for e in dict.fromkeys(block["experiment"]) if EXPERIMENTS[e].is_step]
    head_rows = [["paper (Table 4)"] + [_num(c[3], 2) for c in columns]]
    step_rows = [["paper", _num(PAPER_STEP["overshoot_mm"], 2),
                  f"< {PAPER_STEP['settling_time_s']:g}", _num(TABLE4["step"].ss_error_mm, 2)]]
    for shown, agent, runs in _row_labels(block):
        if agent:
            cells = _agent_cells(runs, tuple(dict.fromkeys(TABLE_FIGURES + STEP_FIGURES)))
        else:
            summary = summarize(runs)
            idx = {r["experiment"]: r for _, r in summary.iterrows()}
            cells = {(e, f): _cell(idx.get(e), f, "±")
                     for e in dict.fromkeys(runs["experiment"])
                     for f in dict.fromkeys(TABLE_FIGURES + STEP_FIGURES)}
        head_rows.append([shown] + [cells.get((e, f), "-") for e, f, _, _ in columns])
        if steps:
            step_rows.append([shown] + [cells.get((steps[0], f), "-") for f in STEP_FIGURES])
    header = ["controller"] + [c[2] for c in columns]
    head = format_table(header, head_rows, markdown=True)
    step = (format_table(["controller", "overshoot (mm)", "settling to 0.1 mm (s)",
                          "S.S. error (mm)"], step_rows, markdown=True) if steps else None)
    return head, step


def verdict_markdown(frame: pd.DataFrame, command: str) -> str:
    """The two blocks as markdown: per tier the headline table (the paper first) and
    the step table, and how they were made.

    :param frame: :func:`run_verdict`'s frame (or its ``results.csv`` read back).
    """
    from pam_gym.eval.aggregate import BOOTSTRAP_REPS

    out = [f"Made by `{command}`; mm (settling: s). Classical rows: mean ± sample std "
           "over the evaluation seeds. Agent rows (a trained-policy family, every shipped "
           "training seed; `N seeds` in the label): interquartile mean [95 % stratified "
           "bootstrap interval] over training seeds x evaluation seeds "
           f"({BOOTSTRAP_REPS} replicates, `pam_gym.eval.aggregate`); a family shipping "
           "one agent (`1 agent`): over the evaluation seeds.", ""]
    for tier in dict.fromkeys(frame["tier"]):
        block = frame[frame["tier"] == tier].drop(columns="tier")
        t = next((x for x in TIERS if x.label == tier), None)
        where = f" (fidelity `{t.fidelity}`, plant `{t.params}`)" if t else ""
        head, steps = _block_tables(block)
        out += [f"## {tier}{where}", "", head, ""]
        if steps:
            out += ["Step response:", "", steps, ""]
        failed = block[block["status"] != "ok"]
        for _, r in failed.iterrows():
            out.append(f"- {r['controller']} failed on {r['experiment']} seed "
                       f"{r['seed']}: {r['error']}")
        if len(failed):
            out.append("")
    return "\n".join(out)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m pam_gym.eval.verdict``: run it, print it, write ``--out``."""
    from pam_gym.cli_args import ArgumentParser, int_at_least
    from pam_gym.eval.folder_owner import own_folder

    parser = ArgumentParser(prog="python -m pam_gym.eval.verdict",
                            description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int_at_least(1), default=3,
                        help="evaluation seeds 0 .. N-1 (default 3)")
    parser.add_argument("--out", type=Path, default=None,
                        help="folder for verdict.md and results.csv")
    args = parser.parse_args(argv)
    command = " ".join(["python -m pam_gym.eval.verdict",
                        shlex.join(sys.argv[1:] if argv is None else argv)]).strip()
    try:
        frame = run_verdict(args.seeds, progress=True)
    except (ValueError, FileNotFoundError) as err:
        parser.error(str(err))
    text = verdict_markdown(frame, command)
    print(text)
    if args.out is not None:
        try:
            with own_folder(args.out, "evaluation"):
                (args.out / "verdict.md").write_text("# The verdict\n\n" + text)
                frame.to_csv(args.out / "results.csv", index=False)
        except ValueError as err:
            parser.error(str(err))
        print(f"wrote {args.out / 'verdict.md'} and {args.out / 'results.csv'}")
    return 0 if (frame["status"] == "ok").all() else 1


if __name__ == "__main__":
    raise SystemExit(main())
