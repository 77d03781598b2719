"""Ship a trained run as ``baselines/policies/<family>/`` and fill in its pam-eval figures.

::

    python -m pam_gym.baselines.ship copy runs/sac0 --which best      # -> baselines/policies/sac/
    pam-eval --controller ppo sac td3 --out results/rl          # the harness, 1 kHz
    python -m pam_gym.baselines.ship fill results/rl/results.csv        # figures -> model cards
    python -m pam_gym.baselines.ship copy runs/ppo/seed_3 --seed-folder  # -> .../ppo/seed_3/
    python -m pam_gym.baselines.ship copy runs/ppo_rig/seed_3 --seed-folder --family ppo_rig

The destination is the folder of a policy family (:mod:`pam_gym.baselines.families`):
``--family NAME``, else the family the run's model card records (``pismc+ppo`` for a
residual run), else the run's algorithm (``ppo``, ``sac``, ``td3``). A family of
another algorithm than the run's, or a residual family for a run that is not one (or
the reverse), is refused before anything is copied; the shipped card records the
family. ``copy`` takes the run's ``best_model.zip`` (the best held-out return, selected on
random references only) or its final ``model.zip``, the matching ``vecnormalize.pkl``,
``evaluations.csv`` (for :mod:`pam_gym.baselines.curves`) and the model card, to which it adds
``shipped_model`` and the file sizes. With ``--seed-folder`` it goes to
``baselines/policies/<family>/seed_<s>/`` instead (``s`` the run's training seed), one of
several shipped seeds that ``pam-eval --controller <family>`` scores together
(:mod:`pam_gym.eval.aggregate`); the agent in ``<family>/`` itself is left alone. ``fill``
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
from pam_gym.baselines.families import FAMILIES, FAMILY_NAMES, PolicyFamily, get_family

__all__ = ["copy_run", "fill_scores", "main", "run_family"]

_FIGURES = ("max_error_mm", "ss_error_mm", "rmse_mm", "overshoot_mm", "settling_time_s",
            "mean_abs_voltage_v", "valve_reversals_per_s")


def run_family(card: dict, family: str | None = None) -> PolicyFamily:
    """The family a run with model card ``card`` ships into: ``family``, else the card's
    ``family``, else its algorithm; checked against the run.

    :raises ValueError: not a family (the message lists them), a family of another
        algorithm, or a residual family for a run that is not one (or the reverse).
    """
    algo = str(card.get("algorithm", "")).lower()
    name = family or card.get("family") or algo
    fam = get_family(name)
    env_id = card.get("env_id") or FAMILIES["ppo"].env_id
    if fam.env_id != env_id:
        fits = [f.name for f in FAMILIES.values() if f.env_id == env_id and f.algo == algo]
        raise ValueError(f"family {fam.name!r} is {fam.env_id} agents; the run was trained "
                         f"on {env_id} (its model card): pass --family with one of "
                         + (", ".join(fits) or f"the {env_id} families"))
    if fam.algo != algo:
        raise ValueError(f"family {fam.name!r} is {fam.algo.upper()} agents; the run holds a "
                         f"{algo.upper()} model: pass --family with one of "
                         + ", ".join(f.name for f in FAMILIES.values() if f.algo == algo))
    residual = card.get("residual")
    if fam.is_residual != (residual is not None):
        what = (f"a residual run on {residual.get('base')!r}" if residual else
                "a run that commands the valve itself (no residual in its model card)")
        fits = [f.name for f in FAMILIES.values()
                if f.algo == algo and f.is_residual == (residual is not None)]
        raise ValueError(f"family {fam.name!r} "
                         + ("adds a correction to " + repr(fam.residual_on) if fam.is_residual
                            else "commands the valve itself")
                         + f", but the run is {what}; pass --family with one of "
                         + ", ".join(fits))
    if fam.is_residual and residual.get("base") != fam.residual_on:
        raise ValueError(f"family {fam.name!r} corrects {fam.residual_on!r}, the run "
                         f"{residual.get('base')!r}")
    return fam


def copy_run(run: str | Path, which: str = "best", dest_root: Path = POLICIES_DIR,
             seed_folder: bool = False, family: str | None = None) -> Path:
    """Copy a finished pam-train run into ``dest_root/<family>/``; returns that folder.

    :param run: the run directory. :param which: ``best`` or ``final``.
    :param seed_folder: copy into ``dest_root/<family>/seed_<s>/`` (the run's seed) instead.
    :param family: the policy family (default: the card's, else the run's algorithm;
        :func:`run_family`).
    :raises FileNotFoundError: a file of the run is missing.
    :raises ValueError: a family that does not fit the run (nothing is copied).
    """
    run = Path(run)
    card = json.loads((run / "model_card.json").read_text())
    algo = card["algorithm"].lower()
    fam = run_family(card, family)
    src_zip = run / ("best_model.zip" if which == "best" else "model.zip")
    src_stats = run / ("best_vecnormalize.pkl" if which == "best" else "vecnormalize.pkl")
    for src in (src_zip, run / "evaluations.csv") + (
            (src_stats,) if card.get("normalize") is not None else ()):
        if not src.is_file():
            raise FileNotFoundError(f"{str(src)!r} is missing; ship a finished pam-train run")
    card["family"] = fam.name
    dest = fam.folder(dest_root)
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
                                 ("mean_return", "mean_abs_error_mm", "max_error_mm",
                                  "mean_abs_error_deg", "max_error_deg") if k in best}
    else:
        card["shipped_model_timesteps"] = int(card["timesteps_done"])
    from pam_gym.baselines.config import default_config_path

    config = Path(card.get("config_file", ""))
    if config.parent == default_config_path(algo).parent:  # a shipped hyperparameter file
        card["config_file"] = f"baselines/hyperparams/{config.name}"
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

    :returns: the families whose cards were updated.
    """
    import pandas as pd

    frame = pd.read_csv(results_csv)
    done = []
    for algo in FAMILY_NAMES:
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
                   help="copy into baselines/policies/<family>/seed_<s>/ (one of several "
                   "seeds)")
    c.add_argument("--family", choices=FAMILY_NAMES, default=None,
                   help="the policy family to ship into (default: the one the run's model "
                   "card records, else its algorithm)")
    f = sub.add_parser("fill")
    f.add_argument("results")
    f.add_argument("--command", default=None, help="the pam-eval command that made it")
    args = p.parse_args(argv)
    if args.cmd == "copy":
        try:
            print(copy_run(args.run, args.which, seed_folder=args.seed_folder,
                           family=args.family))
        except (ValueError, FileNotFoundError) as err:
            p.exit(2, f"{p.prog}: error: {err}\n")
    else:
        print("filled:", ", ".join(fill_scores(args.results, command=args.command)) or "none")
    return 0


if __name__ == "__main__":
    sys.exit(main())
