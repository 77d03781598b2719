"""The paper's measured figures (Table 4) and the literature it compares against, as data.

Source: "Robust control law for pneumatic artificial muscles", Table 4 and the Results
and Discussion sections. All figures in mm (or s) as printed.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["LITERATURE", "PAPER_STEP", "TABLE4", "LiteratureFigure", "PaperFigure"]


@dataclass(frozen=True)
class PaperFigure:
    """One row of Table 4, measured on the paper's hardware.

    :param experiment: experiment id (:mod:`pam_gym.eval.experiments`)
    :param max_error_mm: maximum tracking error, mm; None where Table 4 prints "-"
    :param ss_error_mm: steady-state error, mm; None where Table 4 prints "-"
    """

    experiment: str
    max_error_mm: float | None
    ss_error_mm: float | None


TABLE4: dict[str, PaperFigure] = {
    f.experiment: f
    for f in (
        PaperFigure("sine_0.5hz", 0.71, None),
        PaperFigure("sine_1hz", 1.9, None),
        PaperFigure("poly7", 0.37, None),
        PaperFigure("poly7_rest", 0.38, 0.05),
        PaperFigure("step", None, 0.05),
    )
}
"""Table 4 ("Controller performance") by experiment id."""

PAPER_STEP: dict[str, float] = {
    "overshoot_mm": 0.0,  # "illustrates no overshoot"
    "settling_time_s": 0.5,  # "sub 100 um accuracy in less than 0.5 s" (an upper bound)
}
"""The step response in the text: no overshoot, |error| < 0.1 mm within 0.5 s."""


@dataclass(frozen=True)
class LiteratureFigure:
    """A figure the paper cites from earlier work.

    :param source: who reported it
    :param controller: the kind of controller
    :param quantity: what was measured
    :param value_mm: the figure, mm
    :param experiment: the comparable experiment id here, or None
    """

    source: str
    controller: str
    quantity: str
    value_mm: float
    experiment: str | None


LITERATURE: tuple[LiteratureFigure, ...] = (
    LiteratureFigure("De Volder et al. [17]", "PISMC", "positioning accuracy (+-)", 0.030, None),
    LiteratureFigure("Shen et al. [18]", "SMC", "max tracking error, 0.5 Hz sine", 0.75,
                     "sine_0.5hz"),
    LiteratureFigure("Shen et al. [18]", "SMC", "max tracking error, 1 Hz sine", 1.5,
                     "sine_1hz"),
)
"""Literature figures cited in the paper's Discussion."""
