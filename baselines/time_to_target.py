"""How long PPO takes to reach PISMC's held-out max error on the random references.

::

    python -m pam_gym.baselines.time_to_target --seed 0 --out runs/ttt0
    python -m pam_gym.baselines.time_to_target --seed 1 --out runs/ttt1 --max-wall-s 300
    pam-eval --controller ppo --model runs/ttt0          # the agent it trained

**The figure.** The held-out references are the ones ``pam-train`` evaluates on: the
training config's ``env_kwargs`` (reference family, plant, rig), env seeds
``HELD_OUT_SEED`` = 10000, 10001, ... (``--eval-episodes`` of them, default 16): the
reference, plant and rig that ``env.reset(seed=s)`` draws. Each is run as a rig of the
evaluation harness (:func:`pam_gym.eval.batched.run_jobs`, the engine of ``pam-eval``)
at the rig's 1 kHz, noise seed ``s``, and scored from the TRUE contraction with
pam-tune's tracking term (:func:`pam_gym.eval.tune_objective.trace_cost`,
docs/tuning.md): the largest ``|x - x_D|`` from 0.5 s on, except in the 0.5 s after a
jump of the reference (the ``steps`` kind jumps by up to 20 mm), where only overshoot
counts. Without that rule a step reference's max error is its jump, the same for every
controller. The figure of a controller is the MEAN over the references of each one's max
error (``--criterion mean``, default), as pam-train's ``max_error_mm``; the WORST
reference is logged too, and ``--criterion worst`` stops on it instead. A rig that fails
(the plant leaves its range, a non-finite command) costs 200 mm, pam-tune's figure for it.

**PISMC's figure** is computed first, the same way: ``controllers.make("pismc")``, the
paper's gains (Table 3), on the same rigs (``--target-mm`` replaces it by a number).

**Training.** PPO with an rl-zoo3 hyperparameter file (``--config``, default
``baselines/hyperparams/ppo_fast.yml``) on the native vector env, as ``pam-train`` builds
it (:func:`pam_gym.baselines.train.make_train_env`, the same model arguments). Every
``--eval-freq`` env steps (at the start of the next rollout: the policy after the last
gradient phase) the current policy is saved as a checkpoint
(``checkpoints/model_<n>_steps.zip`` with its statistics) and scored as ``pam-eval
--model`` scores it: the checkpoint is loaded through ``controllers.make("ppo",
model_path=...)`` and run through the harness on the held-out rigs. The RNG states of
torch, NumPy and ``random`` are restored after each evaluation, so the evaluations do not
change the training. Training stops at the first evaluation whose figure is at or below
PISMC's (reached), or at ``--max-wall-s`` seconds of wall time, or ``--max-steps`` env
steps (the config's ``n_timesteps`` by default; PPO ends the rollout it is in); the last
policy is then scored once more if it changed since it was last scored. The first
evaluation that counts is the first after training started.

**The clock** starts when ``learn`` starts: after PISMC's figure, after the envs and the
model are built, and after one evaluation of the untrained policy at 0 steps (which
compiles what the evaluations need; its row has wall time 0). The setup time is reported
apart. Wall times INCLUDE the evaluations; each row also gives the time without them,
and the time split into the rollouts (collecting env steps), PPO's gradient phase, the
evaluations, and the rest. The machine's load is the CPU that other processes used
meanwhile, in cores' worth, from ``/proc/stat`` (:class:`pam_gym.threads.IdleCores`,
what ``pam-bench`` reports).

**Written to** ``--out`` (a pam-train-style run folder: ``pam-eval --controller ppo
--model OUT`` scores its ``model.zip``):

=============================  ==========================================================
file                           content
=============================  ==========================================================
``time-to-target-run.json``    written first: marks the folder as this command's (``--force``)
``config.yml``                 the config, as pam-train copies it
``checkpoints/``               each evaluated policy, ``model_<n>_steps.zip`` and
                               ``model_vecnormalize_<n>_steps.pkl``
``model.zip``                  the last policy scored (the one that reached the target, if it
                               did), with ``vecnormalize.pkl``: its figures are the result's
``best_model.zip``             the evaluated policy with the lowest figure (with
                               ``best_vecnormalize.pkl``)
``model_card.json``            pam-train's card (algorithm, env, hyperparameters, seeds,
                               command, wall time, versions) plus ``time_to_target``
``time_to_target.csv``         one row per evaluation (:data:`CSV_COLUMNS`)
``time_to_target.json``        the result: figures, times, load, the printed line
``progress.csv``, ``log.txt``  SB3's training log
=============================  ==========================================================

``--out`` must be new or empty; ``--force`` replaces an earlier run of this command
there, and only that: a folder holding its marker and nothing this command does not
write, and never ``/``, the home folder, the current folder or one above it (pam-train's
rule). Exit status: 0 done (reached or not: the line says); 2 bad arguments, an unknown
or unusable config, a missing ``rl`` extra (one line, nothing written); 130 Ctrl-C (the
evaluated checkpoints stay in the folder).
"""

from __future__ import annotations

import csv
import json
import math
import os
import platform
import random
import shlex
import shutil
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pam_gym.baselines.config import HYPERPARAMS_DIR, ConfigError, TrainConfig, load_config
from pam_gym.baselines.files import (
    BEST_MODEL,
    BEST_VECNORMALIZE,
    CHECKPOINTS,
    CONFIG,
    FINAL_MODEL,
    MODEL_CARD,
    VECNORMALIZE,
    stats_path_for,
)
from pam_gym.cli_args import (
    ArgumentParser,
    check_writable_folder,
    fail,
    folder,
    int_at_least,
    interrupted,
    positive_float,
    seed,
)
from pam_gym.extras import MissingExtraError, require_extra

__all__ = ["CRITERIA", "CSV_COLUMNS", "DEFAULT_CONFIG", "MARKER", "Figures", "HeldOut",
           "Result", "held_out", "main", "pismc_figures", "run", "score_outcomes"]

PROG = "python -m pam_gym.baselines.time_to_target"
#: The default hyperparameter file (rl-zoo3 format), chosen for wall time.
DEFAULT_CONFIG = HYPERPARAMS_DIR / "ppo_fast.yml"
#: The file written first into ``--out``: the proof that ``--force`` may replace it.
MARKER = "time-to-target-run.json"
CSV_NAME = "time_to_target.csv"
RESULT_NAME = "time_to_target.json"
#: What this command writes into its folder: ``--force`` removes these, refuses anything else.
_ENTRIES = (MARKER, CONFIG, CHECKPOINTS, FINAL_MODEL, VECNORMALIZE, BEST_MODEL,
            BEST_VECNORMALIZE, MODEL_CARD, CSV_NAME, RESULT_NAME, "progress.csv", "log.txt")
#: ``--criterion``: the mean over the held-out references of each one's max error, or
#: the worst reference's.
CRITERIA: tuple[str, ...] = ("mean", "worst")
#: The columns of ``time_to_target.csv``: wall seconds since ``learn`` started (with and
#: without the evaluations), env steps, the figures (mm), the failed rigs, the time split
#: (s, cumulative) and the cores' worth of CPU other processes used since the last row.
CSV_COLUMNS: tuple[str, ...] = (
    "wall_s", "wall_without_eval_s", "env_steps", "max_error_mm", "worst_max_error_mm",
    "raw_max_error_mm", "failed", "rollout_s", "gradient_s", "eval_s", "others_cores")
DEFAULT_EVAL_EPISODES = 16
DEFAULT_EVAL_FREQ = 100_000
DEFAULT_MAX_WALL_S = 600.0
#: The most held-out references (pam-train's bound on ``--eval-episodes``).
MAX_EVAL_EPISODES = 1000


# --- the held-out figure ---------------------------------------------------------------
@dataclass(frozen=True)
class HeldOut:
    """The held-out references as rigs of the harness, with what scoring them needs.

    :param seeds: the env seeds they were drawn with (``HELD_OUT_SEED``, ...), also each
        rig's noise seed
    :param rigs: the rigs (:class:`pam_gym.eval.batched.Rig`), each a random reference as
        an experiment ``heldout_<seed>`` scored from 0.5 s on
    :param jumps: per rig, the reference's jumps ``((t s, sign), ...)``
    :param rests: per rig, its steady-state windows ``((start s, end s), ...)``
    """

    seeds: tuple[int, ...]
    rigs: tuple[Any, ...]
    jumps: tuple[tuple[tuple[float, float], ...], ...]
    rests: tuple[tuple[tuple[float, float], ...], ...]

    @property
    def kinds(self) -> tuple[str, ...]:
        """Each reference's kind (``random_sine``, ``random_moves``, ...)."""
        return tuple(r.experiment.title for r in self.rigs)


def held_out(env_kwargs: dict[str, Any], n_references: int) -> HeldOut:
    """The first ``n_references`` held-out references of pam-train's evaluation: what
    ``gym.make("PAM-Track-v0", **env_kwargs).reset(seed=HELD_OUT_SEED + i)`` draws
    (reference, plant, rig), as harness rigs with noise seed ``HELD_OUT_SEED + i``.

    :raises ValueError: ``n_references`` not an integer from 1 to :data:`MAX_EVAL_EPISODES`.
    """
    import gymnasium as gym

    from pam_gym.baselines.train import HELD_OUT_SEED
    from pam_gym.eval.batched import Rig
    from pam_gym.eval.experiments import Experiment
    from pam_gym.eval.tune_objective import WARMUP_S, jumps_and_rests
    from pam_gym.registration import ENV_ID

    n = _count("eval_episodes", n_references, MAX_EVAL_EPISODES)
    env = gym.make(ENV_ID, disable_env_checker=True, **env_kwargs)
    rigs, jumps, rests = [], [], []
    try:
        for s in range(HELD_OUT_SEED, HELD_OUT_SEED + n):
            env.reset(seed=s)
            base = env.unwrapped
            ref = base.reference
            exp = Experiment(f"heldout_{s}", ref, ref.name, 0, ref.duration_s,  # type: ignore[arg-type]
                             WARMUP_S)
            rigs.append(Rig(exp, s, base.params, base.lab))
            j, r = jumps_and_rests(ref)
            jumps.append(j)
            rests.append(r)
    finally:
        env.close()
    return HeldOut(tuple(range(HELD_OUT_SEED, HELD_OUT_SEED + n)), tuple(rigs), tuple(jumps),
                   tuple(rests))


@dataclass(frozen=True)
class Figures:
    """A controller's held-out figures, mm.

    :param per_reference: each reference's max error (pam-tune's tracking term; a failed
        rig 200 mm)
    :param raw_per_reference: each one's plain max ``|x - x_D|`` from 0.5 s on, jumps
        included (pam-eval's formula for a max error): for comparison only
    :param failed: rigs whose episode failed
    """

    per_reference: tuple[float, ...]
    raw_per_reference: tuple[float, ...]
    failed: int = 0

    @property
    def mean_mm(self) -> float:
        """Mean over the references of each one's max error, mm."""
        return float(np.mean(self.per_reference))

    @property
    def worst_mm(self) -> float:
        """The worst reference's max error, mm."""
        return float(np.max(self.per_reference))

    @property
    def raw_mean_mm(self) -> float:
        """Mean of the plain max errors (jumps included), mm."""
        return float(np.mean(self.raw_per_reference))

    def figure(self, criterion: str) -> float:
        """The figure ``--criterion`` compares: :attr:`mean_mm` or :attr:`worst_mm`."""
        return self.mean_mm if criterion == "mean" else self.worst_mm

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready: the figures, rounded to 1 um."""
        return {"mean_max_error_mm": round(self.mean_mm, 4),
                "worst_max_error_mm": round(self.worst_mm, 4),
                "raw_mean_max_error_mm": round(self.raw_mean_mm, 4), "failed": self.failed,
                "per_reference_mm": [round(v, 4) for v in self.per_reference]}


def score_outcomes(outcomes: Sequence[Any], held: HeldOut) -> Figures:
    """The figures of one controller's outcomes on the held-out rigs (module docs).

    :param outcomes: per rig, its :class:`~pam_gym.eval.runner.Trace` or the exception
        its episode ended with (:func:`pam_gym.eval.batched.run_jobs`' outcomes)
    """
    from pam_gym.eval import metrics
    from pam_gym.eval.tune_objective import FAILED_RIG_MM, WARMUP_S, trace_cost

    per, raw, failed = [], [], 0
    for outcome, jumps, rests in zip(outcomes, held.jumps, held.rests, strict=True):
        if isinstance(outcome, BaseException) or outcome is None:
            failed += 1
            per.append(FAILED_RIG_MM)
            raw.append(FAILED_RIG_MM)
            continue
        cost = trace_cost(outcome.t, outcome.x, outcome.x_ref, outcome.voltage, jumps, rests)
        err = metrics.max_error_mm(outcome.t, outcome.error, WARMUP_S)
        if not (math.isfinite(cost.tracking_mm) and math.isfinite(err)):
            failed += 1
            per.append(FAILED_RIG_MM)
            raw.append(FAILED_RIG_MM)
            continue
        per.append(cost.tracking_mm)
        raw.append(err)
    return Figures(tuple(per), tuple(raw), failed)


def _score(controller: str, held: HeldOut, overrides: dict[str, Any] | None = None) -> Figures:
    """Run a registered controller on the held-out rigs at 1 kHz and score it."""
    from pam_gym.eval.batched import Job, run_jobs

    outcomes = run_jobs([Job(controller, held.rigs, overrides)], control_hz=1000.0)[0]
    return score_outcomes(outcomes, held)


def pismc_figures(held: HeldOut) -> Figures:
    """PISMC at the paper's gains (``controllers.make("pismc")``) on the held-out rigs."""
    return _score("pismc", held)


# --- arguments --------------------------------------------------------------------------
def _count(name: str, value: Any, maximum: int | None = None) -> int:
    """An integer >= 1 (and <= maximum), else a ValueError naming it."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1 or (
            maximum is not None and value > maximum):
        top = f" to {maximum}" if maximum is not None else ""
        raise ValueError(f"{name} = {value!r} must be an integer from 1{top}")
    return int(value)


def _positive(name: str, value: Any) -> float:
    """A finite number > 0, else a ValueError naming it."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) or not (
            math.isfinite(value) and value > 0):
        raise ValueError(f"{name} = {value!r} must be a finite number > 0")
    return float(value)


def _check_out(out: Path, force: bool) -> None:
    """Refuse an ``--out`` this command may not write into (nothing is touched).

    :raises ConfigError: not a folder; not empty without ``force``; with ``force`` a
        folder pam-train never replaces (``/``, home, the current folder or one above
        it), one without this command's marker, or one holding files it does not write.
    """
    from pam_gym.baselines.train import _never_replaced

    shown = repr(str(out))
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {shown} exists and is not a directory; pass a new or "
                          "empty folder")
    if force:
        why = _never_replaced(out)
        if why:
            raise ConfigError(f"--out {shown} --force: never replaced: {why}; pass the run "
                              "folder itself, e.g. --out runs/ttt0")
    if not (out.is_dir() and any(out.iterdir())):
        return
    if not force:
        raise ConfigError(f"--out {shown} exists and is not empty; pass --force to replace "
                          "an earlier run of this command there, or choose another folder")
    foreign = sorted(p.name for p in out.iterdir() if p.name not in _ENTRIES)
    if foreign:
        raise ConfigError(f"--out {shown} holds {', '.join(foreign[:3])}"
                          f"{', ...' if len(foreign) > 3 else ''}, which this command did "
                          "not write; --force replaces only its own earlier run: choose "
                          "another folder")
    marker = out / MARKER
    try:
        ours = (not marker.is_symlink() and marker.is_file() and json.loads(
            marker.read_text(encoding="utf-8")).get("written_by") == PROG)
    except (OSError, ValueError, AttributeError):
        ours = False
    if not ours:
        raise ConfigError(f"--out {shown} --force: the folder holds no {MARKER} of this "
                          "command; --force replaces only its own earlier run: choose "
                          "another folder")


def _load(config: str | Path | None) -> TrainConfig:
    """The PPO config, checked before anything is written: every constructor argument
    must be one of PPO's (a SAC or TD3 file is refused here, not after the folder is
    written). :raises ConfigError: naming the file and the keys."""
    import inspect

    from stable_baselines3 import PPO

    cfg = load_config("ppo", DEFAULT_CONFIG if config is None else config)
    known = set(inspect.signature(PPO.__init__).parameters) - {"self", "policy", "env"}
    unknown = sorted(set(cfg.algo_kwargs) - known)
    if unknown or cfg.noise is not None:
        keys = unknown or ["noise_type"]
        raise ConfigError(f"{cfg.path}: {', '.join(keys)} {'is' if len(keys) == 1 else 'are'}"
                          " not PPO hyperparameters; pass a PPO config in rl-zoo3 format, "
                          f"e.g. {DEFAULT_CONFIG}")
    return cfg


# --- timing ---------------------------------------------------------------------------
@dataclass
class _Clock:
    """Where the wall time since ``learn`` started goes, s."""

    t0: float = 0.0
    rollout_s: float = 0.0
    gradient_s: float = 0.0
    eval_s: float = 0.0
    _rollout_start: float | None = None
    _eval_in_rollout: float = 0.0
    _last_rollout_end: float | None = None

    def wall(self) -> float:
        return time.perf_counter() - self.t0

    def rollout_started(self) -> None:
        now = time.perf_counter()
        if self._last_rollout_end is not None:
            self.gradient_s += now - self._last_rollout_end
            self._last_rollout_end = None
        self._rollout_start = now
        self._eval_in_rollout = 0.0

    def rollout_ended(self) -> None:
        now = time.perf_counter()
        if self._rollout_start is not None:
            self.rollout_s += now - self._rollout_start - self._eval_in_rollout
            self._rollout_start = None
        self._last_rollout_end = now

    def evaluated(self, seconds: float) -> None:
        self.eval_s += seconds
        if self._rollout_start is not None:
            self._eval_in_rollout += seconds

    def training_ended(self) -> None:
        if self._rollout_start is not None:  # stopped inside a rollout
            self.rollout_ended()
            self._last_rollout_end = None
        elif self._last_rollout_end is not None:  # the last gradient phase
            self.gradient_s += time.perf_counter() - self._last_rollout_end
            self._last_rollout_end = None


# --- the run ----------------------------------------------------------------------------
@dataclass
class Result:
    """What a run found (``time_to_target.json`` holds it, :meth:`as_dict`).

    :param reached: the agent's figure came at or below the target
    :param stop: ``reached``, ``wall cap`` or ``step cap``
    :param wall_s: wall time from the start of ``learn`` to the end of the last
        evaluation, s (evaluations included)
    :param eval_s, rollout_s, gradient_s: parts of it, s
    :param setup_s: before the clock: PISMC's figure, building envs and model, the
        evaluation at 0 steps, s
    :param env_steps: env steps the last scored policy was trained for (``model.zip``)
    :param target_mm: the figure to reach (PISMC's, or ``--target-mm``)
    :param pismc: PISMC's figures (None with ``--target-mm``)
    :param agent: the agent's figures at the stop (reached: the evaluation that reached)
    :param best: the evaluated policy with the lowest figure: ``(env steps, figures)``
    :param others_cores: cores' worth of CPU other processes used from the start of
        ``learn`` to the end (None where ``/proc/stat`` cannot be read)
    :param cores: cores this process may run on
    :param rows: the CSV rows
    :param evaluations: every evaluated policy's figures, by env steps (0: untrained)
    :param line: the printed result line
    """

    reached: bool
    stop: str
    wall_s: float
    eval_s: float
    rollout_s: float
    gradient_s: float
    setup_s: float
    env_steps: int
    criterion: str
    target_mm: float
    pismc: Figures | None
    agent: Figures
    best: tuple[int, Figures]
    others_cores: float | None
    cores: int
    out: str
    settings: dict[str, Any] = field(default_factory=dict)
    rows: list[dict[str, Any]] = field(default_factory=list)
    evaluations: dict[int, Figures] = field(default_factory=dict)
    line: str = ""

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready (rows left out: they are the CSV)."""
        return {
            "reached": self.reached, "stop": self.stop, "criterion": self.criterion,
            "target_mm": round(self.target_mm, 4),
            "target": "pismc" if self.pismc is not None else "--target-mm",
            "wall_s": round(self.wall_s, 2),
            "wall_without_eval_s": round(self.wall_s - self.eval_s, 2),
            "rollout_s": round(self.rollout_s, 2), "gradient_s": round(self.gradient_s, 2),
            "eval_s": round(self.eval_s, 2),
            "other_s": round(self.wall_s - self.rollout_s - self.gradient_s - self.eval_s, 2),
            "setup_s": round(self.setup_s, 2), "env_steps": self.env_steps,
            "pismc": None if self.pismc is None else self.pismc.as_dict(),
            "agent": self.agent.as_dict(),
            "best": {"env_steps": self.best[0], **self.best[1].as_dict()},
            "others_cores": None if self.others_cores is None else round(self.others_cores, 2),
            "cores": self.cores, "out": self.out, **self.settings, "line": self.line,
        }


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=CSV_COLUMNS)
        w.writeheader()
        w.writerows(rows)


def run(out: str | Path, *, config: str | Path | None = None, seed: int = 0,
        eval_freq: int = DEFAULT_EVAL_FREQ, eval_episodes: int = DEFAULT_EVAL_EPISODES,
        max_wall_s: float = DEFAULT_MAX_WALL_S, max_steps: int | None = None,
        criterion: str = "mean", target_mm: float | None = None, force: bool = False,
        command: str | None = None,
        report: Callable[[str], None] | None = None) -> Result:
    """Train PPO until its held-out figure reaches PISMC's, or a cap (module docs).

    :param out: the run folder (new or empty; ``force``: an earlier run of this command).
    :param config: rl-zoo3 PPO hyperparameter file (default :data:`DEFAULT_CONFIG`).
    :param seed: seeds torch, NumPy, PPO and the training envs (``seed .. seed + n_envs -
        1``, below the held-out 10000).
    :param eval_freq: evaluate every this many env steps, >= 1.
    :param eval_episodes: held-out references, 1 to 1000.
    :param max_wall_s: stop after this many wall seconds of training (evaluations
        included), > 0.
    :param max_steps: stop after this many env steps, >= 1 (default: the config's
        ``n_timesteps``).
    :param criterion: ``mean`` or ``worst`` (:data:`CRITERIA`).
    :param target_mm: the figure to reach, mm, > 0 (default: PISMC's).
    :param report: called with a line per evaluation (progress); None: silent.
    :raises ValueError: a bad argument (a :class:`ConfigError` for the config or the
        folder), before anything is written.
    :raises MissingExtraError: the ``rl`` extra is missing.
    """
    out = Path(out)
    if not str(out).strip():
        raise ConfigError(f"--out {str(out)!r} is an empty folder name; pass a folder, e.g. "
                          "runs/ttt0")
    from pam_gym.inputs import check_seed

    seed = check_seed(seed, "seed")
    if seed is None:
        raise ValueError("seed = None; pass an integer in [0, 2**63), e.g. seed=0")
    eval_freq = _count("eval_freq", eval_freq)
    eval_episodes = _count("eval_episodes", eval_episodes, MAX_EVAL_EPISODES)
    max_wall_s = _positive("max_wall_s", max_wall_s)
    if criterion not in CRITERIA:
        raise ValueError(f"criterion = {criterion!r}; choose one of {', '.join(CRITERIA)}")
    if target_mm is not None:
        target_mm = _positive("target_mm", target_mm)
    _check_out(out, force)
    require_extra("rl", PROG)
    cfg = _load(config)
    total = cfg.n_timesteps if max_steps is None else _count("max_steps", max_steps)
    from pam_gym.baselines.train import HELD_OUT_SEED

    if seed + cfg.n_envs > HELD_OUT_SEED:
        raise ConfigError(f"seed = {seed} must lie in [0, {HELD_OUT_SEED - cfg.n_envs}] so "
                          f"the training envs' seeds (seed .. seed + {cfg.n_envs - 1}) stay "
                          f"below the held-out {HELD_OUT_SEED}")
    try:
        check_writable_folder(out)
    except ValueError as err:
        raise ConfigError(str(err)) from None
    say = report or (lambda line: None)
    command = command or (f"{PROG} --seed {seed} --out {out}"
                          + (f" --config {config}" if config is not None else ""))
    (out / MARKER).write_text(json.dumps({"written_by": PROG, "command": command},
                                         indent=2) + "\n")
    for entry in _ENTRIES[1:]:  # --force: the earlier run's files, nothing else
        path = out / entry
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        elif path.exists() or path.is_symlink():
            path.unlink()
    (out / CONFIG).write_text(Path(cfg.path).read_text())
    return _train(out, cfg, seed, eval_freq, eval_episodes, max_wall_s, total, criterion,
                  target_mm, command, say)


def _train(out: Path, cfg: TrainConfig, seed: int, eval_freq: int, eval_episodes: int,
           max_wall_s: float, total: int, criterion: str, target_mm: float | None,
           command: str, say: Callable[[str], None]) -> Result:
    """The run after its arguments and folder are checked (see :func:`run`)."""
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.logger import Logger, make_output_format

    from pam_gym.baselines.config import algo_arguments
    from pam_gym.baselines.train import ENV_ID, _versions, make_train_env
    from pam_gym.baselines.vec_env import pin_torch_threads
    from pam_gym.threads import IdleCores

    setup_start = time.perf_counter()
    held = held_out(cfg.env_kwargs, eval_episodes)
    pismc = pismc_figures(held) if target_mm is None else None
    target = pismc.figure(criterion) if pismc is not None else float(target_mm)
    if pismc is not None:
        say(f"PISMC (paper gains) on {eval_episodes} held-out references: max error "
            f"{pismc.mean_mm:.3f} mm mean, {pismc.worst_mm:.3f} mm worst; target "
            f"{target:.3f} mm ({criterion})")
    pin_torch_threads(1)
    env = make_train_env(cfg, seed, "native")
    model = PPO(cfg.policy, env, seed=seed, device="cpu", verbose=0,
                **algo_arguments(cfg, int(np.prod(env.action_space.shape))))
    model.set_logger(Logger(str(out), [make_output_format(f, str(out)) for f in ("csv", "log")]))
    clock = _Clock()
    idle = IdleCores()
    rows: list[dict[str, Any]] = []
    scored: dict[int, Figures] = {}
    state: dict[str, Any] = {"reached": False, "stop": "step cap", "sample": None,
                             "trained": False, "last": 0}

    def checkpoint() -> Path:
        path = out / CHECKPOINTS / f"model_{model.num_timesteps}_steps.zip"
        path.parent.mkdir(exist_ok=True)
        model.save(path)
        norm = model.get_vec_normalize_env()
        if norm is not None:
            norm.save(str(stats_path_for(path)))
        return path

    def evaluate(timed: bool) -> Figures:
        """Score the current policy as pam-eval would; one CSV row."""
        start = time.perf_counter()
        # SB3 seeds the legacy global NumPy generator (set_random_seed); loading the
        # checkpoint draws from torch's for the initial weights it then replaces
        rng = (torch.get_rng_state(), np.random.get_state(),  # noqa: NPY002
               random.getstate())
        try:
            path = checkpoint()
            figures = _score("ppo", held, {"model_path": str(path)})
        finally:
            torch.set_rng_state(rng[0])
            np.random.set_state(rng[1])  # noqa: NPY002
            random.setstate(rng[2])
        seconds = time.perf_counter() - start
        if timed:
            clock.evaluated(seconds)
        sample = idle.sample()
        others = (IdleCores.between(state["sample"], sample)
                  if state["sample"] is not None and sample is not None else None)
        state["sample"] = sample
        scored[int(model.num_timesteps)] = figures
        state.update(last=int(model.num_timesteps), trained=False)
        wall = clock.wall() if timed else 0.0
        rows.append({
            "wall_s": f"{wall:.2f}", "wall_without_eval_s": f"{wall - clock.eval_s:.2f}"
            if timed else "0.00", "env_steps": int(model.num_timesteps),
            "max_error_mm": f"{figures.mean_mm:.4f}",
            "worst_max_error_mm": f"{figures.worst_mm:.4f}",
            "raw_max_error_mm": f"{figures.raw_mean_mm:.4f}", "failed": figures.failed,
            "rollout_s": f"{clock.rollout_s:.2f}", "gradient_s": f"{clock.gradient_s:.2f}",
            "eval_s": f"{clock.eval_s:.2f}",
            "others_cores": "" if others is None else f"{others:.2f}"})
        _write_csv(out / CSV_NAME, rows)
        say(f"{wall:7.1f} s {int(model.num_timesteps):>9} steps: max error "
            f"{figures.mean_mm:.3f} mm mean, {figures.worst_mm:.3f} worst (target "
            f"{target:.3f}, {criterion})")
        return figures

    class StopRule(BaseCallback):
        """Evaluates the policy at the start of a rollout once ``eval_freq`` more env
        steps are done (the policy after the last gradient phase); stops at the target
        (before the rollout's first step is used) or at the wall cap."""

        def __init__(self) -> None:
            super().__init__()
            self.next_at = eval_freq
            self.stop_now = False

        def _on_rollout_start(self) -> None:
            clock.rollout_started()
            if self.num_timesteps >= self.next_at:
                while self.next_at <= self.num_timesteps:
                    self.next_at += eval_freq
                if evaluate(True).figure(criterion) <= target:
                    state.update(reached=True, stop="reached")
                    self.stop_now = True

        def _on_rollout_end(self) -> None:
            clock.rollout_ended()
            state["trained"] = True  # a gradient phase follows

        def _on_step(self) -> bool:
            if self.stop_now:
                return False
            if clock.wall() >= max_wall_s:
                state["stop"] = "wall cap"
                return False
            return True

        def _on_training_end(self) -> None:
            clock.training_ended()

    evaluate(False)  # the untrained policy, before the clock: compiles the evaluation
    setup_s = time.perf_counter() - setup_start
    start_sample = idle.sample()
    state["sample"] = start_sample
    clock.t0 = time.perf_counter()
    try:
        model.learn(total_timesteps=total, callback=StopRule(), progress_bar=False)
        if state["trained"]:  # the policy changed since it was last scored: score it
            state["reached"] = evaluate(True).figure(criterion) <= target
    finally:
        env.close()
    wall = clock.wall()
    end_sample = idle.sample()
    others = (IdleCores.between(start_sample, end_sample)
              if start_sample is not None and end_sample is not None else None)
    # model.zip is the last policy scored (the one that reached the target, if it did)
    last = out / CHECKPOINTS / f"model_{state['last']}_steps.zip"
    shutil.copyfile(last, out / FINAL_MODEL)
    if stats_path_for(last).is_file():
        shutil.copyfile(stats_path_for(last), out / VECNORMALIZE)
    best_at = min(scored, key=lambda n: (scored[n].figure(criterion), n))
    best_zip = out / CHECKPOINTS / f"model_{best_at}_steps.zip"
    shutil.copyfile(best_zip, out / BEST_MODEL)
    if stats_path_for(best_zip).is_file():
        shutil.copyfile(stats_path_for(best_zip), out / BEST_VECNORMALIZE)
    steps = int(state["last"])
    agent = scored[steps]
    result = Result(
        reached=bool(state["reached"]), stop=state["stop"], wall_s=wall,
        eval_s=clock.eval_s, rollout_s=clock.rollout_s, gradient_s=clock.gradient_s,
        setup_s=setup_s, env_steps=steps, criterion=criterion, target_mm=target,
        pismc=pismc, agent=agent, best=(best_at, scored[best_at]), others_cores=others,
        cores=len(idle.cores), out=str(out),
        settings={"seed": seed, "config": str(cfg.path), "n_envs": cfg.n_envs,
                  "eval_freq": eval_freq, "eval_episodes": eval_episodes,
                  "held_out_env_seeds": list(held.seeds),
                  "held_out_kinds": list(held.kinds), "max_wall_s": max_wall_s,
                  "max_steps": total, "command": command},
        rows=rows, evaluations=dict(scored))
    result.line = _line(result)
    card = {
        "algorithm": "PPO", "env_id": ENV_ID, "env_kwargs": cfg.env_kwargs,
        "policy_hz": cfg.policy_hz, "hyperparameters": cfg.raw, "config_file": cfg.path,
        "normalize": cfg.normalize, "timesteps": total, "seed": seed, "n_envs": cfg.n_envs,
        "vec_env": "native", "training_env_seeds": list(range(seed, seed + cfg.n_envs)),
        "held_out_env_seeds": list(held.seeds), "command": command,
        "machine": {"cpus": os.cpu_count(), "torch_threads": torch.get_num_threads(),
                    "platform": platform.platform()},
        "versions": _versions(), "status": "done", "timesteps_done": steps,
        "wall_clock_s": round(wall, 1), "time_to_target": result.as_dict(),
    }
    (out / MODEL_CARD).write_text(json.dumps(card, indent=2, default=str) + "\n")
    (out / RESULT_NAME).write_text(json.dumps(result.as_dict(), indent=2) + "\n")
    return result


def _line(r: Result) -> str:
    """The printed result line."""
    head = "REACHED" if r.reached else "NOT REACHED"
    who = "PISMC's" if r.pismc is not None else "the target"
    load = ("unknown" if r.others_cores is None
            else f"{r.others_cores:.2f} of {r.cores} cores")
    return (f"time_to_target: {head} ({r.stop}) after {r.wall_s:.1f} s wall "
            f"({r.wall_s - r.eval_s:.1f} s without the {r.eval_s:.1f} s of evaluations; "
            f"rollouts {r.rollout_s:.1f} s, gradient {r.gradient_s:.1f} s), "
            f"{r.env_steps} env steps: PPO max error {r.agent.mean_mm:.3f} mm mean, "
            f"{r.agent.worst_mm:.3f} mm worst over {len(r.agent.per_reference)} held-out "
            f"references; {who} {r.criterion} {r.target_mm:.3f} mm"
            + (f" (PISMC {r.pismc.mean_mm:.3f} mean, {r.pismc.worst_mm:.3f} worst)"
               if r.pismc is not None else "")
            + f"; other processes used {load} meanwhile; seed {r.settings.get('seed')}; "
            f"agent in {r.out}")


# --- command line -------------------------------------------------------------------------
def _parser() -> ArgumentParser:
    p = ArgumentParser(prog=PROG, description="Train PPO until its held-out max error on "
                       "the random references reaches PISMC's; log the time it takes.")
    p.add_argument("--out", required=True, type=folder, metavar="DIR",
                   help="run folder (new or empty; a pam-train-style run folder)")
    p.add_argument("--force", action="store_true",
                   help="replace an earlier run of this command in --out (nothing else)")
    p.add_argument("--config", default=None, metavar="YAML",
                   help="PPO hyperparameters in rl-zoo3 format (default "
                   "baselines/hyperparams/ppo_fast.yml)")
    p.add_argument("--seed", type=seed, default=0, metavar="S",
                   help="seeds torch, numpy, PPO and the training envs (default 0)")
    p.add_argument("--eval-freq", type=int_at_least(1), default=DEFAULT_EVAL_FREQ,
                   metavar="N", help="evaluate every N env steps (default "
                   f"{DEFAULT_EVAL_FREQ})")
    p.add_argument("--eval-episodes", type=int_at_least(1, MAX_EVAL_EPISODES),
                   default=DEFAULT_EVAL_EPISODES, metavar="K",
                   help=f"held-out references, 1 to {MAX_EVAL_EPISODES} (default "
                   f"{DEFAULT_EVAL_EPISODES}: env seeds 10000-10015)")
    p.add_argument("--max-wall-s", type=positive_float, default=DEFAULT_MAX_WALL_S,
                   metavar="S", help="stop after S wall seconds of training, evaluations "
                   f"included (default {DEFAULT_MAX_WALL_S:g})")
    p.add_argument("--max-steps", type=int_at_least(1), default=None, metavar="N",
                   help="stop after N env steps (default: n_timesteps of the config)")
    p.add_argument("--criterion", choices=CRITERIA, default="mean",
                   help="mean (default): the mean over the references of each one's max "
                   "error; worst: the worst reference's")
    p.add_argument("--target-mm", type=positive_float, default=None, metavar="MM",
                   help="stop at this figure instead of PISMC's")
    p.add_argument("--quiet", action="store_true", help="no line per evaluation")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """The command's entry point; returns the exit status (module docs)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = _parser().parse_args(argv)

    def say(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    try:
        result = run(args.out, config=args.config, seed=args.seed, eval_freq=args.eval_freq,
                     eval_episodes=args.eval_episodes, max_wall_s=args.max_wall_s,
                     max_steps=args.max_steps, criterion=args.criterion,
                     target_mm=args.target_mm, force=args.force,
                     command=shlex.join([PROG, *argv]), report=None if args.quiet else say)
    except (ValueError, TypeError, MissingExtraError) as err:
        fail(PROG, err)
    except KeyboardInterrupt:
        return interrupted(PROG, f"the evaluated checkpoints are in {args.out}/{CHECKPOINTS}")
    print(result.line)
    return 0


if __name__ == "__main__":
    sys.exit(main())
