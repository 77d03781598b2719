"""Ship a trained run as ``baselines/policies/<algo>/`` and fill in its pam-eval figures.

::

    python -m pam_gym.baselines.ship copy runs/sac0 --which best      # -> baselines/policies/sac/
    pam-eval --controller ppo sac td3 --out results/rl          # the harness, 1 kHz
    python -m pam_gym.baselines.ship fill results/rl/results.csv        # figures -> model cards
    python -m pam_gym.baselines.ship copy runs/ppo/seed_3 --seed-folder  # -> .../ppo/seed_3/

``copy`` takes the run's ``best_model.zip`` (the best held-out return, selected on
random references only) or its final ``model.zip``, the matching ``vecnormalize.pkl``,
``evaluations.csv`` (for :mod:`pam_gym.baselines.curves`) and the model card, to which it adds
``shipped_model`` and the file sizes. With ``--seed-folder`` it goes to
``baselines/policies/<algo>/seed_<s>/`` instead (``s`` the run's training seed), one of
several shipped seeds that ``pam-eval --controller <algo>`` scores together
(:mod:`pam_gym.eval.aggregate`); the agent in ``<algo>/`` itself is left alone. ``fill``
copies the rows of a pam-eval ``results.csv`` (lab fidelity, seed 0) into each shipped
card's ``pam_eval``.
"""

from __future__ import annotations

import argparse
import json
import math
import shutil
import sys
from collections.abc import Sequence
from pathlib import Path

from pam_gym.baselines import POLICIES_DIR
from pam_gym.baselines.config import ALGOS

__all__ = ["copy_run", "fill_scores", "main"]

_FIGURES = ("max_error_mm", "ss_error_mm", "rmse_mm", "overshoot_mm", "settling_time_s",
            "mean_abs_voltage_v", "valve_reversals_per_s")


def copy_run(run: str | Path, which: str = "best", dest_root: Path = POLICIES_DIR,
             seed_folder: bool = False) -> Path:
    """Copy a finished pam-train run into ``dest_root/<algo>/``; returns that folder.

    :param run: the run directory. :param which: ``best`` or ``final``.
    :param seed_folder: copy into ``dest_root/<algo>/seed_<s>/`` (the run's seed) instead.
    :raises FileNotFoundError: a file of the run is missing.
    """
    run = Path(run)
    card = json.loads((run / "model_card.json").read_text())
    algo = card["algorithm"].lower()
    src_zip = run / ("best_model.zip" if which == "best" else "model.zip")
    src_stats = run / ("best_vecnormalize.pkl" if which == "best" else "vecnormalize.pkl")
    dest = dest_root / algo
    if seed_folder:
        from pam_gym.baselines.files import SEED_FOLDER

        dest = dest / SEED_FOLDER.format(seed=int(card["seed"]))
    dest.mkdir(parents=True, exist_ok=True)
    for old in dest.iterdir():
        if old.is_file():
            old.unlink()
    shutil.copy2(src_zip, dest / "model.zip")
    if card.get("normalize") is not None:
        shutil.copy2(src_stats, dest / "vecnormalize.pkl")
    shutil.copy2(run / "evaluations.csv", dest / "evaluations.csv")
    card["shipped_model"] = (
        "best_model.zip: the checkpoint with the best mean return on the held-out random "
        "references (env seeds " + ", ".join(map(str, card["held_out_env_seeds"])) + ")"
        if which == "best" else "model.zip: the final model")
    if which == "best":  # the row of evaluations.csv that best_model.zip was saved at
        import pandas as pd

        ev = pd.read_csv(run / "evaluations.csv")
        best = ev.loc[ev["mean_return"].idxmax()]
        card["shipped_model_timesteps"] = int(best["timesteps"])
        card["held_out_best"] = {k: float(best[k]) for k in
                                 ("mean_return", "mean_abs_error_mm", "max_error_mm")}
    else:
        card["shipped_model_timesteps"] = int(card["timesteps_done"])
    from pam_gym.baselines.config import default_config_path

    if Path(card.get("config_file", "")) == default_config_path(algo):
        card["config_file"] = f"baselines/hyperparams/{algo}.yml"
    card["wall_clock_note"] = (
        "wall_clock_s is the training time on a 2-core machine shared with other jobs "
        "(another training ran beside it); on an idle machine it is shorter")
    card["files"] = {p.name: p.stat().st_size for p in sorted(dest.iterdir())}
    card["pam_eval"] = None
    (dest / "model_card.json").write_text(json.dumps(card, indent=2) + "\n")
    return dest


def fill_scores(results_csv: str | Path, dest_root: Path = POLICIES_DIR,
                command: str | None = None) -> list[str]:
    """Write each shipped agent's rows of a pam-eval ``results.csv`` into its card.

    :returns: the algorithms whose cards were updated.
    """
    import pandas as pd

    frame = pd.read_csv(results_csv)
    done = []
    for algo in ALGOS:
        card_path = dest_root / algo / "model_card.json"
        rows = frame[frame["controller"] == algo]
        if rows.empty or not card_path.is_file():
            continue
        card = json.loads(card_path.read_text())
        per_exp = {}
        for _, r in rows.iterrows():
            per_exp[r["experiment"]] = {
                k: (None if (isinstance(r[k], float) and math.isnan(r[k])) else
                    round(float(r[k]), 4)) for k in _FIGURES if k in r}
            per_exp[r["experiment"]]["status"] = r["status"]
        first = rows.iloc[0]
        card["pam_eval"] = {
            "command": command or "pam-eval --controller ppo sac td3",
            "fidelity": str(first.get("fidelity", "lab")),
            "seed": int(first.get("seed", 0)),
            "control_hz": float(first.get("control_hz", 1000.0)),
            "experiments": per_exp,
        }
        card_path.write_text(json.dumps(card, indent=2) + "\n")
        done.append(algo)
    return done


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m pam_gym.baselines.ship copy RUN [--which best|final]`` or ``fill RESULTS``."""
    p = argparse.ArgumentParser(prog="python -m pam_gym.baselines.ship")
    sub = p.add_subparsers(dest="cmd", required=True)
    c = sub.add_parser("copy")
    c.add_argument("run")
    c.add_argument("--which", choices=("best", "final"), default="best")
    c.add_argument("--seed-folder", action="store_true",
                   help="copy into baselines/policies/<algo>/seed_<s>/ (one of several seeds)")
    f = sub.add_parser("fill")
    f.add_argument("results")
    f.add_argument("--command", default=None, help="the pam-eval command that made it")
    args = p.parse_args(argv)
    if args.cmd == "copy":
        print(copy_run(args.run, args.which, seed_folder=args.seed_folder))
    else:
        print("filled:", ", ".join(fill_scores(args.results, command=args.command)) or "none")
    return 0


if __name__ == "__main__":
    sys.exit(main())
