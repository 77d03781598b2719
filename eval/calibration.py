"""The position-noise calibration: the one lab figure fitted to the paper's Table 4.

The paper gives no sensor noise. The position quantum (9.69 um) follows from the
datasheets; the white noise on top is chosen here, once, so that the paper's PISMC at
its printed gains, on the ``reconstructed`` plant at lab fidelity, gives Table 4's two
steady-state figures: 0.05 mm at the end of each rest of ``poly7_rest`` and 0.05 mm on
the ``step``. For every noise level of a grid the two figures are averaged over seeds,
and the level with the smallest mean squared log ratio to the targets wins:

    J(sigma) = 1/2 sum over the two experiments of ln^2(mean S.S. error(sigma) / 0.05 mm)

No controller gain and no other parameter is touched. Reproduce the shipped value
(:attr:`pam_gym.lab.LabConfig.position_noise_m`) with::

    python -m pam_gym.eval.calibration            # 0-8 um in 0.5 um steps, seeds 0-9

which prints the table of every grid point and the chosen level.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pandas as pd

from pam_gym.eval.paper import TABLE4
from pam_gym.eval.suite import evaluate
from pam_gym.lab import LabConfig

__all__ = ["CALIBRATION_EXPERIMENTS", "NoiseCalibration", "calibrate_position_noise", "main"]

#: The experiments whose steady-state errors the noise is fitted to.
CALIBRATION_EXPERIMENTS: tuple[str, ...] = ("poly7_rest", "step")


@dataclass(frozen=True)
class NoiseCalibration:
    """The result of :func:`calibrate_position_noise`.

    :param table: one row per grid level: ``position_noise_um``, the mean steady-state
        error (mm) of each experiment over the seeds, and ``objective`` (J, dimensionless)
    :param best_um: the chosen level, um (1 sigma)
    :param targets_mm: the paper's steady-state figures, mm
    """

    table: pd.DataFrame
    best_um: float
    targets_mm: dict[str, float]


def calibrate_position_noise(
    grid_um: Sequence[float] = tuple(np.arange(0.0, 8.01, 0.5)),
    seeds: int = 10,
    controller: str = "pismc",
) -> NoiseCalibration:
    """Evaluate ``controller`` at every position-noise level of ``grid_um`` and pick the
    level whose mean steady-state errors come closest to Table 4 (module docs).

    :param grid_um: noise levels, um (1 sigma), each >= 0
    :param seeds: evaluation seeds 0 .. seeds-1 per level (the same seeds at every level)
    :param controller: registered controller name, at its default gains
    :raises ValueError: an empty or negative grid, or seeds < 1
    """
    levels = [float(g) for g in grid_um]
    if not levels or any(not math.isfinite(g) or g < 0.0 for g in levels):
        raise ValueError(f"grid_um = {list(grid_um)!r} must be non-empty, finite and >= 0 "
                         "(micrometres of noise, e.g. 0, 0.5, ..., 8)")
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 1:
        raise ValueError(f"seeds = {seeds!r} must be an integer >= 1")
    targets = {e: float(TABLE4[e].ss_error_mm) for e in CALIBRATION_EXPERIMENTS}
    rows = []
    for level in levels:
        lab = LabConfig.lab().replace(position_noise_m=level * 1e-6)
        frame = evaluate([controller], list(CALIBRATION_EXPERIMENTS), seeds=seeds,
                         fidelity=lab)
        if (frame["status"] != "ok").any():
            bad = frame[frame["status"] != "ok"].iloc[0]
            raise RuntimeError(f"{controller} failed at {level} um on {bad['experiment']} "
                               f"seed {bad['seed']}: {bad['error']}")
        row: dict[str, float] = {"position_noise_um": level}
        for e in CALIBRATION_EXPERIMENTS:
            row[f"{e}_ss_mm"] = float(frame.loc[frame["experiment"] == e,
                                                "ss_error_mm"].mean())
        row["objective"] = 0.5 * sum(math.log(row[f"{e}_ss_mm"] / targets[e]) ** 2
                                     for e in CALIBRATION_EXPERIMENTS)
        rows.append(row)
    table = pd.DataFrame(rows)
    best = float(table.loc[table["objective"].idxmin(), "position_noise_um"])
    return NoiseCalibration(table=table, best_um=best, targets_mm=targets)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m pam_gym.eval.calibration``: run the calibration and print its table."""
    from pam_gym.cli_args import ArgumentParser, int_at_least

    parser = ArgumentParser(prog="python -m pam_gym.eval.calibration",
                           description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int_at_least(1), default=10,
                        help="seeds 0 .. N-1 per noise level (default 10)")
    parser.add_argument("--step-um", type=float, default=0.5,
                        help="grid spacing, um (default 0.5)")
    parser.add_argument("--max-um", type=float, default=8.0,
                        help="largest noise level, um (default 8)")
    args = parser.parse_args(argv)
    if not (math.isfinite(args.step_um) and args.step_um > 0.0):
        parser.error(f"--step-um {args.step_um}: must be a finite number > 0")
    if not (math.isfinite(args.max_um) and 0.0 <= args.max_um <= 100.0):
        parser.error(f"--max-um {args.max_um}: must lie in [0, 100] um")
    grid = np.arange(0.0, args.max_um + 1e-9, args.step_um)
    result = calibrate_position_noise(grid, seeds=args.seeds)
    print(f"PISMC, reconstructed plant, lab fidelity, seeds 0-{args.seeds - 1}; targets "
          + ", ".join(f"{e} S.S. {v:g} mm" for e, v in result.targets_mm.items()))
    print(result.table.to_string(index=False, float_format=lambda v: f"{v:.4f}"))
    print(f"chosen position noise: {result.best_um:g} um (1 sigma); shipped: "
          f"{LabConfig.lab().position_noise_m * 1e6:g} um")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
