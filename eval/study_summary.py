"""Statistics of a Monte Carlo study's cases: failures, the spread of the errors, and
which drawn quantity hurts.

Both functions take the cases' frame (columns :data:`pam_gym.eval.cases.CASE_COLUMNS`)
and group it by controller and experiment. Statistics are over the ``ok`` cases of the
sampled plants (the nominal case, point :data:`pam_gym.eval.cases.NOMINAL_POINT`, is
reported beside them, not among them); the failure rate is over all sampled cases. A
controller that fails on the hardest plants is therefore scored on the easier ones only:
read both.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np
import pandas as pd

from pam_gym.eval.cases import NOMINAL_POINT, STATUSES, primary_metric
from pam_gym.quantities import QUANTITIES

__all__ = ["SUMMARY_METRICS", "sensitivity", "summarize"]

SUMMARY_METRICS: tuple[str, ...] = ("max_error_mm", "ss_error_mm")
"""The metrics :func:`summarize` gives quantiles of."""


def summarize(frame: pd.DataFrame) -> pd.DataFrame:
    """Per controller and experiment: failures and the spread of the errors.

    Columns: ``controller, experiment, n`` (sampled cases), ``n_ok, n_terminated,
    n_diverged, n_error, failure_rate`` (failed / n), and for each of
    :data:`SUMMARY_METRICS`: ``_nominal`` (the nominal plant's value), ``_median``,
    ``_p95`` (numpy's linear percentile), ``_worst`` and ``_worst_point`` (the sample that
    gave it; -2 if none), over the ``ok`` cases with a finite value (NaN if none).
    """
    out = []
    for (ctrl, exp), g in frame.groupby(["controller", "experiment"], sort=False):
        nominal = g[g["point"] == NOMINAL_POINT]
        s = g[g["point"] != NOMINAL_POINT]
        ok = s[s["status"] == "ok"]
        row: dict[str, Any] = {"controller": ctrl, "experiment": exp, "n": len(s),
                               "n_ok": len(ok)}
        for status in STATUSES[1:]:
            row[f"n_{status}"] = int((s["status"] == status).sum())
        row["failure_rate"] = (len(s) - len(ok)) / len(s) if len(s) else math.nan
        for m in SUMMARY_METRICS:
            nom = nominal[nominal["status"] == "ok"][m]
            row[f"{m}_nominal"] = float(nom.iloc[0]) if len(nom) else math.nan
            vals = ok[m].to_numpy(dtype=float)
            finite = np.isfinite(vals)
            v = vals[finite]
            row[f"{m}_median"] = float(np.median(v)) if v.size else math.nan
            row[f"{m}_p95"] = float(np.percentile(v, 95)) if v.size else math.nan
            row[f"{m}_worst"] = float(v.max()) if v.size else math.nan
            row[f"{m}_worst_point"] = (int(ok["point"].to_numpy()[finite][np.argmax(v)])
                                       if v.size else -2)
        out.append(row)
    return pd.DataFrame(out)


def sensitivity(frame: pd.DataFrame, min_samples: int = 10,
                quantities: Iterable[str] = QUANTITIES) -> pd.DataFrame:
    """Spearman rank correlation of each case's headline error
    (:func:`pam_gym.eval.cases.primary_metric`) with each drawn quantity.

    Over the ``ok`` sampled cases of each controller and experiment (at least
    ``min_samples``); of ``quantities`` (names of columns; default the rig's,
    :data:`pam_gym.quantities.QUANTITIES`), those that do not vary are left out. Columns:
    ``controller, experiment, quantity, rho``.
    """
    rows = []
    varied = [q for q in quantities if q in frame and frame[q].nunique() > 1]
    for (ctrl, exp), g in frame.groupby(["controller", "experiment"], sort=False):
        ok = g[(g["status"] == "ok") & (g["point"] != NOMINAL_POINT)]
        y = ok[primary_metric(exp)]
        if y.notna().sum() < min_samples:
            continue
        ry = y.rank()
        for q in varied:
            rho = float(ry.corr(ok[q].rank()))
            if math.isfinite(rho):
                rows.append({"controller": ctrl, "experiment": exp, "quantity": q,
                             "rho": rho})
    return pd.DataFrame(rows, columns=["controller", "experiment", "quantity", "rho"])
