"""The learning-curve plot: held-out evaluation return vs env steps, one line per agent.

::

    python -m pam_gym.baselines.curves                      # the shipped agents' curves
    python -m pam_gym.baselines.curves runs/ppo0 runs/sac0 --out runs/curves.png

Each run (or shipped folder) holds ``evaluations.csv`` written by ``pam-train``: every
``--eval-freq`` steps the deterministic policy's mean return and mean |x - x_D| on the
same held-out random references (env seeds 10000, ...). The default output is
``baselines/policies/learning_curves.png``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from pam_gym.baselines import POLICIES_DIR
from pam_gym.baselines.families import FAMILY_NAMES

__all__ = ["main", "plot_curves"]

DEFAULT_OUT = POLICIES_DIR / "learning_curves.png"


def _label(folder: Path) -> str:
    card = folder / "model_card.json"
    if card.is_file():
        c = json.loads(card.read_text())
        return (f"{c.get('algorithm', folder.name)} (seed {c.get('seed', '?')}, "
                f"{c.get('wall_clock_s', float('nan')) / 60:.0f} min)")
    return folder.name


def _env_id(folder: Path) -> str:
    """The env a run trained on: its model card's ``env_id`` (PAM-Track-v0 if none)."""
    card = folder / "model_card.json"
    if card.is_file():
        return str(json.loads(card.read_text()).get("env_id") or "PAM-Track-v0")
    return "PAM-Track-v0"


def plot_curves(folders: Sequence[str | Path], out: str | Path = DEFAULT_OUT) -> Path:
    """Plot return and mean |error| vs env steps for each folder; returns the PNG path.
    Runs of PAM-Joint-v0 (their cards' ``env_id``) plot the error in mm of cable at the
    pulley (``r |theta - theta_D|``), as their ``evaluations.csv`` holds it.

    :raises FileNotFoundError: a folder without ``evaluations.csv``.
    :raises ValueError: runs of both envs in one figure.
    """
    envs = {_env_id(Path(f)) for f in folders}
    if len(envs) > 1:
        raise ValueError(f"the runs are of {' and '.join(sorted(envs))}; plot each env's "
                         "runs in their own figure (--out)")
    env_id = envs.pop() if envs else "PAM-Track-v0"
    joint = env_id == "PAM-Joint-v0"
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import pandas as pd

    fig, (ax_r, ax_e) = plt.subplots(1, 2, figsize=(11, 4.2))
    for folder in map(Path, folders):
        csv = folder / "evaluations.csv"
        if not csv.is_file():
            raise FileNotFoundError(f"{csv} not found; pass pam-train run directories")
        df = pd.read_csv(csv)
        label = _label(folder)
        (line,) = ax_r.plot(df["timesteps"], df["mean_return"], marker=".", label=label)
        ax_e.plot(df["timesteps"], df["mean_abs_error_mm"], marker=".", label=label)
        best = df.loc[df["mean_return"].idxmax()]  # what best_model.zip holds
        for ax, col in ((ax_r, "mean_return"), (ax_e, "mean_abs_error_mm")):
            ax.plot(best["timesteps"], best[col], marker="*", ms=13, color=line.get_color(),
                    mec="k", ls="none")
    ax_r.set_xscale("log")
    ax_r.set_yscale("symlog", linthresh=100.0)
    ax_r.set_ylim(top=0.0)
    ax_r.set_xlabel("env steps (100 Hz)")
    ax_r.set_ylabel("held-out return per 10 s episode")
    ax_r.set_title("held-out evaluation return")
    ax_e.set_xscale("log")
    ax_e.set_yscale("log")
    ax_e.set_xlabel("env steps (100 Hz)")
    ax_e.set_ylabel("mean r |theta - theta_D|, mm of cable" if joint else "mean |x - x_D|, mm")
    ax_e.set_title("held-out mean tracking error")
    for ax in (ax_r, ax_e):
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(f"{env_id}, random references, lab fidelity: 5 held-out references "
                 "(env seeds 10000-10004), deterministic policy; star = best held-out "
                 "return (best_model.zip)", fontsize=9)
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m pam_gym.baselines.curves [RUN ...] [--out PNG]``."""
    p = argparse.ArgumentParser(prog="python -m pam_gym.baselines.curves")
    p.add_argument("runs", nargs="*", help="run folders (default: the agent each policy "
                   "family ships in its own folder)")
    p.add_argument("--out", default=str(DEFAULT_OUT))
    args = p.parse_args(argv)
    runs = args.runs or [POLICIES_DIR / a for a in FAMILY_NAMES
                         if (POLICIES_DIR / a / "evaluations.csv").is_file()]
    try:
        print(plot_curves(runs, args.out))
    except (ValueError, FileNotFoundError) as err:
        p.error(str(err))  # one line, exit status 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
