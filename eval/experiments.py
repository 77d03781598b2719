"""The paper's five experiments and their scoring windows (Table 4).

The docs' model page, "The five experiments and their scoring", describes each.

Each experiment names a reference of :mod:`pam_gym.references` and says which part of the
run each Table 4 column is measured on. Times are seconds from the start of the episode
(``t = 0`` at ``reset``); the error is the TRUE contraction minus ``x_D``.

===============  ============  ====  ==================  ================================
id               reference     s     max-error window    steady-state windows
===============  ============  ====  ==================  ================================
``sine_0.5hz``   sine_0.5hz    10    t >= 2 s            -
``sine_1hz``     sine_1hz      6     t >= 1 s            -
``poly7``        poly7         10.5  t >= 0.5 s          -
``poly7_rest``   poly7_rest    25.5  t >= 0.5 s          [12, 13) s and [24.5, 25.5) s
``step``         step          6     -                   [5.0, 5.5) s; step at 0.5 s to
                                                         28.58 mm from 15.88 mm
===============  ============  ====  ==================  ================================

Windows are half-open ``[start, end)``: the steady-state windows of ``poly7_rest`` are the
last second of each 10 s rest (the rests end at 13.0 and 25.5 s), so the sample at
exactly 25.5 s (the final one) is left out, as is the one at 13.0 s where the next move
starts.
"""

from __future__ import annotations

from dataclasses import dataclass

from pam_gym.references import (
    PAPER_HIGH_M,
    PAPER_OFFSET_M,
    PAPER_REFERENCE_IDS,
    PAPER_STEP_TIME_S,
)

__all__ = ["EXPERIMENTS", "EXPERIMENT_IDS", "Experiment", "get_experiment"]


@dataclass(frozen=True)
class Experiment:
    """One of the paper's tracking experiments and how it is scored.

    :param id: experiment id, e.g. ``"sine_0.5hz"``
    :param reference_id: id for :func:`pam_gym.references.make_reference`
    :param title: what the paper calls it (plot titles)
    :param figure: the paper's figure that shows it
    :param duration_s: length of the reference, s (a cross-check; the env decides)
    :param max_error_from_s: start of the max-error window (to the end of the run), s;
        None when Table 4 reports no max error (the step)
    :param ss_windows_s: steady-state windows ``((start, end), ...)``, half-open, s;
        empty when Table 4 reports no steady-state error
    :param step_time_s: time of the step, s; None for a trajectory
    :param step_from_m: level before the step, m (gives the step's direction)
    :param step_target_m: level after the step, m
    """

    id: str
    reference_id: str
    title: str
    figure: int
    duration_s: float
    max_error_from_s: float | None
    ss_windows_s: tuple[tuple[float, float], ...] = ()
    step_time_s: float | None = None
    step_from_m: float | None = None
    step_target_m: float | None = None

    def __post_init__(self) -> None:
        step_fields = (self.step_time_s, self.step_from_m, self.step_target_m)
        if any(v is None for v in step_fields) and any(v is not None for v in step_fields):
            raise ValueError(
                f"experiment {self.id!r}: step_time_s, step_from_m and step_target_m must be "
                "given together (a step) or all left None (a trajectory)"
            )
        for start, end in self.ss_windows_s:
            if not 0.0 <= start < end <= self.duration_s:
                raise ValueError(
                    f"experiment {self.id!r}: steady-state window [{start}, {end}) s must lie "
                    f"inside [0, {self.duration_s}] s with start < end"
                )

    @property
    def is_step(self) -> bool:
        """True for a step response (overshoot and settling time are scored)."""
        return self.step_time_s is not None

    @property
    def rmse_from_s(self) -> float:
        """Start of the RMSE window, s: the max-error window, or 0 (whole run) if none."""
        return 0.0 if self.max_error_from_s is None else self.max_error_from_s


EXPERIMENTS: dict[str, Experiment] = {
    e.id: e
    for e in (
        Experiment("sine_0.5hz", "sine_0.5hz", "Sinusoidal tracking at 0.5 Hz", 3, 10.0, 2.0),
        Experiment("sine_1hz", "sine_1hz", "Sinusoidal tracking at 1 Hz", 4, 6.0, 1.0),
        Experiment("poly7", "poly7", "Seventh-order trajectory tracking", 5, 10.5, 0.5),
        Experiment(
            "poly7_rest",
            "poly7_rest",
            "Seventh-order trajectory with 10 s rests",
            6,
            25.5,
            0.5,
            ss_windows_s=((12.0, 13.0), (24.5, 25.5)),
        ),
        Experiment(
            "step",
            "step",
            "Step response",
            7,
            6.0,
            None,
            ss_windows_s=((5.0, 5.5),),
            step_time_s=PAPER_STEP_TIME_S,
            step_from_m=PAPER_OFFSET_M,
            step_target_m=PAPER_HIGH_M,
        ),
    )
}
"""The five experiments by id, in the paper's (Table 4) order."""

EXPERIMENT_IDS: tuple[str, ...] = tuple(EXPERIMENTS)
assert EXPERIMENT_IDS == PAPER_REFERENCE_IDS  # one list of experiments in the project


def get_experiment(experiment_id: str | Experiment) -> Experiment:
    """Look an experiment up by id (an :class:`Experiment` passes through).

    :raises ValueError: unknown id; the message lists the valid ones.
    """
    if isinstance(experiment_id, Experiment):
        return experiment_id
    try:
        return EXPERIMENTS[experiment_id]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown experiment {experiment_id!r}; valid: {', '.join(EXPERIMENT_IDS)}"
        ) from None
