"""Hyperparameter files in rl-zoo3's format: read, check, and turn into SB3 arguments.

One YAML file per algorithm (``baselines/hyperparams/{ppo,sac,td3}.yml``) with the env
id as top key (``PAM-Track-v0``, or ``PAM-Joint-v0`` for the antagonistic joint:
``ppo_joint.yml``, ``sac_joint.yml``; :mod:`pam_gym.baselines.train_envs`), exactly as
rl-zoo3 reads them, so the same file trains with
``python -m rl_zoo3.train --algo sac --env PAM-Track-v0 --gym-packages pam_gym
--conf-file baselines/hyperparams/sac.yml``. The keys rl-zoo3 handles itself are taken
out here the same way:

====================  ===================================================================
key                   meaning
====================  ===================================================================
``n_timesteps``       default training budget (``pam-train --timesteps`` overrides it)
``n_envs``            number of training envs (``pam-train --n-envs`` overrides it)
``env_kwargs``        keyword arguments of ``gym.make(<env id>, ...)`` (the joint refuses
                      PAM-Track-v0's ``error_integral`` and ``fidelity: rig``)
``normalize``         ``true``, ``false``, or a string/dict of ``VecNormalize`` kwargs
                      (``"{'norm_obs': True, 'norm_reward': False}"``)
``policy_kwargs``     a dict, or an expression string as rl-zoo3 writes them
                      (``"dict(net_arch=[64, 64], activation_fn=nn.Tanh)"``), read as
                      data by :mod:`pam_gym.baselines.safe_eval`, never executed
``noise_type``        ``normal`` or ``ornstein-uhlenbeck`` action noise (off-policy), with
``noise_std``         its standard deviation
``lin_<x>``           a learning rate or clip range decaying linearly from x to 0
``vec_env_wrapper``   only :data:`NATIVE_WRAPPER`, rl-zoo3's way to train on the native
                      vector env (:mod:`pam_gym.baselines.vec_env`); pam-train uses that
                      env anyway unless ``--vec-env dummy``
``env_wrapper``       only :data:`RESIDUAL_WRAPPER` with its arguments ``bound_v``,
                      ``policy_hz``, ``error_integral``: the residual policy on PISMC
                      (:mod:`pam_gym.baselines.residual`, ``pismc_ppo.yml``); ``env_kwargs``
                      are then the loop-rate env's (1 kHz, without ``error_integral``),
                      and pam-train trains on
                      :class:`pam_gym.baselines.vec_env.ResidualVecEnv`
                      (PAM-Track-v0 only)
====================  ===================================================================

Everything else goes to the SB3 algorithm's constructor unchanged.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from pam_gym.baselines.train_envs import (
    TRAIN_ENV_IDS,
    check_env_id,
    check_env_kwargs,
    env_default,
)
from pam_gym.registration import ENV_ID, JOINT_ENV_ID

__all__ = [
    "ALGOS",
    "ENV_ID",
    "JOINT_ENV_ID",
    "HYPERPARAMS_DIR",
    "NATIVE_WRAPPER",
    "RESIDUAL_WRAPPER",
    "ConfigError",
    "TrainConfig",
    "config_env_id",
    "default_config_path",
    "load_config",
    "parse_config",
    "policy_hz_of",
    "residual_of_wrapper",
]

#: The SB3 algorithms pam-train trains (``--algo``). The names of the shipped agents
#: (``ppo``, ``ppo_rig``, ``pismc+ppo``, ...) are policy families:
#: :data:`pam_gym.baselines.families.FAMILIES`.
ALGOS: tuple[str, ...] = ("ppo", "sac", "td3")
HYPERPARAMS_DIR = Path(__file__).resolve().parent / "hyperparams"

#: Keys that are not constructor arguments of the SB3 algorithm (handled here).
_ZOO_KEYS = {"n_timesteps", "n_envs", "env_kwargs", "normalize", "noise_type", "noise_std",
             "policy", "policy_kwargs", "vec_env_wrapper", "env_wrapper"}
#: rl-zoo3 keys this trainer does not implement.
_UNSUPPORTED = {"frame_stack", "callback", "monitor_kwargs",
                "replay_buffer_class", "replay_buffer_kwargs"}
#: The one ``vec_env_wrapper`` a config may name: rl-zoo3 then trains on the native
#: vector env (:func:`pam_gym.baselines.vec_env.native_vec_env`).
NATIVE_WRAPPER = "pam_gym.baselines.vec_env.native_vec_env"
_SCHEDULED = ("learning_rate", "clip_range", "clip_range_vf")
#: The one ``env_wrapper`` a config may name: the residual policy on PISMC.
RESIDUAL_WRAPPER = "pam_gym.baselines.residual.PISMCResidual"


class ConfigError(ValueError):
    """A hyperparameter file that cannot be used (the message says what and where)."""


@dataclass(frozen=True)
class TrainConfig:
    """The hyperparameters of one algorithm, split the way rl-zoo3 splits them.

    :param algo: ``ppo``, ``sac`` or ``td3``.
    :param path: the YAML file it came from.
    :param raw: the file's section for the env, unchanged (for the model card).
    :param n_timesteps: default training budget, env steps.
    :param n_envs: number of training envs.
    :param env_kwargs: ``gym.make`` keyword arguments.
    :param normalize: ``VecNormalize`` kwargs, or None for no normalisation.
    :param policy: SB3 policy name.
    :param policy_kwargs: evaluated ``policy_kwargs``.
    :param algo_kwargs: the remaining constructor arguments (schedules still as given).
    :param noise: ``(noise_type, noise_std)`` or None.
    :param native_wrapper: the file names :data:`NATIVE_WRAPPER` as rl-zoo3's
        ``vec_env_wrapper`` (it asks for the native vector env).
    :param residual: the residual's settings
        (:class:`pam_gym.baselines.residual.ResidualSpec`) when the file names
        :data:`RESIDUAL_WRAPPER` as ``env_wrapper``, else None.
    :param env_id: the env it trains on, the file's top-level key (``PAM-Track-v0`` or
        ``PAM-Joint-v0``).
    """

    algo: str
    path: str
    raw: dict[str, Any]
    n_timesteps: int
    n_envs: int
    env_kwargs: dict[str, Any]
    normalize: dict[str, Any] | None
    policy: str
    policy_kwargs: dict[str, Any]
    algo_kwargs: dict[str, Any] = field(default_factory=dict)
    noise: tuple[str, float] | None = None
    native_wrapper: bool = False
    residual: Any = None
    env_id: str = ENV_ID

    @property
    def policy_hz(self) -> float:
        """The agent's control rate, Hz: the residual's, else :func:`policy_hz_of` its
        ``env_kwargs``."""
        if self.residual is not None:
            return self.residual.policy_hz
        return policy_hz_of(self.env_kwargs, self.env_id)

    @property
    def error_integral(self) -> bool:
        """Whether the agent's observation has the error integral."""
        if self.residual is not None:
            return self.residual.error_integral
        return bool(self.env_kwargs.get("error_integral", False))

    @property
    def family(self) -> str:
        """The policy family the config trains (:mod:`pam_gym.baselines.families`): the
        residual family of its algorithm, else on PAM-Joint-v0 the joint family of its
        algorithm (``ppo_joint``, ``sac_joint``), else the algorithm.

        :raises ConfigError: a residual, or a joint agent, of an algorithm no family has.
        """
        from pam_gym.baselines.families import FAMILIES

        if self.env_id != ENV_ID:
            for fam in FAMILIES.values():
                if fam.env_id == self.env_id and fam.algo == self.algo:
                    return fam.name
            raise ConfigError(f"{self.path}: no policy family is {self.algo.upper()} on "
                              f"{self.env_id}; train it with --algo "
                              + ", ".join(f.algo for f in FAMILIES.values()
                                          if f.env_id == self.env_id))
        if self.residual is None:
            return self.algo

        for fam in FAMILIES.values():
            if fam.algo == self.algo and fam.residual_on == self.residual.base:
                return fam.name
        raise ConfigError(f"{self.path}: no policy family is a residual {self.algo.upper()} "
                          f"on {self.residual.base!r}; train it with --algo "
                          + ", ".join(f.algo for f in FAMILIES.values() if f.is_residual))


def policy_hz_of(env_kwargs: dict[str, Any], env_id: str = ENV_ID) -> float:
    """The rate, Hz, of an env made with ``gym.make(env_id, **env_kwargs)``: its
    ``control_hz``, else the env's own default (read from its signature, not copied)."""
    if "control_hz" in env_kwargs:
        return float(env_kwargs["control_hz"])
    return float(env_default(env_id, "control_hz"))


def residual_of_wrapper(wrapper: Any, where: str) -> Any:
    """The residual's settings from a config's ``env_wrapper`` (rl-zoo3's forms: the
    name, ``{name: kwargs}``, or a list of one of them), checked.

    :raises ConfigError: another wrapper, several, or bad arguments (a bound outside
        (0, 2.5] V, ...).
    """
    entries = wrapper if isinstance(wrapper, list) else [wrapper]
    if len(entries) != 1:
        raise ConfigError(f"{where}: env_wrapper lists {len(entries)} wrappers; pam-train "
                          f"takes only {RESIDUAL_WRAPPER!r}")
    entry = entries[0]
    if isinstance(entry, str):
        name, kwargs = entry, {}
    elif isinstance(entry, dict) and len(entry) == 1:
        ((name, kwargs),) = entry.items()
        kwargs = kwargs or {}
    else:
        name, kwargs = repr(entry), None
    if name != RESIDUAL_WRAPPER or not isinstance(kwargs, dict):
        raise ConfigError(f"{where}: env_wrapper = {wrapper!r}; pam-train takes only "
                          f"{RESIDUAL_WRAPPER!r} (the residual policy on PISMC) with its "
                          "arguments bound_v, policy_hz, error_integral")
    from pam_gym.baselines.residual import ResidualSpec

    unknown = sorted(set(kwargs) - {"bound_v", "policy_hz", "error_integral"})
    if unknown:
        raise ConfigError(f"{where}: env_wrapper {RESIDUAL_WRAPPER} has unknown "
                          f"argument(s) {', '.join(unknown)}; valid: bound_v, policy_hz, "
                          "error_integral")
    try:
        return ResidualSpec(**kwargs)
    except (TypeError, ValueError) as err:
        raise ConfigError(f"{where}: env_wrapper {RESIDUAL_WRAPPER}: {err}") from None


def default_config_path(algo: str) -> Path:
    """``baselines/hyperparams/<algo>.yml``."""
    return HYPERPARAMS_DIR / f"{algo}.yml"


def config_env_id(doc: Any, where: str) -> str:
    """The env id of an rl-zoo3 document: its one top-level key of
    :data:`pam_gym.baselines.train_envs.TRAIN_ENV_IDS` holding a mapping.

    :raises ConfigError: none of them, or several.
    """
    keys = [k for k in TRAIN_ENV_IDS if isinstance(doc, dict) and isinstance(doc.get(k), dict)]
    if len(keys) != 1:
        found = "both" if keys else "none"
        raise ConfigError(f"{where}: needs one top-level key, {ENV_ID!r} or "
                          f"{JOINT_ENV_ID!r}, holding the hyperparameters (rl-zoo3 format); "
                          f"it has {found}")
    return keys[0]


def load_config(algo: str, path: str | Path | None = None) -> TrainConfig:
    """Read the env section of an rl-zoo3 YAML file: its top-level key ``PAM-Track-v0``
    or ``PAM-Joint-v0`` (:func:`config_env_id`), which the config then trains on.

    :param algo: ``ppo``, ``sac`` or ``td3``.
    :param path: the YAML file (default :func:`default_config_path`).
    :raises ConfigError: missing file, missing env key, or a bad value.
    """
    if algo not in ALGOS:
        raise ConfigError(f"unknown algorithm {algo!r}; choose one of {', '.join(ALGOS)}")
    path = Path(path) if path is not None else default_config_path(algo)
    if not path.is_file():
        raise ConfigError(f"hyperparameter file {str(path)!r} does not exist")
    try:
        doc = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise ConfigError(f"{path}: not valid YAML ({' '.join(str(err).split())})") from None
    env_id = config_env_id(doc, str(path))
    return parse_config(algo, doc[env_id], str(path), env_id)


def _eval_expr(text: str, where: str) -> Any:
    """A config string read as data (:func:`pam_gym.baselines.safe_eval.literal`)."""
    from pam_gym.baselines.safe_eval import UnsafeExpressionError, literal

    try:
        return literal(text)
    except UnsafeExpressionError as err:
        raise ConfigError(f"{where}: cannot read {text!r}: {err}") from None


def parse_config(algo: str, section: dict[str, Any], path: str = "<dict>",
                 env_id: str = ENV_ID) -> TrainConfig:
    """Split one env section into a :class:`TrainConfig` (see the module table).

    :param env_id: the env the section is for (the file's top-level key).
    :raises ConfigError: an unsupported key or a bad value, or for ``PAM-Joint-v0`` a
        PAM-Track-v0-only option (:func:`pam_gym.baselines.train_envs.check_env_kwargs`).
    """
    try:
        check_env_id(env_id)
    except ValueError as err:
        raise ConfigError(f"{path}: {err}") from None
    hp = copy.deepcopy(section)
    bad = sorted(set(hp) & _UNSUPPORTED)
    if bad:
        raise ConfigError(f"{path}: key(s) {', '.join(bad)} are rl-zoo3 features pam-train "
                          "does not implement; remove them")
    try:
        n_timesteps = int(float(hp.get("n_timesteps", 0)))
        n_envs = int(hp.get("n_envs", 1))
    except (TypeError, ValueError):
        raise ConfigError(f"{path}: n_timesteps and n_envs must be numbers") from None
    if n_timesteps < 1 or n_envs < 1:
        raise ConfigError(f"{path}: n_timesteps = {n_timesteps} and n_envs = {n_envs} "
                          "must be >= 1")
    env_kwargs = dict(hp.get("env_kwargs") or {})
    if env_kwargs.get("reference", "random") != "random":
        raise ConfigError(f"{path}: env_kwargs.reference = {env_kwargs['reference']!r}; "
                          "agents train on the 'random' reference family only (the five "
                          "paper experiments are for evaluation)")
    env_kwargs["reference"] = "random"
    try:
        check_env_kwargs(env_id, env_kwargs, path, hp.get("env_wrapper"))
    except ValueError as err:
        raise ConfigError(str(err)) from None
    norm = hp.get("normalize", False)
    if isinstance(norm, str):
        norm = _eval_expr(norm, f"{path}: normalize")
    if norm is True:
        normalize: dict[str, Any] | None = {}
    elif norm is False or norm is None:
        normalize = None
    elif isinstance(norm, dict):
        normalize = dict(norm)
    else:
        raise ConfigError(f"{path}: normalize = {norm!r} must be true, false or a dict")
    if normalize is not None and "gamma" in hp:
        normalize["gamma"] = hp["gamma"]  # as rl-zoo3 does
    policy_kwargs = hp.get("policy_kwargs") or {}
    if isinstance(policy_kwargs, str):
        policy_kwargs = _eval_expr(policy_kwargs, f"{path}: policy_kwargs")
    if not isinstance(policy_kwargs, dict):
        raise ConfigError(f"{path}: policy_kwargs must evaluate to a dict")
    noise = None
    if hp.get("noise_type") is not None:
        kind = str(hp["noise_type"]).strip()
        if kind not in ("normal", "ornstein-uhlenbeck"):
            raise ConfigError(f"{path}: noise_type {kind!r} must be 'normal' or "
                              "'ornstein-uhlenbeck'")
        noise = (kind, float(hp.get("noise_std", 0.1)))
    wrapper = hp.get("vec_env_wrapper")
    if wrapper is not None and wrapper != NATIVE_WRAPPER:
        raise ConfigError(f"{path}: vec_env_wrapper = {wrapper!r}; pam-train takes only "
                          f"{NATIVE_WRAPPER!r} (the native vector env) or none")
    residual = None
    if hp.get("env_wrapper") is not None:
        residual = residual_of_wrapper(hp["env_wrapper"], path)
        if wrapper is not None:
            raise ConfigError(f"{path}: env_wrapper (the residual) and vec_env_wrapper "
                              "together: the native vector env would drop the residual; "
                              "drop vec_env_wrapper (pam-train trains the residual on its "
                              "own native vector env)")
        if env_kwargs.get("error_integral"):
            raise ConfigError(f"{path}: env_kwargs.error_integral is true, but PISMC reads "
                              "the env's nine-field observation; give the policy the "
                              "integral with the env_wrapper's error_integral: true instead")
        loop_hz = policy_hz_of(env_kwargs)
        ratio = loop_hz / residual.policy_hz
        if abs(ratio - round(ratio)) > 1e-6 * ratio or round(ratio) < 1:
            raise ConfigError(f"{path}: the env's control_hz {loop_hz:g} is not an integer "
                              f"multiple of the residual's policy_hz {residual.policy_hz:g}")
    algo_kwargs = {k: v for k, v in hp.items() if k not in _ZOO_KEYS}
    if "train_freq" in algo_kwargs and isinstance(algo_kwargs["train_freq"], list):
        algo_kwargs["train_freq"] = tuple(algo_kwargs["train_freq"])
    for key in _SCHEDULED:
        value = algo_kwargs.get(key)
        if isinstance(value, str):
            kind, _, x = value.partition("_")
            try:
                x0 = float(x)
            except ValueError:
                x0 = None
            if kind != "lin" or x0 is None:
                raise ConfigError(f"{path}: {key} = {value!r}; use a number or 'lin_<x>'")
    return TrainConfig(algo=algo, path=path, raw=section, n_timesteps=n_timesteps,
                       n_envs=n_envs, env_kwargs=env_kwargs, normalize=normalize,
                       policy=str(hp.get("policy", "MlpPolicy")), policy_kwargs=policy_kwargs,
                       algo_kwargs=algo_kwargs, noise=noise,
                       native_wrapper=wrapper is not None, residual=residual, env_id=env_id)


def linear_schedule(x0: float):  # noqa: ANN201 - SB3 takes any callable
    """``lin_<x0>``: progress_remaining (1 -> 0) times x0."""

    def schedule(progress_remaining: float) -> float:
        return progress_remaining * x0

    return schedule


def algo_arguments(cfg: TrainConfig, n_actions: int = 1) -> dict[str, Any]:
    """The SB3 constructor keyword arguments (schedules and action noise built)."""
    kwargs = dict(cfg.algo_kwargs)
    for key in _SCHEDULED:
        if isinstance(kwargs.get(key), str):
            kwargs[key] = linear_schedule(float(kwargs[key].partition("_")[2]))
    if cfg.noise is not None:
        from stable_baselines3.common.noise import (
            NormalActionNoise,
            OrnsteinUhlenbeckActionNoise,
        )

        kind, std = cfg.noise
        cls = NormalActionNoise if kind == "normal" else OrnsteinUhlenbeckActionNoise
        kwargs["action_noise"] = cls(mean=np.zeros(n_actions), sigma=std * np.ones(n_actions))
    kwargs["policy_kwargs"] = dict(cfg.policy_kwargs)
    return kwargs
