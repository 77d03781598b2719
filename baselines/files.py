"""Where a trained model's pieces are: the zip, its observation statistics, its rate.

A policy needs three things besides its weights: the algorithm that loads it, the rate
it acts at (the env's ``control_hz`` during training) and, if it was trained inside a
``VecNormalize``, the observation statistics of that wrapper. :func:`find_policy_files`
finds them for every layout below, and refuses (rather than guesses) when they cannot
be found: a model trained on normalised observations is never run on raw ones.

==================================  ==================================================
``model_path``                      what is used
==================================  ==================================================
a pam-train run folder, a shipped   ``model.zip``; ``vecnormalize.pkl``; the rate and
folder ``baselines/policies/<a>/``  whether it normalises from ``model_card.json``
                                    (a run still training: its ``config.yml``)
a pam-train zip                     ``best_model.zip`` -> ``best_vecnormalize.pkl``;
                                    ``checkpoints/model_<n>_steps.zip`` ->
                                    ``model_vecnormalize_<n>_steps.pkl``;
                                    ``checkpoints/model_interrupted_<n>_steps.zip``
                                    (Ctrl-C) -> ``model_interrupted_vecnormalize_<n>_
                                    steps.pkl``; card or config from the run folder
an rl-zoo3 run folder               ``<ENV>.zip`` (else ``best_model.zip``); the
``logs/<algo>/<ENV>_<n>/``          statistics ``<ENV>/vecnormalize.pkl``; the rate
                                    from ``env_kwargs`` in ``<ENV>/args.yml`` (the
                                    command line's ``--env-kwargs``), else in
                                    ``<ENV>/config.yml``, else the env's default;
                                    normalisation from ``normalize`` in ``config.yml``
a zip inside an rl-zoo3 run folder  ``best_model.zip``, ``rl_model_<n>_steps.zip``:
                                    the run's statistics and config, as rl-zoo3's own
                                    ``enjoy`` uses them
any other zip                       nothing is known: the caller says the rate
                                    (``policy_hz``) and the statistics
                                    (``vecnormalize=PATH``, or ``False`` for a model
                                    trained on raw observations)
==================================  ==================================================

An explicit ``policy_hz`` or ``vecnormalize`` that contradicts what the files say is
refused too (a ``ValueError`` naming both), so a model always runs at the rate and on
the observations it was trained with. The algorithm is read from the zip itself (the
module of its saved policy class), so a SAC zip cannot be loaded as TD3.

Whether the training env's observation had the error integral (``env_kwargs``
``error_integral: true``, :mod:`pam_gym.observation`) is read from the same card or
config (:attr:`PolicyFiles.error_integral`), so the policy controller rebuilds the
observation the agent was trained on; a bare zip's observation shape tells it. A
residual policy (``pismc+ppo``, :mod:`pam_gym.baselines.residual`) has its settings in
the card's ``residual`` (or, while training and under rl-zoo3, in the config's
``env_wrapper``): :attr:`PolicyFiles.residual`, its ``policy_hz`` the rate and its
``error_integral`` the observation's.

The naming functions here (:func:`stats_path_for`, :func:`interrupted_checkpoint`) are
the ones ``pam-train`` saves with, so whatever it writes this module finds.
"""

from __future__ import annotations

import json
import math
import re
import zipfile
from pathlib import Path
from typing import Any

import yaml

from pam_gym.registration import ENV_ID

__all__ = [
    "BEST_MODEL",
    "BEST_VECNORMALIZE",
    "CHECKPOINTS",
    "CONFIG",
    "FINAL_MODEL",
    "MODEL_CARD",
    "VECNORMALIZE",
    "PolicyFiles",
    "SEED_FOLDER",
    "seed_label",
    "shipped_model_folder",
    "shipped_seed_folder",
    "shipped_seeds",
    "checkpoint_steps",
    "find_policy_files",
    "interrupted_checkpoint",
    "latest_checkpoint",
    "stats_path_for",
    "zip_algorithm",
]

#: File names of a pam-train run folder (and of a shipped one).
FINAL_MODEL = "model.zip"
VECNORMALIZE = "vecnormalize.pkl"
BEST_MODEL = "best_model.zip"
BEST_VECNORMALIZE = "best_vecnormalize.pkl"
MODEL_CARD = "model_card.json"
CONFIG = "config.yml"
CHECKPOINTS = "checkpoints"

_STEPS = re.compile(r"(?P<prefix>.+)_(?P<steps>\d+)_steps\.zip")
#: SB3 policy-class module -> algorithm (PPO's policy is the shared ActorCriticPolicy).
_POLICY_MODULES = {"stable_baselines3.sac.policies": "sac",
                   "stable_baselines3.td3.policies": "td3"}


class PolicyFiles:
    """Where one model's pieces are (see the module table).

    :param model: the SB3 zip.
    :param vecnormalize: its observation statistics, or None (trained on raw observations).
    :param algo: ``ppo``, ``sac`` or ``td3`` as the zip says, or None if it cannot tell.
    :param policy_hz: the agent's control rate, Hz.
    :param layout: ``pam-train``, ``rl-zoo3`` or ``zip`` (nothing known beside it).
    :param card: the pam-train model card, or {}.
    :param error_integral: whether its training env's observation had the error integral
        (``env_kwargs`` ``error_integral``, or the residual's), or None if nothing beside
        the zip says (then the model's observation shape tells,
        :mod:`pam_gym.baselines.policy`).
    :param residual: a residual policy's settings (the card's ``residual``, as a dict),
        or None.
    :param env_id: the env it was trained on (the card's ``env_id``, the config's
        top-level key, rl-zoo3's ``env``), or None if nothing beside the zip says.
    """

    def __init__(self, model: Path, vecnormalize: Path | None, algo: str | None,
                 policy_hz: float, layout: str = "zip",
                 card: dict[str, Any] | None = None,
                 error_integral: bool | None = None,
                 residual: dict[str, Any] | None = None,
                 env_id: str | None = None) -> None:
        self.env_id = env_id
        self.error_integral = error_integral
        self.residual = residual
        self.model = model
        self.vecnormalize = vecnormalize
        self.algo = algo
        self.policy_hz = policy_hz
        self.layout = layout
        self.card = card or {}

    def __repr__(self) -> str:
        return (f"PolicyFiles(model={str(self.model)!r}, vecnormalize="
                f"{str(self.vecnormalize) if self.vecnormalize else None!r}, "
                f"algo={self.algo!r}, policy_hz={self.policy_hz:g}, layout={self.layout!r})")


# --- shipped seeds --------------------------------------------------------------------
#: A shipped training seed's folder inside ``baselines/policies/<family>/``: ``seed_<s>``.
SEED_FOLDER = "seed_{seed}"
_SEED_DIR = re.compile(r"seed_(0|[1-9][0-9]*)")


def _policies_root(root: Path | None) -> Path:
    """``root``, or :data:`pam_gym.baselines.POLICIES_DIR` read now."""
    if root is not None:
        return Path(root)
    from pam_gym import baselines

    return baselines.POLICIES_DIR


def shipped_seeds(family: str, root: Path | None = None) -> list[int]:
    """The training seeds shipped for a policy family (``ppo``, ``ppo_rig``,
    ``pismc+ppo``, ...: :mod:`pam_gym.baselines.families`), ascending: the folders
    ``baselines/policies/<family>/seed_<s>/`` that hold a ``model.zip`` (none: [], the
    family ships at most one agent, in ``baselines/policies/<family>/`` itself).

    :param root: the policies folder (default :data:`pam_gym.baselines.POLICIES_DIR`).
    """
    folder = _policies_root(root) / family
    if not folder.is_dir():
        return []
    return sorted(int(m.group(1)) for d in folder.iterdir()
                  if (m := _SEED_DIR.fullmatch(d.name)) and (d / FINAL_MODEL).is_file())


def shipped_seed_folder(family: str, seed: int, root: Path | None = None) -> Path:
    """The folder of shipped seed ``seed`` of a family (``.../<family>/seed_<s>/``).

    :raises ValueError: that seed is not shipped (the message lists the shipped ones, or
        says how to train and ship the family when it has none).
    """
    seeds = shipped_seeds(family, root)
    if seed not in seeds:
        folder = _policies_root(root) / family
        if seeds:
            have = f"the shipped seeds are {', '.join(map(str, seeds))}"
        elif (folder / FINAL_MODEL).is_file():
            have = f"{family} ships no seed folders, only its one agent (use {family!r})"
        else:
            from pam_gym.baselines.families import FAMILIES

            fam = FAMILIES.get(family)
            have = (fam.nothing_shipped(root) if fam is not None
                    else f"{str(folder)!r} holds no seed_<s>/model.zip")
        raise ValueError(f"{seed_label(family, seed)!r}: no shipped seed {seed} of "
                         f"{family}; {have}")
    return _policies_root(root) / family / SEED_FOLDER.format(seed=seed)


def shipped_model_folder(family: str, root: Path | None = None) -> Path:
    """The folder ``controllers.make(family)`` loads without a ``model_path``: the
    family's own agent ``baselines/policies/<family>/`` if it holds a ``model.zip``,
    else its lowest shipped seed ``<family>/seed_<s>/``.

    :raises FileNotFoundError: nothing shipped; the message names the folder and the
        commands that train and ship the family.
    """
    folder = _policies_root(root) / family
    if (folder / FINAL_MODEL).is_file():
        return folder
    seeds = shipped_seeds(family, root)
    if seeds:
        return folder / SEED_FOLDER.format(seed=seeds[0])
    from pam_gym.baselines.families import get_family

    raise FileNotFoundError(get_family(family).nothing_shipped(root))


def seed_label(family: str, seed: int) -> str:
    """The label a shipped seed is scored under: ``ppo@3``."""
    return f"{family}@{seed}"


# --- naming ---------------------------------------------------------------------------
def checkpoint_steps(path: str | Path) -> int | None:
    """The step count in a checkpoint's name (``model_98304_steps.zip`` -> 98304), or None."""
    m = _STEPS.fullmatch(Path(path).name)
    return int(m.group("steps")) if m else None


def stats_path_for(zip_path: str | Path) -> Path:
    """The statistics file pam-train saves beside a model zip.

    ``<prefix>_<n>_steps.zip`` -> ``<prefix>_vecnormalize_<n>_steps.pkl`` (SB3's
    ``CheckpointCallback`` naming, also used for the interrupted checkpoint),
    ``best_model.zip`` -> ``best_vecnormalize.pkl``, anything else ->
    ``vecnormalize.pkl``.
    """
    zip_path = Path(zip_path)
    m = _STEPS.fullmatch(zip_path.name)
    if m:
        return zip_path.with_name(f"{m.group('prefix')}_vecnormalize_{m.group('steps')}"
                                  "_steps.pkl")
    if zip_path.name == BEST_MODEL:
        return zip_path.with_name(BEST_VECNORMALIZE)
    return zip_path.with_name(VECNORMALIZE)


def interrupted_checkpoint(run_dir: str | Path, steps: int) -> Path:
    """Where pam-train saves the model when interrupted after ``steps`` env steps."""
    return Path(run_dir) / CHECKPOINTS / f"model_interrupted_{int(steps)}_steps.zip"


def latest_checkpoint(run_dir: str | Path) -> Path | None:
    """The checkpoint with the most steps in a run folder (pam-train's ``checkpoints/`` or
    rl-zoo3's ``rl_model_<n>_steps.zip``), by step count (98304 before 172032), or None."""
    run_dir = Path(run_dir)
    found = [p for folder in (run_dir / CHECKPOINTS, run_dir) if folder.is_dir()
             for p in folder.glob("*_steps.zip") if checkpoint_steps(p) is not None]
    return max(found, key=lambda p: (checkpoint_steps(p), p.name)) if found else None


# --- reading --------------------------------------------------------------------------
def zip_algorithm(zip_path: str | Path) -> str | None:
    """``ppo``, ``sac`` or ``td3`` from the policy class saved in an SB3 zip, or None when
    the zip holds another algorithm's policy or none that can be told apart.

    :raises ValueError: not an SB3 model zip.
    """
    try:
        with zipfile.ZipFile(zip_path) as z:
            data = json.loads(z.read("data"))
    except (zipfile.BadZipFile, KeyError, json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{str(zip_path)!r} is not a stable-baselines3 model zip "
                         f"({type(err).__name__}: {err})") from None
    policy = data.get("policy_class")
    module = policy.get("__module__") if isinstance(policy, dict) else None
    if module in _POLICY_MODULES:
        return _POLICY_MODULES[module]
    if module == "stable_baselines3.common.policies" and "clip_range" in data:
        return "ppo"  # A2C shares the policy class but has no clip range
    return None


class _ZooLoader(yaml.SafeLoader):
    """YAML as rl-zoo3 writes it: ``yaml.dump`` of OrderedDicts (and tuples), read as data."""


def _ordered_dict(loader: yaml.SafeLoader, node: yaml.Node) -> dict[str, Any]:
    (pairs,) = loader.construct_sequence(node, deep=True)
    return {k: v for k, v in pairs}


_ZooLoader.add_constructor("tag:yaml.org,2002:python/object/apply:collections.OrderedDict",
                           _ordered_dict)
_ZooLoader.add_constructor("tag:yaml.org,2002:python/tuple",
                           lambda loader, node: tuple(loader.construct_sequence(node)))


def _read_yaml(path: Path) -> dict[str, Any]:
    try:
        doc = yaml.load(path.read_text(), Loader=_ZooLoader)  # noqa: S506 - a safe loader
    except (yaml.YAMLError, ValueError) as err:
        raise ValueError(f"cannot read {str(path)!r}: {' '.join(str(err).split())}") from None
    if not isinstance(doc, dict):
        raise ValueError(f"{str(path)!r} does not hold a mapping of settings")
    return doc


def _norm_obs(normalize: Any, where: str) -> bool:
    """Whether a ``normalize`` entry (rl-zoo3 format, or a model card's kwargs dict or
    None) normalised the observations (``VecNormalize``'s ``norm_obs`` defaults to True)."""
    if isinstance(normalize, str):
        from pam_gym.baselines.safe_eval import UnsafeExpressionError, literal

        try:
            normalize = literal(normalize)
        except UnsafeExpressionError as err:
            raise ValueError(f"{where}: cannot read normalize = {normalize!r}: {err}") from None
    if normalize is None or normalize is False:
        return False
    if normalize is True:
        return True
    if isinstance(normalize, dict):
        return bool(normalize.get("norm_obs", True))
    raise ValueError(f"{where}: normalize = {normalize!r} must be true, false or a dict")


def _zoo_params_dir(run_dir: Path, stem: str | None = None) -> Path | None:
    """rl-zoo3's ``<ENV>/`` folder (``args.yml``, ``config.yml``) inside a run folder."""
    if not run_dir.is_dir():
        return None
    found = sorted(d for d in run_dir.iterdir()
                   if d.is_dir() and ((d / "args.yml").is_file() or (d / CONFIG).is_file()))
    if stem is not None and run_dir / stem in found:
        return run_dir / stem
    if run_dir / ENV_ID in found:
        return run_dir / ENV_ID
    return found[0] if len(found) == 1 else None


class _Evidence:
    """What the files beside a zip say: rate, normalisation, expected statistics."""

    def __init__(self, layout: str, source: str, policy_hz: float | None,
                 norm_obs: bool | None, stats: Path | None, algo: str | None = None,
                 card: dict[str, Any] | None = None,
                 env_kwargs: dict[str, Any] | None = None,
                 residual: dict[str, Any] | None = None,
                 env_id: str | None = None) -> None:
        self.layout, self.source = layout, source
        self.env_id = None if env_id is None else str(env_id)
        self.residual = residual
        if residual is not None:
            if not isinstance(residual, dict):
                raise ValueError(f"{source!r}: residual = {residual!r} is not a mapping")
            self.error_integral: bool | None = _error_integral_of(residual, source)
            if residual.get("policy_hz") is not None:
                policy_hz = float(residual["policy_hz"])
        else:
            self.error_integral = (None if env_kwargs is None
                                   else _error_integral_of(env_kwargs, source))
        self.policy_hz, self.norm_obs, self.stats = policy_hz, norm_obs, stats
        self.algo, self.card = algo, card or {}


def _error_integral_of(env_kwargs: Any, source: str) -> bool:
    """``env_kwargs["error_integral"]`` of a training env (False when absent)."""
    if not isinstance(env_kwargs, dict):
        raise ValueError(f"{source!r}: env_kwargs = {env_kwargs!r} is not a mapping")
    value = env_kwargs.get("error_integral", False)
    if not isinstance(value, bool):
        raise ValueError(f"{source!r}: env_kwargs.error_integral = {value!r} must be true or "
                         "false")
    return value


def _pam_train_evidence(zip_path: Path) -> _Evidence | None:
    folders = [zip_path.parent]
    if zip_path.parent.name == CHECKPOINTS:
        folders.append(zip_path.parent.parent)
    stats = stats_path_for(zip_path)
    for folder in folders:
        card_path = folder / MODEL_CARD
        if card_path.is_file():
            try:
                card = json.loads(card_path.read_text())
            except json.JSONDecodeError as err:
                raise ValueError(f"cannot read {str(card_path)!r}: {err}") from None
            hz = card.get("policy_hz")
            norm = _norm_obs(card.get("normalize"), str(card_path))
            return _Evidence("pam-train", str(card_path), None if hz is None else float(hz),
                             norm, stats, str(card.get("algorithm", "")).lower() or None, card,
                             card.get("env_kwargs") or {}, card.get("residual"),
                             card.get("env_id"))
    for folder in folders:
        cfg_path = folder / CONFIG
        if cfg_path.is_file():  # a pam-train run still training: its copy of the config
            from pam_gym.baselines.config import ConfigError, config_env_id, parse_config

            doc = _read_yaml(cfg_path)
            try:
                env_id = config_env_id(doc, str(cfg_path))
            except ConfigError:
                continue
            try:
                cfg = parse_config("ppo", doc[env_id], str(cfg_path), env_id)
            except ConfigError as err:
                raise ValueError(str(err)) from None
            return _Evidence("pam-train", str(cfg_path), cfg.policy_hz,
                             cfg.normalize is not None and cfg.normalize.get("norm_obs", True),
                             stats, env_kwargs=cfg.env_kwargs,
                             residual=None if cfg.residual is None else cfg.residual.as_dict(),
                             env_id=env_id)
    return None


def _zoo_evidence(zip_path: Path) -> _Evidence | None:
    params = _zoo_params_dir(zip_path.parent, zip_path.stem)
    if params is None:
        return None
    from pam_gym.baselines.config import policy_hz_of

    config = _read_yaml(params / CONFIG) if (params / CONFIG).is_file() else {}
    args = _read_yaml(params / "args.yml") if (params / "args.yml").is_file() else {}
    # rl-zoo3 replaces the config's env_kwargs by --env-kwargs (args.yml) when given
    env_kwargs = args.get("env_kwargs") or config.get("env_kwargs") or {}
    if not isinstance(env_kwargs, dict):
        raise ValueError(f"{str(params)!r}: env_kwargs = {env_kwargs!r} is not a mapping")
    if (params / CONFIG).is_file():
        norm: bool | None = _norm_obs(config.get("normalize", False), str(params / CONFIG))
    else:
        norm = None  # no config: nothing says whether it normalised
    stats = params / VECNORMALIZE
    own = stats_path_for(zip_path)  # a checkpoint saved with its own statistics
    if checkpoint_steps(zip_path) is not None and own.is_file():
        stats = own
    algo = str(args.get("algo", "")).lower() or None
    source = str(params / CONFIG) if (params / CONFIG).is_file() else str(params / "args.yml")
    residual = None
    if config.get("env_wrapper") is not None:  # rl-zoo3 trained the residual wrapper
        from pam_gym.baselines.config import ConfigError, residual_of_wrapper

        try:
            spec = residual_of_wrapper(config["env_wrapper"], source)
        except ConfigError as err:
            raise ValueError(str(err)) from None
        residual = spec.as_dict()
    from pam_gym.baselines.train_envs import TRAIN_ENV_IDS

    env_id = str(args.get("env") or "").rpartition(":")[2]  # rl-zoo3 may say pam_gym:<id>
    env_id = env_id if env_id in TRAIN_ENV_IDS else None
    return _Evidence("rl-zoo3", source, policy_hz_of(env_kwargs, env_id or ENV_ID), norm,
                     stats, algo, env_kwargs=env_kwargs, residual=residual, env_id=env_id)


def _model_zip(path: Path) -> Path:
    """The zip a ``model_path`` names (a folder's model, a zip, or a zip without .zip)."""
    if path.is_dir():
        if (path / FINAL_MODEL).is_file():
            return path / FINAL_MODEL
        params = _zoo_params_dir(path)
        if params is not None:
            for name in (f"{params.name}.zip", BEST_MODEL):
                if (path / name).is_file():
                    return path / name
            raise FileNotFoundError(
                f"rl-zoo3 run folder {str(path)!r} holds neither {params.name}.zip nor "
                f"{BEST_MODEL}" + _checkpoint_hint(path))
        runs = sorted((d for d in path.iterdir() if d.is_dir() and _zoo_params_dir(d)),
                      key=_run_number)
        if runs:
            raise FileNotFoundError(f"{str(path)!r} is an rl-zoo3 algorithm folder; pass one "
                                    f"of its runs, e.g. {str(runs[-1])!r}")
        raise FileNotFoundError(f"no {FINAL_MODEL} in {str(path)!r}" + (
            _checkpoint_hint(path) or "; pass a pam-train or rl-zoo3 run folder or a "
            "model .zip"))
    if path.is_file():
        if path.suffix != ".zip":
            raise FileNotFoundError(f"model_path {str(path)!r} is not a .zip file; pass a "
                                    "pam-train or rl-zoo3 run folder or a model .zip")
        return path
    if path.with_name(path.name + ".zip").is_file():  # SB3 style: the path without .zip
        return path.with_name(path.name + ".zip")
    raise FileNotFoundError(f"model_path {str(path)!r} does not exist (nor {path.name}.zip)")


def _run_number(run_dir: Path) -> tuple[int, str]:
    """rl-zoo3 numbers its runs ``<ENV>_<n>``: sort them by n (2 before 10)."""
    m = re.search(r"_(\d+)$", run_dir.name)
    return (int(m.group(1)) if m else -1, run_dir.name)


def _checkpoint_hint(run_dir: Path) -> str:
    latest = latest_checkpoint(run_dir)
    return f"; an unfinished run has checkpoints, e.g. {str(latest)!r}" if latest else ""


def find_policy_files(model_path: str | Path, policy_hz: float | None = None,
                      vecnormalize: str | Path | bool | None = None) -> PolicyFiles:
    """Locate model, statistics, algorithm and rate (see the module table).

    :param model_path: a run folder (pam-train, rl-zoo3, shipped) or a model ``.zip``.
    :param policy_hz: the agent's rate, Hz: needed for a zip nothing else describes;
        elsewhere it must agree with the files.
    :param vecnormalize: the statistics file, ``False`` for a model trained on raw
        observations, or None (default) to take what the files say; a zip nothing else
        describes needs one of the first two.
    :raises FileNotFoundError: no model there, or statistics the model needs are
        missing (the message names the file looked for).
    :raises ValueError: the rate or the normalisation cannot be told or contradicts the
        files; an unreadable card or config; not an SB3 zip.
    """
    zip_path = _model_zip(Path(model_path).expanduser())
    ev = _pam_train_evidence(zip_path) or _zoo_evidence(zip_path) or _Evidence(
        "zip", "", None, None, None)
    algo = zip_algorithm(zip_path) or ev.algo

    if policy_hz is not None:
        hz = float(policy_hz)
        if not math.isfinite(hz) or hz <= 0.0:
            raise ValueError(f"policy_hz = {policy_hz!r} must be a positive rate, Hz")
        if ev.policy_hz is not None and not math.isclose(hz, ev.policy_hz, rel_tol=1e-9):
            raise ValueError(f"policy_hz = {hz:g} contradicts {str(zip_path)!r}, trained at "
                             f"{ev.policy_hz:g} Hz ({ev.source}); drop policy_hz "
                             "(pam-eval: --policy-hz)")
    elif ev.policy_hz is not None:
        hz = ev.policy_hz
    else:
        raise ValueError(f"cannot tell at which rate {str(zip_path)!r} was trained: no "
                         f"pam-train {MODEL_CARD} or {CONFIG}, nor an rl-zoo3 run folder, "
                         "beside it; pass the env's control_hz of its training as policy_hz "
                         "(pam-eval --policy-hz HZ)")

    if vecnormalize is None:
        if ev.norm_obs is None:
            beside = stats_path_for(zip_path)
            hint = (f" ({str(beside)!r} sits beside it)" if beside.is_file() else "")
            raise ValueError(
                f"cannot tell whether {str(zip_path)!r} was trained on VecNormalize-d "
                f"observations: nothing beside it says so; pass its statistics as "
                f"vecnormalize=PATH (pam-eval --vecnormalize PATH){hint}, or "
                "vecnormalize=False if it was trained on raw observations "
                "(pam-eval --no-vecnormalize)")
        stats = ev.stats if ev.norm_obs else None
        if stats is not None and not stats.is_file():
            raise FileNotFoundError(
                f"{str(zip_path)!r} was trained on normalised observations ({ev.source}) but "
                f"its statistics {str(stats)!r} are missing; put that file back (it is "
                "written with the model), or pass the right one as vecnormalize=PATH "
                "(pam-eval --vecnormalize PATH); it is never run on raw observations")
    elif vecnormalize is False:
        if ev.norm_obs:
            raise ValueError(f"{str(zip_path)!r} was trained on normalised observations "
                             f"({ev.source}); it needs its statistics ({str(ev.stats)!r}), "
                             "not vecnormalize=False (pam-eval: --no-vecnormalize)")
        stats = None
    elif vecnormalize is True:
        raise ValueError("vecnormalize=True is ambiguous: pass the statistics file's path, "
                         "False, or None")
    else:
        stats = Path(vecnormalize).expanduser()
        if ev.norm_obs is False:
            raise ValueError(f"{str(zip_path)!r} was trained on raw observations "
                             f"({ev.source}); drop vecnormalize={str(stats)!r} "
                             "(pam-eval: --vecnormalize)")
        if not stats.is_file():
            raise FileNotFoundError(f"vecnormalize {str(stats)!r} does not exist")
    return PolicyFiles(zip_path, stats, algo, hz, ev.layout, ev.card, ev.error_integral,
                       ev.residual, ev.env_id)
