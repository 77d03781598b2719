"""PISMC at fidelity ``rig``, defaults, against the figures an independent implementation of
the same rig tier measured (docs/model.md, "The rig tier", reproduction table).

This is the independent check beside the Table 4 calibration regression (tests/test_eval.py):
nothing of the rig tier was fitted to these figures; they come from another implementation
of the same equations, so agreement says that both compute the same rig. Held as
``pam-eval --fidelity rig --controller pismc --seeds 3`` computes them (mean over seeds 0-2):
every max error, the step's steady-state error and the step's overshoot within 10 %, the
poly7_rest steady-state error within 35 %: that figure is the largest error of a
chattering loop in two 1 s windows at the sensor's noise floor, scatters with the seed
(0.0305 +- 0.0055 mm over twenty seeds) and is lowered by the guide friction holding the
payload at rest (0.037 mm without it); measured 0.029 mm against 0.039 mm, docs/model.md
says why.
"""

from __future__ import annotations

from pam_gym import eval as ev

#: (experiment, metric) -> the independent implementation's PISMC figure at rig defaults, mm.
INDEPENDENT_PISMC = {
    ("sine_0.5hz", "max_error_mm"): 0.63,
    ("sine_1hz", "max_error_mm"): 1.82,
    ("poly7", "max_error_mm"): 0.37,
    ("poly7_rest", "max_error_mm"): 0.36,
    ("poly7_rest", "ss_error_mm"): 0.039,
    ("step", "ss_error_mm"): 0.058,
    ("step", "overshoot_mm"): 0.75,
}
TOLERANCE = {key: 0.10 for key in INDEPENDENT_PISMC} | {("poly7_rest", "ss_error_mm"): 0.35}


def test_pismc_at_rig_defaults_reproduces_the_independent_implementations_figures():
    f = ev.evaluate(["pismc"], seeds=3, fidelity="rig", progress=False)
    assert (f["status"] == "ok").all(), f["error"].tolist()
    means = f.groupby("experiment").mean(numeric_only=True)
    off = {}
    for (exp, metric), expected in INDEPENDENT_PISMC.items():
        measured = float(means.loc[exp, metric])
        if abs(measured - expected) > TOLERANCE[(exp, metric)] * expected:
            off[(exp, metric)] = (round(measured, 4), expected)
    assert not off, f"outside the documented tolerance (measured, independent): {off}"
