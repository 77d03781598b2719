"""The evaluation harness: the paper's five experiments, scored as in Table 4.

::

    from pam_gym import eval
    frame = eval.evaluate(["pismc", "pid"], experiments=["step"], seeds=3)
    trace = eval.run_episode("pismc", "sine_1hz", seed=0)   # arrays for plots
    traces = eval.run_episodes("pismc", "step", seeds=range(8))  # 8 rigs, one vector env

- :mod:`pam_gym.eval.experiments`: the experiments and their scoring windows
- :mod:`pam_gym.eval.paper`: the paper's Table 4 and the literature figures, as data
- :mod:`pam_gym.eval.metrics`: the metrics, pure functions on arrays
- :mod:`pam_gym.eval.runner`: the loop (``run_episode`` -> ``Trace``; ``run_episodes``
  -> one Trace per rig)
- :mod:`pam_gym.eval.batched`: the batched engine (many rigs in one native vector env)
- :mod:`pam_gym.eval.rollout`: its compiled loop, for controllers with a compiled step
- :mod:`pam_gym.eval.suite`: every controller x experiment x seed (``run_suite``, ``evaluate``)
  and the scoring (``score``, ``summarize``)
- :mod:`pam_gym.eval.plots`: Figures 3-8; :mod:`pam_gym.eval.report`: tables, report.md, results.csv
- :mod:`pam_gym.eval.cli`: the ``pam-eval`` command
- :mod:`pam_gym.eval.calibration`: the position-noise calibration against Table 4
- :mod:`pam_gym.eval.robustness`: robustness studies (``run_study``; its docstring maps
  the modules: ``studies``, ``cases``, ``executors``, ``study_folder``, ``study_summary``,
  ``robustness_report``, ``robustness_plots``, ``robustness_cli``)
"""

from pam_gym.eval.experiments import EXPERIMENT_IDS, EXPERIMENTS, Experiment, get_experiment
from pam_gym.eval.paper import LITERATURE, TABLE4
from pam_gym.eval.runner import Trace, make_env, run_episode, run_episodes
from pam_gym.eval.suite import (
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
    "run_episodes",
    "run_suite",
    "score",
    "summarize",
]
