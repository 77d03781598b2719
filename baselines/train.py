"""``pam-train``: train a PPO, SAC or TD3 agent on ``PAM-Track-v0`` or ``PAM-Joint-v0``
(random references).

::

    pam-train --algo sac --timesteps 200000 --seed 0 --out runs/sac0
    pam-train --algo ppo --out runs/ppo0 --tensorboard --eval-freq 50000
    pam-train --algo td3 --config my_td3.yml --out runs/td3x --force
    pam-train --algo ppo --seeds 0-4 --out runs/ppo           # runs/ppo/seed_0 .. seed_4
    pam-train --algo ppo --n-envs 64 --config ppo64.yml --out runs/ppo64
    pam-train --algo ppo --config baselines/hyperparams/ppo_joint.yml --seeds 0-4 \
        --out runs/ppo_joint                                # the antagonistic joint

The hyperparameters come from ``baselines/hyperparams/<algo>.yml`` (rl-zoo3 format,
:mod:`pam_gym.baselines.config`) or ``--config``. The agent trains on the ``random`` reference
family only, never on the five evaluation experiments; every ``--eval-freq`` steps it is
scored deterministically on a fixed set of HELD-OUT random references (env seeds
10000, 10001, ..., disjoint from the training envs' seeds ``seed .. seed + n_envs - 1``).

The env is the config's top-level key (:mod:`pam_gym.baselines.config`): a file keyed
``PAM-Joint-v0`` (``baselines/hyperparams/ppo_joint.yml``, ``sac_joint.yml``) trains an
agent acting on both valves of the antagonistic joint, on its random references, through
:class:`pam_gym.baselines.vec_env.NativeJointVecEnv` (``--vec-env dummy``: a
``DummyVecEnv`` of scalar ``PAM-Joint-v0`` envs, the same trajectories bit for bit). Its
held-out references are the joint's random ones at the same env seeds; its
``evaluations.csv`` gives the error in mm of cable at the pulley (``r |theta -
theta_D|``) and also in degrees (``mean_abs_error_deg``, ``max_error_deg``); its model
card records ``env_id: PAM-Joint-v0`` and its family (``ppo_joint``, ``sac_joint``).
PAM-Track-v0's own options (the error integral, the residual ``env_wrapper``, the rig
fidelity) are refused for it (:mod:`pam_gym.baselines.train_envs`).

A config whose ``env_wrapper`` is the residual on PISMC (``baselines/hyperparams/
pismc_ppo.yml``, :mod:`pam_gym.baselines.residual`) trains the ``pismc+ppo`` family:
its envs are :class:`pam_gym.baselines.vec_env.ResidualVecEnv` (``--vec-env dummy``: a
``DummyVecEnv`` of :class:`pam_gym.baselines.residual.PISMCResidual` envs, the same
numbers), its held-out scores come from the same wrapper, and its model card records
``family`` and ``residual`` (bound, base controller and gains, policy rate, error
integral), from which ``controllers.make("pismc+ppo", model_path=RUN)`` rebuilds it.

The training envs are :class:`pam_gym.baselines.vec_env.NativeVecEnv` (the native vector
env as an SB3 ``VecEnv``, in a ``VecMonitor``): one compiled step for all ``n_envs``
envs. ``--vec-env dummy`` trains on SB3's ``DummyVecEnv`` of scalar envs (each in a
``Monitor``) instead; both give the same trajectories bit for bit,
so the same seed trains the same weights on either (only the logged episode returns
differ, in the last digits: ``VecMonitor`` sums the float32 rewards SB3 passes on,
``Monitor`` the env's float64 ones). ``--n-envs N`` overrides the config's ``n_envs``
(PPO's rollout is ``n_steps * n_envs`` env steps: scale ``n_steps`` to keep it).

``--seeds 0-4`` (a range, a list ``0,3,7``, or both ``0-2,5``) trains one run per seed,
one after another, into ``--out/seed_<s>``; every seed folder is checked before the
first run starts, each under the rules below, and nothing else in ``--out`` is touched.

Written to ``--out``:

======================  ==============================================================
file                    content
======================  ==============================================================
``pam-train-run.json``  written first: marks the folder as a pam-train run (the
                        algorithm and the command), so that ``--force`` may replace it
``model.zip``           the final model (SB3 ``save``)
``vecnormalize.pkl``    its observation statistics, if the config normalises
``best_model.zip``      the model with the best held-out return (and
                        ``best_vecnormalize.pkl``)
``model_card.json``     algorithm, hyperparameters, seeds, command, wall time, scores
``evaluations.csv``     held-out evaluation: timesteps, wall_s, mean_return,
                        mean_abs_error_mm, max_error_mm (the joint's: then
                        mean_abs_error_deg, max_error_deg)
``progress.csv``        SB3's training log (``log.txt`` the same as text)
``checkpoints/``        ``model_<n>_steps.zip`` every ``--checkpoint-freq`` steps (with
                        ``model_vecnormalize_<n>_steps.pkl``); on Ctrl-C
                        ``model_interrupted_<n>_steps.zip`` (with
                        ``model_interrupted_vecnormalize_<n>_steps.pkl``)
``tensorboard/``        with ``--tensorboard``
======================  ==============================================================

Every model zip here scores with ``pam-eval --controller <algo> --model <zip or run
folder>`` (the names are :mod:`pam_gym.baselines.files`'s, which finds the statistics
and the rate beside each zip).

``--out`` must be empty or new. ``--force`` replaces an earlier run, and only that: a
folder that holds its marker or its model card and nothing else pam-train did not
write, and never ``/``, the home folder, the current folder or a folder above it (after
resolving symlinks), whatever they hold; anything else is refused before a file is
touched.

Needs the ``rl`` extra (``pip install "pam-gym[rl]"``); without it pam-train stops with
that command before it writes anything. Exit status: 0 done; 2 bad arguments or a
missing extra (one line on stderr, nothing run); 130 interrupted (Ctrl-C, at any
point; one line on stderr): once training started, the current model is saved as a
checkpoint and the command that scores it printed.
"""

from __future__ import annotations

import csv
import json
import math
import os
import platform
import shlex
import shutil
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pam_gym.baselines.config import (
    ALGOS,
    ENV_ID,
    ConfigError,
    TrainConfig,
    algo_arguments,
    load_config,
)
from pam_gym.baselines.files import (
    BEST_MODEL,
    BEST_VECNORMALIZE,
    CHECKPOINTS,
    CONFIG,
    FINAL_MODEL,
    MODEL_CARD,
    VECNORMALIZE,
    interrupted_checkpoint,
    stats_path_for,
)
from pam_gym.baselines.train_envs import (
    TRAIN_ENV_IDS,
    env_class,
    error_columns,
    tracking_errors,
)
from pam_gym.cli_args import (
    ArgumentParser,
    check_writable_folder,
    deferred_sigint,
    fail,
    folder,
    int_at_least,
    interrupted,
    seed,
)
from pam_gym.extras import MissingExtraError, require_extra

__all__ = ["HELD_OUT_SEED", "MAX_EVAL_EPISODES", "MAX_N_ENVS", "MAX_SEEDS", "RUN_MARKER",
           "VEC_ENVS", "RunResult", "held_out_scores", "main", "parse_seeds", "seed_folder",
           "train", "train_seeds"]

PROG = "pam-train"
#: The file a run writes first into its folder: the proof, with the model card, that
#: ``--force`` replaces a pam-train run.
RUN_MARKER = "pam-train-run.json"
#: What a run writes into its folder: ``--force`` removes these and refuses anything else.
_RUN_ENTRIES = (RUN_MARKER, FINAL_MODEL, VECNORMALIZE, BEST_MODEL, BEST_VECNORMALIZE,
                MODEL_CARD, CONFIG, "evaluations.csv", "progress.csv", "log.txt", CHECKPOINTS,
                "tensorboard")
#: First env seed of the held-out evaluation references (training seeds stay below it).
HELD_OUT_SEED = 10_000
#: The most ``--eval-episodes``: each is a whole random reference, run at every
#: evaluation, and the model card lists their seeds.
MAX_EVAL_EPISODES = 1000
#: The most training envs ``--n-envs`` takes (the native vector env's arrays grow with it).
MAX_N_ENVS = 4096
#: The most seeds one ``--seeds`` runs (one after another): a typo such as ``0-1000``
#: would otherwise queue a thousand trainings.
MAX_SEEDS = 100
#: ``--vec-env`` choices: the native vector env (default) or SB3's DummyVecEnv.
VEC_ENVS: tuple[str, ...] = ("native", "dummy")


def _parser() -> ArgumentParser:
    p = ArgumentParser(prog=PROG, description="Train an SB3 agent on PAM-Track-v0, or on "
                "PAM-Joint-v0 with a config keyed PAM-Joint-v0 (random references), and save "
                "it with its model card.")
    p.add_argument("--algo", required=True, help=f"one of {', '.join(ALGOS)}")
    p.add_argument("--timesteps", type=int_at_least(1), default=None, metavar="N",
                   help="env steps to train, 1 to 2^63 - 1 (default: n_timesteps of the "
                   "config)")
    seeds = p.add_mutually_exclusive_group()
    seeds.add_argument("--seed", type=seed, default=0, metavar="S",
                       help="seeds torch, numpy, the algorithm and the training envs "
                       f"(default 0; seed + n_envs <= {HELD_OUT_SEED}, the held-out "
                       "references' seeds)")
    seeds.add_argument("--seeds", type=_seed_list, default=None, metavar="LIST",
                       help="one run per seed, one after another, into OUT/seed_<s>: a "
                       f"range 0-4, a list 0,3,7 or both 0-2,5 (at most {MAX_SEEDS} seeds)")
    p.add_argument("--n-envs", type=int_at_least(1, MAX_N_ENVS), default=None, metavar="N",
                   help=f"training envs, 1 to {MAX_N_ENVS} (default: n_envs of the config)")
    p.add_argument("--vec-env", choices=VEC_ENVS, default="native",
                   help="native: the native vector env, one compiled step for all envs "
                   "(default); dummy: SB3's DummyVecEnv of scalar envs (same numbers, "
                   "slower)")
    p.add_argument("--out", required=True, type=folder, metavar="DIR", help="run directory")
    p.add_argument("--force", action="store_true",
                   help="replace an earlier pam-train run in --out (nothing else; never the "
                   "current folder, one above it, / or the home folder)")
    p.add_argument("--config", type=_yaml_file, metavar="YAML",
                   help="hyperparameter file in rl-zoo3 format (default "
                   "baselines/hyperparams/<algo>.yml)")
    p.add_argument("--eval-freq", type=int_at_least(0), default=20_000, metavar="N",
                   help="held-out evaluation every N env steps (0: off; default 20000)")
    p.add_argument("--eval-episodes", type=int_at_least(1, MAX_EVAL_EPISODES), default=5,
                   metavar="K", help="number of held-out random references, 1 to "
                   f"{MAX_EVAL_EPISODES} (default 5)")
    p.add_argument("--checkpoint-freq", type=int_at_least(1), default=50_000, metavar="N",
                   help="checkpoint every N env steps (default 50000)")
    p.add_argument("--tensorboard", action="store_true", help="also log to DIR/tensorboard")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    return p


def _yaml_file(text: str) -> str:
    """An argparse type: a file name that is not empty."""
    import argparse

    if not text.strip() or "\0" in text:
        raise argparse.ArgumentTypeError(f"{text!r} is not a file name; pass the YAML "
                                         "file, e.g. my_sac.yml")
    return text


def parse_seeds(text: str) -> list[int]:
    """The seeds of ``--seeds``: ``"0-4"`` -> [0, 1, 2, 3, 4], ``"0,3,7"``, ``"0-2,5"``.

    :raises ValueError: not of that form, a seed outside [0, 2^63), a range that runs
        backwards, a seed given twice, or more than :data:`MAX_SEEDS` seeds.
    """
    from pam_gym.cli_args import INT_MAX, parse_int

    if not isinstance(text, str) or not text.strip():
        raise ValueError(f"{text!r} is not a seed list; pass a range 0-4, a list 0,3,7 or "
                         "both 0-2,5")
    out: list[int] = []
    for part in text.split(","):
        lo_text, dash, hi_text = part.strip().partition("-")
        try:
            lo = parse_int(lo_text, 0, INT_MAX, "a seed from 0 to 2^63 - 1")
            hi = parse_int(hi_text, 0, INT_MAX, "a seed from 0 to 2^63 - 1") if dash else lo
        except ValueError as err:
            raise ValueError(f"{part.strip()!r} in {text!r}: {err}") from None
        if hi < lo:
            raise ValueError(f"{part.strip()!r} in {text!r} runs backwards; write the range "
                             f"low-high, e.g. {hi}-{lo}")
        if hi - lo + 1 + len(out) > MAX_SEEDS:
            raise ValueError(f"{text!r} holds more than {MAX_SEEDS} seeds; train at most "
                             f"{MAX_SEEDS} at once")
        out.extend(range(lo, hi + 1))
    twice = sorted({s for s in out if out.count(s) > 1})
    if twice:
        raise ValueError(f"{text!r} gives seed(s) {', '.join(map(str, twice[:5]))} twice; "
                         "give each seed once")
    return out


def _seed_list(text: str) -> list[int]:
    """An argparse type: :func:`parse_seeds`."""
    import argparse

    try:
        return parse_seeds(text)
    except ValueError as err:
        raise argparse.ArgumentTypeError(str(err)) from None


def seed_folder(out: str | Path, seed: int) -> Path:
    """The run folder of ``seed`` in a ``--seeds`` run: ``out/seed_<seed>``."""
    return Path(out) / f"seed_{seed}"


# --- the run folder -------------------------------------------------------------------
def _never_replaced(out: Path) -> str | None:
    """Why ``--force`` may never replace ``out`` (whatever it holds), or None.

    ``/``, the home folder and any folder holding it, the current folder and any folder
    above it, compared after resolving symlinks.
    """
    try:
        target = out.resolve()
        cwd = Path.cwd().resolve()
    except (OSError, RuntimeError) as err:  # RuntimeError: a symlink loop
        return f"it cannot be resolved ({err})"
    try:
        home: Path | None = Path.home().resolve()
    except (OSError, RuntimeError, KeyError):  # no HOME and no passwd entry
        home = None
    if target == Path(target.anchor):
        return f"it is the root folder {target.anchor}"
    if target == cwd:
        return "it is the current folder"
    if target in cwd.parents:
        return f"it holds the current folder ({cwd})"
    if home is not None and (target == home or target in home.parents):
        return f"it is{'' if target == home else ' above'} the home folder ({home})"
    return None


def _holds_a_run(out: Path) -> bool:
    """True if ``out`` holds a pam-train marker or model card (real files that parse)."""
    for name in (RUN_MARKER, MODEL_CARD):
        path = out / name
        if path.is_symlink() or not path.is_file():
            continue
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError):  # UnicodeDecodeError and JSONDecodeError too
            continue
        if not isinstance(doc, dict):
            continue
        if name == RUN_MARKER and doc.get("written_by") == PROG:
            return True
        if (name == MODEL_CARD and doc.get("env_id") in TRAIN_ENV_IDS
                and str(doc.get("algorithm", "")).lower() in ALGOS):
            return True
    return False


def _check_out(out: Path, force: bool) -> None:
    """Refuse an ``--out`` pam-train may not write into (nothing is touched).

    :raises ConfigError: not a folder; not empty without ``--force``; with ``--force`` a
        folder that is never replaced, that holds no pam-train run, or that holds files
        a run does not write.
    """
    shown = repr(str(out))
    if not str(out).strip():
        raise ConfigError(f"--out {shown} is an empty folder name; pass a folder, e.g. "
                          "runs/sac0")
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {shown} exists and is not a directory; pass a new or "
                          "empty folder")
    if force:
        why = _never_replaced(out)
        if why:
            raise ConfigError(f"--out {shown} --force: pam-train never replaces this "
                              f"folder: {why}; pass the run folder itself, e.g. --out "
                              "runs/sac0 from the folder that holds runs/")
    if not (out.is_dir() and any(out.iterdir())):
        return
    if not force:
        raise ConfigError(f"--out {shown} exists and is not empty; pass --force to "
                          "replace an earlier pam-train run there, or choose another "
                          "directory")
    foreign = sorted(p.name for p in out.iterdir() if p.name not in _RUN_ENTRIES)
    if foreign:
        raise ConfigError(f"--out {shown} holds {', '.join(foreign[:3])}"
                          f"{', ...' if len(foreign) > 3 else ''}, which pam-train did "
                          "not write; --force overwrites only an earlier pam-train run: "
                          "choose another directory")
    if not _holds_a_run(out):
        raise ConfigError(f"--out {shown} --force: the folder holds no pam-train run "
                          f"(no {RUN_MARKER} nor {MODEL_CARD} of "
                          f"{' or '.join(TRAIN_ENV_IDS)}); --force "
                          "replaces only an earlier pam-train run: choose another directory")


# --- environments ---------------------------------------------------------------------
def make_train_env(cfg: TrainConfig, seed: int, vec_env: str = "native"):  # noqa: ANN201
    """The training ``VecEnv``: ``n_envs`` envs seeded ``seed .. seed + n_envs - 1``,
    wrapped in ``VecNormalize`` if the config says so.

    :param vec_env: ``native`` (a :class:`~pam_gym.baselines.vec_env.NativeVecEnv`, or
        for ``PAM-Joint-v0`` a :class:`~pam_gym.baselines.vec_env.NativeJointVecEnv`, in a
        ``VecMonitor``) or ``dummy`` (SB3's ``make_vec_env``: a ``DummyVecEnv`` of scalar
        envs of ``cfg.env_id``, each in a ``Monitor``); the same trajectories bit for bit.
    """
    from stable_baselines3.common.vec_env import VecNormalize

    import pam_gym  # noqa: F401 - registers the env

    residual = None if cfg.residual is None else _residual_kwargs(cfg)
    if vec_env == "native" and residual is not None:
        from pam_gym.baselines.vec_env import make_residual_vec_env

        venv = make_residual_vec_env(cfg.n_envs, seed=seed, env_kwargs=cfg.env_kwargs,
                                     residual=residual)
    elif vec_env == "native":
        from pam_gym.baselines.vec_env import make_native_vec_env

        venv = make_native_vec_env(cfg.n_envs, seed=seed, env_kwargs=cfg.env_kwargs,
                                   env_id=cfg.env_id)
    elif vec_env == "dummy":
        import gymnasium as gym
        from stable_baselines3.common.env_util import make_vec_env

        def factory(**kwargs: Any) -> gym.Env:
            return _make_env(kwargs, residual, cfg.env_id)

        venv = make_vec_env(factory, n_envs=cfg.n_envs, seed=seed, env_kwargs=cfg.env_kwargs)
    else:
        raise ConfigError(f"vec_env = {vec_env!r}; choose one of {', '.join(VEC_ENVS)}")
    if cfg.normalize is not None:
        venv = VecNormalize(venv, **cfg.normalize)
    return venv


def _residual_kwargs(cfg: TrainConfig) -> dict[str, Any]:
    """The residual wrapper's arguments of a residual config."""
    spec = cfg.residual
    return {"bound_v": spec.bound_v, "policy_hz": spec.policy_hz,
            "error_integral": spec.error_integral}


def _make_env(env_kwargs: dict[str, Any], residual: dict[str, Any] | None = None,
              env_id: str = ENV_ID) -> Any:
    """One training env: ``env_id`` (default ``PAM-Track-v0``), in the residual wrapper
    when ``residual`` holds its arguments (:class:`pam_gym.baselines.residual.PISMCResidual`,
    PAM-Track-v0 only)."""
    import gymnasium as gym

    import pam_gym  # noqa: F401

    env = gym.make(env_id, disable_env_checker=True, **env_kwargs)
    if residual is not None:
        from pam_gym.baselines.residual import PISMCResidual

        env = PISMCResidual(env, **residual)
    return env


def held_out_scores(model: Any, env_kwargs: dict[str, Any], n_episodes: int,
                    normalizer: Any = None,
                    residual: dict[str, Any] | None = None,
                    env_id: str = ENV_ID) -> dict[str, float]:
    """Deterministic episodes on the held-out random references (seeds 10000, ...).

    :param model: an SB3 model. :param env_kwargs: the training env's kwargs.
    :param n_episodes: number of references. :param normalizer: a ``VecNormalize`` whose
        observation statistics the model expects, or None.
    :param residual: the residual wrapper's arguments for a residual policy, or None.
    :param env_id: the env (``PAM-Track-v0`` or ``PAM-Joint-v0``).
    :return: ``mean_return``, ``mean_abs_error_mm`` (over all policy steps) and
        ``max_error_mm`` (worst |x - x_D| after the first second of each episode), at
        the policy's rate; on the joint the error is ``r |theta - theta_D|`` (mm of cable
        at the pulley), with ``mean_abs_error_deg`` and ``max_error_deg`` after them
        (:func:`pam_gym.baselines.train_envs.tracking_errors`).
    """
    if residual is not None:
        return _residual_held_out(model, env_kwargs, n_episodes, normalizer, residual)
    env = _make_env(env_kwargs, residual, env_id)
    columns = error_columns(env_id)
    n_units = len(columns) // 2
    returns: list[float] = []
    abs_err: list[list[float]] = [[] for _ in range(n_units)]
    max_err: list[list[float]] = [[] for _ in range(n_units)]
    try:
        for i in range(n_episodes):
            obs, _ = env.reset(seed=HELD_OUT_SEED + i)
            total, errs, ts = 0.0, [], []
            while True:
                o = normalizer.normalize_obs(obs) if normalizer is not None else obs
                action, _ = model.predict(o, deterministic=True)
                obs, r, term, trunc, info = env.step(action)
                total += r
                errs.append(tracking_errors(env_id, env, info))
                ts.append(info["t"])
                if term or trunc:
                    break
            returns.append(total)
            late_steps = np.asarray(ts) >= 1.0
            for u, e in enumerate(np.asarray(errs).T):
                abs_err[u].append(float(e.mean()))
                late = e[late_steps]
                max_err[u].append(float(late.max()) if late.size else float(e.max()))
    finally:
        env.close()
    scores = {"mean_return": float(np.mean(returns))}
    for u in range(n_units):  # columns: (mean_abs_<unit>, max_<unit>) per unit
        scores[columns[2 * u]] = float(np.mean(abs_err[u]))
        scores[columns[2 * u + 1]] = float(np.mean(max_err[u]))
    return {k: scores[k] for k in ("mean_return", *columns)}


def _residual_held_out(model: Any, env_kwargs: dict[str, Any], n_episodes: int,
                       normalizer: Any, residual: dict[str, Any]) -> dict[str, float]:
    """:func:`held_out_scores` of a residual policy: the same references (env i seeded
    ``HELD_OUT_SEED + i``, as a scalar env reset with that seed) run as one
    :class:`pam_gym.baselines.vec_env.ResidualVecEnv`, each env for one episode, the
    policy deciding for all at once. ``model=None`` scores PISMC alone (no correction)."""
    from pam_gym.baselines.vec_env import ResidualVecEnv

    venv = ResidualVecEnv(n_episodes, **residual, **env_kwargs)
    venv.seed(HELD_OUT_SEED)
    obs = venv.reset()
    returns = np.zeros(n_episodes)
    running = np.ones(n_episodes, dtype=bool)
    errs: list[list[float]] = [[] for _ in range(n_episodes)]
    ts: list[list[float]] = [[] for _ in range(n_episodes)]
    try:
        while running.any():
            if model is None:
                action = np.zeros((n_episodes, 1), np.float32)
            else:
                o = normalizer.normalize_obs(obs) if normalizer is not None else obs
                action, _ = model.predict(o, deterministic=True)
            obs, r, dones, infos = venv.step(action)
            for i in np.flatnonzero(running):
                returns[i] += float(r[i])
                errs[i].append(abs(infos[i]["x"] - infos[i]["x_ref"]))
                ts[i].append(infos[i]["t"])
                if dones[i]:
                    running[i] = False
    finally:
        venv.close()
    abs_err, max_err = [], []
    for e_m, t in zip(errs, ts, strict=True):
        e = np.asarray(e_m) * 1e3
        abs_err.append(float(e.mean()))
        late = e[np.asarray(t) >= 1.0]
        max_err.append(float(late.max()) if late.size else float(e.max()))
    return {"mean_return": float(np.mean(returns)),
            "mean_abs_error_mm": float(np.mean(abs_err)),
            "max_error_mm": float(np.mean(max_err))}


# --- callbacks ------------------------------------------------------------------------
_EVAL_COLUMNS = ("timesteps", "wall_s", "mean_return", "mean_abs_error_mm", "max_error_mm")


def _append_eval(path: Path, timesteps: int, wall_s: float, s: dict[str, float]) -> None:
    """One row of ``evaluations.csv`` (the header is written if the file is new): the
    held-out scores in their order (:func:`held_out_scores`; the joint's add degrees)."""
    new = not path.is_file()
    errors = [k for k in s if k != "mean_return"]
    with path.open("a", newline="") as f:
        w = csv.writer(f)
        if new:
            w.writerow(_EVAL_COLUMNS[:3] + tuple(errors))
        w.writerow([int(timesteps), f"{wall_s:.1f}", f"{s['mean_return']:.4f}",
                    *(f"{s[k]:.5f}" for k in errors)])


def _callbacks(out: Path, cfg: TrainConfig, eval_freq: int, eval_episodes: int,
               checkpoint_freq: int, total: int, progress: bool, t0: float) -> list[Any]:
    from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback

    class HeldOutEval(BaseCallback):
        """Held-out evaluation every ``eval_freq`` env steps -> evaluations.csv, best model."""

        def __init__(self) -> None:
            super().__init__()
            self.next_at = eval_freq
            self.best = -math.inf
            self.best_at = 0
            self.last: dict[str, float] = {}
            self.path = out / "evaluations.csv"

        def evaluate(self) -> None:
            norm = self.model.get_vec_normalize_env()
            s = held_out_scores(self.model, cfg.env_kwargs, eval_episodes, norm,
                                None if cfg.residual is None else _residual_kwargs(cfg),
                                cfg.env_id)
            self.last = s
            _append_eval(self.path, self.num_timesteps, time.perf_counter() - t0, s)
            for k, v in s.items():
                self.logger.record(f"eval/{k}", v)
            if s["mean_return"] > self.best:
                self.best = s["mean_return"]
                self.best_at = self.num_timesteps
                with deferred_sigint():  # a zip cut in half is a traceback, not a model
                    self.model.save(out / BEST_MODEL)
                    if norm is not None:
                        norm.save(str(out / BEST_VECNORMALIZE))

        def _on_step(self) -> bool:
            if eval_freq > 0 and self.num_timesteps >= self.next_at:
                self.next_at += eval_freq
                self.evaluate()
            return True

    class Progress(BaseCallback):
        """A tqdm bar over env steps, showing the latest held-out figures."""

        def __init__(self, held_out: HeldOutEval) -> None:
            super().__init__()
            self.held_out = held_out
            self.bar = None
            self.shown = 0

        def _on_training_start(self) -> None:
            from tqdm.auto import tqdm

            self.bar = tqdm(total=total, unit="step", desc=f"{cfg.algo} {out.name}",
                            dynamic_ncols=True, file=sys.stderr)

        def _on_step(self) -> bool:
            n = min(self.num_timesteps, total)  # the last rollout may overrun the budget
            if n - self.shown >= 500 or (n >= total > self.shown):
                self.bar.update(n - self.shown)
                self.shown = n
                if self.held_out.last:
                    self.bar.set_postfix(
                        ret=f"{self.held_out.last['mean_return']:.0f}",
                        err_mm=f"{self.held_out.last['mean_abs_error_mm']:.3f}", refresh=False)
            return True

        def _on_training_end(self) -> None:
            if self.bar is not None:
                self.bar.update(min(self.num_timesteps, total) - self.shown)
                self.bar.close()

    class WholeCheckpoints(CheckpointCallback):
        """SB3's checkpoints, each saved whole even if Ctrl-C comes in the middle."""

        def _on_step(self) -> bool:
            if self.n_calls % self.save_freq:
                return super()._on_step()
            with deferred_sigint():
                return super()._on_step()

    held = HeldOutEval()
    cbs: list[Any] = [
        WholeCheckpoints(save_freq=max(checkpoint_freq // cfg.n_envs, 1),
                         save_path=str(out / CHECKPOINTS), name_prefix="model",
                         save_vecnormalize=cfg.normalize is not None),
        held,
    ]
    if progress:
        cbs.append(Progress(held))
    return cbs


# --- training -------------------------------------------------------------------------
class RunResult(dict):
    """The model card of a finished run (a dict, as written to ``model_card.json``);
    ``model`` holds the trained SB3 model."""

    model: Any = None


def _versions() -> dict[str, str]:
    import gymnasium
    import stable_baselines3
    import torch

    return {"python": platform.python_version(), "stable_baselines3": stable_baselines3.__version__,
            "torch": torch.__version__, "gymnasium": gymnasium.__version__,
            "numpy": np.__version__}


def train(algo: str, out: str | Path, *, timesteps: int | None = None, seed: int = 0,
          config: str | Path | None = None, eval_freq: int = 20_000, eval_episodes: int = 5,
          checkpoint_freq: int = 50_000, tensorboard: bool = False, progress: bool = False,
          force: bool = False, command: str | None = None, n_envs: int | None = None,
          vec_env: str = "native") -> RunResult:
    """Train one agent into ``out`` (the code path of ``pam-train``; see the module docs).

    :param algo: ``ppo``, ``sac`` or ``td3``. :param out: run directory.
    :param timesteps: env steps (default: the config's ``n_timesteps``).
    :param seed: seeds torch, numpy, the algorithm and the training envs.
    :param config: hyperparameter YAML (default ``baselines/hyperparams/<algo>.yml``).
    :param eval_freq: held-out evaluation every N env steps (0: only at the end).
    :param eval_episodes: number of held-out references.
    :param checkpoint_freq: checkpoint every N env steps.
    :param tensorboard: also log to ``out/tensorboard``.
    :param progress: show a tqdm bar.
    :param force: replace an earlier run in ``out`` (only the files a run writes; a
        folder holding anything else, holding no run, or that is ``/``, the home folder,
        the current folder or one above it is refused, see the module docs).
    :param command: the command line, for the model card.
    :param n_envs: training envs (default: the config's ``n_envs``).
    :param vec_env: ``native`` (default) or ``dummy`` (:func:`make_train_env`).
    :raises MissingExtraError: the ``rl`` extra (stable-baselines3, torch) is missing;
        the message is the install command (an ``ImportError``).
    :raises ConfigError: bad algorithm, config, budget, seed, number of envs, vec env, a
        non-empty ``out`` (one ``force`` may not replace) or one that cannot be written;
        nothing is touched.
    :raises KeyboardInterrupt: after saving the current model as a checkpoint (the
        exception's ``checkpoint`` attribute holds its path).
    """
    _check_out(Path(out), force)  # first: cheap, and the rl extra's check imports torch
    require_extra("rl", "pam-train")
    cfg, total = _checked_setup(algo, config, timesteps, [seed], n_envs, vec_env)
    out = Path(out)
    if tensorboard:
        try:
            import tensorboard as _tb  # noqa: F401
        except ImportError:
            raise ConfigError("--tensorboard needs the tensorboard package "
                              "(pip install tensorboard)") from None
    try:
        check_writable_folder(out)
    except ValueError as err:
        raise ConfigError(str(err)) from None
    command = command or (f"{PROG} --algo {algo} --timesteps {total} --seed {seed} "
                          f"--out {out}" + (f" --n-envs {n_envs}" if n_envs else "")
                          + (f" --vec-env {vec_env}" if vec_env != "native" else ""))
    # The marker first: a run stopped at any point from here on can be replaced.
    (out / RUN_MARKER).write_text(json.dumps(
        {"written_by": PROG, "algorithm": algo.upper(), "env_id": cfg.env_id,
         "command": command}, indent=2) + "\n")
    for entry in _RUN_ENTRIES[1:]:  # --force: the earlier run's files, nothing else
        path = out / entry
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        elif path.exists() or path.is_symlink():
            path.unlink()

    import torch
    from stable_baselines3 import PPO, SAC, TD3

    from pam_gym.baselines.vec_env import pin_torch_threads

    pin_torch_threads(1)  # before the envs: numba's pool would raise it (its docstring)
    cls = {"ppo": PPO, "sac": SAC, "td3": TD3}[algo]
    env = make_train_env(cfg, seed, vec_env)
    kwargs = algo_arguments(cfg, int(np.prod(env.action_space.shape)))
    model = cls(cfg.policy, env, seed=seed, device="cpu", verbose=0, **kwargs)
    from stable_baselines3.common.logger import Logger, make_output_format

    fmts = [make_output_format(f, str(out)) for f in ("csv", "log")]
    if tensorboard:
        fmts.append(make_output_format("tensorboard", str(out / "tensorboard")))
    model.set_logger(Logger(str(out), fmts))
    (out / CONFIG).write_text(Path(cfg.path).read_text())
    t0 = time.perf_counter()
    cbs = _callbacks(out, cfg, eval_freq, eval_episodes, checkpoint_freq, total, progress, t0)
    held = cbs[1]
    card: dict[str, Any] = {
        "algorithm": algo.upper(), "family": cfg.family, "env_id": cfg.env_id,
        "env_kwargs": cfg.env_kwargs,
        "residual": None if cfg.residual is None else cfg.residual.as_dict(),
        "policy_hz": cfg.policy_hz, "hyperparameters": cfg.raw, "config_file": cfg.path,
        "normalize": cfg.normalize, "timesteps": total, "seed": seed,
        "n_envs": cfg.n_envs, "vec_env": vec_env,
        "training_env_seeds": list(range(seed, seed + cfg.n_envs)),
        "held_out_env_seeds": list(range(HELD_OUT_SEED, HELD_OUT_SEED + eval_episodes)),
        "command": command,
        **({} if cfg.residual is None else {"held_out_base": held_out_scores(
            None, cfg.env_kwargs, eval_episodes, None, _residual_kwargs(cfg))}),
        "machine": {"cpus": os.cpu_count(), "torch_threads": torch.get_num_threads(),
                    "platform": platform.platform()},
        "versions": _versions(),
    }
    learned = False
    try:
        try:
            model.learn(total_timesteps=total, callback=cbs, progress_bar=False)
        finally:
            env.close()
        learned = True
        return _finish(model, out, cfg, card, held, eval_episodes, t0)
    except KeyboardInterrupt as err:
        if getattr(err, "complete", None):  # the run is whole: nothing to save
            raise
        ckpt = interrupted_checkpoint(out, model.num_timesteps)
        try:
            with deferred_sigint():  # the checkpoint is saved whole
                if learned:  # stopped while scoring the final model: it is the checkpoint
                    for name in (FINAL_MODEL, VECNORMALIZE):
                        (out / name).unlink(missing_ok=True)
                ckpt.parent.mkdir(parents=True, exist_ok=True)
                model.save(ckpt)
                norm = model.get_vec_normalize_env()
                if norm is not None:  # named as the loader looks for it (baselines.files)
                    norm.save(str(stats_path_for(ckpt)))
                card.update(status="interrupted", timesteps_done=int(model.num_timesteps),
                            wall_clock_s=round(time.perf_counter() - t0, 1),
                            checkpoint=str(ckpt))
                (out / MODEL_CARD).write_text(json.dumps(card, indent=2, default=str) + "\n")
        except KeyboardInterrupt:  # a second Ctrl-C, after the checkpoint: stopping anyway
            pass
        err.checkpoint = str(ckpt)  # type: ignore[attr-defined]
        raise


def _checked_setup(algo: str, config: str | Path | None, timesteps: int | None,
                   seeds: Sequence[int], n_envs: int | None,
                   vec_env: str) -> tuple[TrainConfig, int]:
    """The config (with ``n_envs`` applied) and the budget, every argument checked.

    :raises ConfigError: a bad config, budget, number of envs, vec env or seed.
    """
    import dataclasses

    cfg = load_config(algo, config)
    cfg.family  # noqa: B018 - a residual (or joint agent) no family has is refused here
    if cfg.env_id != ENV_ID:  # the joint's arguments, checked by its env before a file
        try:
            env_class(cfg.env_id)(**cfg.env_kwargs).close()
        except (TypeError, ValueError) as err:
            raise ConfigError(f"{cfg.path}: env_kwargs {cfg.env_kwargs}: {err}") from None
    if vec_env not in VEC_ENVS:
        raise ConfigError(f"vec_env = {vec_env!r}; choose one of {', '.join(VEC_ENVS)}")
    if vec_env == "dummy" and cfg.native_wrapper:
        raise ConfigError(f"{cfg.path}: vec_env_wrapper asks for the native vector env; "
                          "drop --vec-env dummy or the vec_env_wrapper line")
    if n_envs is not None:
        if isinstance(n_envs, bool) or not isinstance(n_envs, int) or not (
            1 <= n_envs <= MAX_N_ENVS
        ):
            raise ConfigError(f"n_envs = {n_envs!r} must be an integer from 1 to {MAX_N_ENVS}")
        cfg = dataclasses.replace(cfg, n_envs=n_envs)
    total = int(timesteps if timesteps is not None else cfg.n_timesteps)
    if total < 1:
        raise ConfigError(f"timesteps = {total} must be >= 1")
    for s in seeds:
        if s < 0 or s + cfg.n_envs > HELD_OUT_SEED:
            raise ConfigError(f"seed = {s} must lie in [0, {HELD_OUT_SEED - cfg.n_envs}] so "
                              f"the training envs' seeds (seed .. seed + {cfg.n_envs - 1}) "
                              f"stay below the held-out {HELD_OUT_SEED}")
    return cfg, total


class SeedsInterrupted(KeyboardInterrupt):
    """Ctrl-C in :func:`train_seeds`: ``done`` the seeds whose runs finished, ``seed`` the
    one stopped and ``checkpoint`` its interrupted checkpoint (or None if it had not
    started training)."""

    def __init__(self, done: list[int], seed: int, checkpoint: str | None) -> None:
        super().__init__()
        self.done = done
        self.seed = seed
        self.checkpoint = checkpoint


def train_seeds(algo: str, out: str | Path, seeds: Sequence[int], *, force: bool = False,
                **kwargs: Any) -> list[RunResult]:
    """Train one run per seed into ``out/seed_<s>``, one after another.

    Every seed folder is checked (:func:`train`'s rules for ``out``, ``force``
    included) and every argument too before the first run starts; ``out`` itself
    only gets the seed folders (it may hold other things, which are left alone).

    :param seeds: distinct seeds (:func:`parse_seeds`). :param kwargs: :func:`train`'s
        other arguments (``timesteps``, ``config``, ``n_envs``, ``vec_env``, ...).
    :return: the model card of each run, in the order of ``seeds``.
    :raises ConfigError: a folder or argument :func:`train` refuses; nothing is run.
    :raises SeedsInterrupted: Ctrl-C (the finished runs stay whole; the stopped one is
        saved as a checkpoint as :func:`train` does).
    """
    seeds = list(seeds)
    if not seeds or len(set(seeds)) != len(seeds):
        raise ConfigError(f"seeds = {seeds}: pass one or more distinct seeds")
    root = Path(out)
    if root.exists() and not root.is_dir():
        raise ConfigError(f"--out {str(root)!r} exists and is not a directory; pass a new "
                          "folder or one to hold the seed_<s> run folders")
    for s in seeds:
        _check_out(seed_folder(root, s), force)
    require_extra("rl", "pam-train")
    _checked_setup(algo, kwargs.get("config"), kwargs.get("timesteps"), seeds,
                   kwargs.get("n_envs"), kwargs.get("vec_env", "native"))
    results: list[RunResult] = []
    for s in seeds:
        try:
            results.append(train(algo, seed_folder(root, s), seed=s, force=force, **kwargs))
        except KeyboardInterrupt as err:
            done = [r["seed"] for r in results]
            if getattr(err, "complete", None):  # that run is whole
                done.append(s)
            raise SeedsInterrupted(done, s, getattr(err, "checkpoint", None)) from err
    return results


def _finish(model: Any, out: Path, cfg: TrainConfig, card: dict[str, Any], held: Any,
            eval_episodes: int, t0: float) -> RunResult:
    """Save the trained model, score it on the held-out references, write the card."""
    wall = time.perf_counter() - t0
    norm = model.get_vec_normalize_env()
    with deferred_sigint():  # each file whole: a zip cut in half is a traceback
        model.save(out / FINAL_MODEL)
        if norm is not None:
            norm.save(str(out / VECNORMALIZE))
    final = held_out_scores(model, cfg.env_kwargs, eval_episodes, norm,
                            None if cfg.residual is None else _residual_kwargs(cfg),
                            cfg.env_id)
    try:
        _write_final(model, out, card, held, final, norm, wall, t0)
    except KeyboardInterrupt as err:  # came while the last files were written: all are
        err.complete = str(out)  # type: ignore[attr-defined]
        raise
    result = RunResult(card)
    result.model = model
    return result


def _write_final(model: Any, out: Path, card: dict[str, Any], held: Any,
                 final: dict[str, float], norm: Any, wall: float, t0: float) -> None:
    """The last files of a run, written whole: the evaluation row, the best model, the card."""
    with deferred_sigint():
        _append_eval(out / "evaluations.csv", model.num_timesteps, time.perf_counter() - t0,
                     final)
        if final["mean_return"] > held.best:  # the final model may be the best one
            held.best = final["mean_return"]
            held.best_at = int(model.num_timesteps)
            model.save(out / BEST_MODEL)
            if norm is not None:
                norm.save(str(out / BEST_VECNORMALIZE))
        card.update(status="done", timesteps_done=int(model.num_timesteps),
                    wall_clock_s=round(wall, 1), held_out_final=final,
                    held_out_best_return=held.best,
                    held_out_best_timesteps=held.best_at, pam_eval=None)
        (out / MODEL_CARD).write_text(json.dumps(card, indent=2, default=str) + "\n")


def main(argv: Sequence[str] | None = None) -> int:
    """The ``pam-train`` entry point; returns the exit status (see the module docs).

    A Ctrl-C at any point ends it with one line on stderr and exit status 130.
    """
    argv = list(sys.argv[1:] if argv is None else argv)
    args, card = None, None
    try:
        args = _parser().parse_args(argv)
        if args.algo not in ALGOS:
            fail(PROG, f"--algo {args.algo}: unknown algorithm; choose one of "
                 f"{', '.join(ALGOS)}")
        common = dict(timesteps=args.timesteps, config=args.config, eval_freq=args.eval_freq,
                      eval_episodes=args.eval_episodes, checkpoint_freq=args.checkpoint_freq,
                      tensorboard=args.tensorboard, progress=not args.no_progress,
                      force=args.force, command=shlex.join([PROG, *argv]),
                      n_envs=args.n_envs, vec_env=args.vec_env)
        if args.seeds is not None:
            cards = train_seeds(args.algo, args.out, args.seeds, **common)
        else:
            cards = [train(args.algo, args.out, seed=args.seed, **common)]
        for card in cards:
            f = card["held_out_final"]
            where = (seed_folder(args.out, card["seed"]) if args.seeds is not None
                     else args.out)
            deg = (f" ({f['mean_abs_error_deg']:.3f} deg)" if "mean_abs_error_deg" in f
                   else "")
            print(f"{PROG}: {card['algorithm']} seed {card['seed']} done in "
                  f"{card['wall_clock_s']:.0f} s, {card['timesteps_done']} steps; held-out "
                  f"mean return {f['mean_return']:.1f}, mean |error| "
                  f"{f['mean_abs_error_mm']:.3f} mm{deg}; saved to {where}")
        return 0
    except (ConfigError, MissingExtraError) as err:
        fail(PROG, err)
    except KeyboardInterrupt as err:
        if args is not None and not args.no_progress:
            sys.stderr.write("\n")  # off the progress bar's line
        if isinstance(err, SeedsInterrupted):
            finished = (f"seed(s) {', '.join(map(str, err.done))} finished in "
                        f"{args.out}/seed_<s>" if err.done else "no seed finished")
            if err.checkpoint:
                return interrupted(PROG, f"at seed {err.seed}; {finished}; seed {err.seed}'s "
                                   f"current model is saved as {err.checkpoint}; score it "
                                   f"with pam-eval --controller {args.algo} --model "
                                   f"{err.checkpoint}")
            return interrupted(PROG, f"at seed {err.seed}; {finished}")
        where = getattr(err, "checkpoint", None)
        if where:
            return interrupted(PROG, f"while it ran: the current model is saved as {where} "
                               "(periodic checkpoints beside it); score it with pam-eval "
                               f"--controller {args.algo} --model {where}")
        if card is not None or getattr(err, "complete", None):
            return interrupted(PROG, f"after training; the run is complete in {args.out}")
        return interrupted(PROG, "before training started; nothing was trained")


if __name__ == "__main__":
    sys.exit(main())
