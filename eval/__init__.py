"""The evaluation harness: the paper's five experiments, scored as in Table 4.

::

    import eval
    frame = eval.evaluate(["pismc", "pid"], experiments=["step"], seeds=3)
    trace = eval.run_episode("pismc", "sine_1hz", seed=0)   # arrays for plots

- :mod:`eval.experiments`: the experiments and their scoring windows (MODEL.md 5)
- :mod:`eval.paper`: the paper's Table 4 and the literature figures, as data
- :mod:`eval.metrics`: the metrics, pure functions on arrays
- :mod:`eval.runner`: the loop (``run_episode`` -> ``Trace``)
- :mod:`eval.suite`: every controller x experiment x seed (``run_suite``, ``evaluate``)
  and the scoring (``score``, ``summarize``)
- :mod:`eval.plots`: Figures 3-8; :mod:`eval.report`: tables, report.md, results.csv
- :mod:`eval.cli`: the ``pam-eval`` command
"""

from eval.experiments import EXPERIMENT_IDS, EXPERIMENTS, Experiment, get_experiment
from eval.paper import LITERATURE, TABLE4
from eval.runner import Trace, make_env, run_episode
from eval.suite import (
    COLUMNS,
    METRIC_COLUMNS,
    SuiteResult,
    evaluate,
    run_suite,
    score,
    summarize,
)

__all__ = [
    "COLUMNS",
    "EXPERIMENTS",
    "EXPERIMENT_IDS",
    "Experiment",
    "LITERATURE",
    "METRIC_COLUMNS",
    "SuiteResult",
    "TABLE4",
    "Trace",
    "evaluate",
    "get_experiment",
    "make_env",
    "run_episode",
    "run_suite",
    "score",
    "summarize",
]
