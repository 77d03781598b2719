"""The verdict: every controller family, each tuned with the same budget, on both tiers.

``python -m pam_gym.eval.verdict --out docs/verdict`` scores the five experiments for
one block of rows per tier and writes them side by side:

- **lab**: fidelity ``lab``, the ``reconstructed`` plant (the controllers' own nominal
  model plus the lab's valve lag and sensors);
- **rig (calibrated)**: fidelity ``rig`` (the lab plus what real rigs have and the
  paper's model lacks: braid hysteresis, guide friction, the line, heat transfer, valve
  non-idealities) on the ``rig_calibrated`` plant (``pam-calibrate``).

Rows of each block (:data:`ROWS`): the paper's Table 4; PISMC at the paper's gains;
PISMC, the model-based SMC and the PID with the gains ``pam-tune`` found for that tier
on its nominal plant (``eval/tuned/<tier>/<controller>.json``, the same trial budget
for each); the SMC at its registered gains; the shipped RL agents as trained (on the lab
tier). The same seeds for every row.
"""

from __future__ import annotations

import shlex
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

__all__ = ["ROWS", "TIERS", "Row", "Tier", "main", "run_verdict", "verdict_markdown"]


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

    :param label: its label in tables
    :param controller: the registered controller
    :param tuned: True: with its tier's shipped ``pam-tune`` gains
    """

    label: str
    controller: str
    tuned: bool = False


ROWS: tuple[Row, ...] = (
    Row("pismc (paper gains)", "pismc"),
    Row("pismc (tuned)", "pismc", tuned=True),
    Row("smc (shipped)", "smc"),
    Row("smc (tuned)", "smc", tuned=True),
    Row("pid (tuned)", "pid", tuned=True),
    Row("ppo", "ppo"),
    Row("sac", "sac"),
    Row("td3", "td3"),
)
"""The rows of every block, in table order (the paper's row comes first)."""


class _Make:
    """A picklable factory: ``controllers.make(name, **gains)``."""

    def __init__(self, name: str, gains: dict[str, Any]) -> None:
        self.name, self.gains = name, gains

    def __call__(self) -> Any:
        from pam_gym import controllers

        return controllers.make(self.name, **self.gains)


def _specs(tier: Tier, rows: Sequence[Row]) -> list[tuple[str, _Make]]:
    from pam_gym.eval.gains import read_gains

    specs = []
    for row in rows:
        gains = (read_gains(f"{tier.gains}/{row.controller}", row.controller).gains
                 if row.tuned else {})
        specs.append((row.label, _Make(row.controller, gains)))
    return specs


def run_verdict(seeds: int = 3, rows: Sequence[Row] = ROWS,
                tiers: Sequence[Tier] = TIERS, progress: bool = False,
                experiments: Sequence[str] | None = None) -> pd.DataFrame:
    """Score every row of every tier on the five experiments (or ``experiments``),
    seeds 0 .. seeds-1.

    :return: the tidy frame of :func:`pam_gym.eval.evaluate` with a ``tier`` column
    :raises ValueError: a tuned row whose shipped gains file is missing (the message
        names it)
    """
    from pam_gym.eval.suite import evaluate

    frames = []
    for tier in tiers:
        frame = evaluate(_specs(tier, rows), experiments, seeds=seeds, fidelity=tier.fidelity,
                         params=tier.params, progress=progress, on_failure="record")
        frame.insert(0, "tier", tier.label)
        frames.append(frame)
    return pd.concat(frames, ignore_index=True)


def verdict_markdown(frame: pd.DataFrame, command: str) -> str:
    """The two blocks as markdown: per tier the headline table (the paper first) and
    the step table, and how they were made."""
    from pam_gym.eval.report import headline_table, step_table

    out = [f"Made by `{command}`: mean ± sample std over the seeds; mm (settling: s).", ""]
    for tier in dict.fromkeys(frame["tier"]):
        block = frame[frame["tier"] == tier].drop(columns="tier")
        t = next((x for x in TIERS if x.label == tier), None)
        where = f" (fidelity `{t.fidelity}`, plant `{t.params}`)" if t else ""
        out += [f"## {tier}{where}", "", headline_table(block, markdown=True), ""]
        steps = step_table(block, markdown=True)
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
    except ValueError as err:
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
