"""A trained SB3 policy as a controller: ``controllers.make("sac")`` and friends.

The agents act at ``policy_hz`` (100 Hz for the shipped ones, see
``baselines/hyperparams``), but the evaluation harness runs every controller at the
rig's 1 kHz. :class:`PolicyController` therefore DECIMATES: with
``N = round(1 / (policy_hz * dt_s))`` it asks the policy for a new action on calls
0, N, 2N, ... and holds it in between (zero-order hold, as the env holds an action
over its control period), and it rebuilds exactly the observation a ``policy_hz`` env
would have produced at that instant (:mod:`pam_gym.observation`):

==============  =========================================================================
field           at decision j (call k = j N)
==============  =========================================================================
x_meas, p_meas  the current (1 kHz) observation's values: the same sensor reading
x_ref .. j_ref  the current observation's: the reference at the same time t_k
error_meas      the current observation's (x_meas - x_ref)
v_meas          (x_meas(t_k) - x_meas(t_{k-N})) / (N dt_s), scaled and clipped; 0 at j = 0
u_prev          the policy's own previous action (0 at j = 0)
==============  =========================================================================

so the policy sees its training distribution. At ideal fidelity the rebuilt observations
equal those of a ``policy_hz`` env to float32 precision (``tests/test_baselines.py``).
The controller reads nothing but the observation passed to :meth:`act`.

A model is found from ``model_path`` by :func:`pam_gym.baselines.files.find_policy_files`:
a pam-train run folder or one of its zips (final, best, periodic or interrupted
checkpoint), a shipped folder ``baselines/policies/<algo>/`` (the default), an rl-zoo3
run folder ``logs/<algo>/PAM-Track-v0_<n>/``, or a bare SB3 zip with ``policy_hz`` and
``vecnormalize`` given. Everything is checked when the controller is built (the files,
the algorithm in the zip, the statistics of a model trained with ``VecNormalize``), so a
bad model fails before an episode runs. Building one needs the ``rl`` extra
(:func:`pam_gym.extras.require_extra`).
"""

from __future__ import annotations

import math
import pickle
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from pam_gym.baselines import POLICIES_DIR
from pam_gym.baselines.config import ALGOS
from pam_gym.baselines.files import find_policy_files
from pam_gym.extras import require_extra
from pam_gym.observation import (
    OBS_BOUNDS,
    OBS_SCALES,
    OBS_SIZE,
    OBS_U_PREV,
    OBS_V_MEAS,
    decode,
)

__all__ = [
    "PolicyController",
    "make_ppo",
    "make_sac",
    "make_td3",
]


class PolicyController:
    """A trained SB3 policy following :class:`pam_gym.controllers.base.Controller`.

    :param algo: ``ppo``, ``sac`` or ``td3``.
    :param model_path: a run folder (pam-train, rl-zoo3, shipped) or a model ``.zip``
        (default: the shipped ``baselines/policies/<algo>/``); see
        :mod:`pam_gym.baselines.files`.
    :param policy_hz: the agent's rate, Hz: required for a bare zip, otherwise read from
        the files (a different value is refused).
    :param vecnormalize: the ``VecNormalize`` statistics of a bare zip, or ``False`` if
        it was trained on raw observations; default: what the files say.
    :param deterministic: use the policy's mean action (default True).
    :raises ImportError: the ``rl`` extra is missing (the message says how to install it).
    :raises FileNotFoundError: no model there, or the statistics it needs are missing.
    :raises ValueError: a model of another algorithm, one that does not load, or a rate or
        normalisation that cannot be told or contradicts the files.
    """

    def __init__(self, algo: str, model_path: str | Path | None = None, *,
                 policy_hz: float | None = None,
                 vecnormalize: str | Path | bool | None = None,
                 deterministic: bool = True) -> None:
        if algo not in ALGOS:
            raise ValueError(f"unknown algorithm {algo!r}; choose one of {', '.join(ALGOS)}")
        require_extra("rl", f"controller {algo!r}")
        self.name = algo
        self.algo = algo
        self.files = find_policy_files(POLICIES_DIR / algo if model_path is None
                                       else model_path, policy_hz, vecnormalize)
        if self.files.algo is not None and self.files.algo != algo:
            raise ValueError(f"{str(self.files.model)!r} holds a {self.files.algo.upper()} "
                             f"model, not {algo.upper()}; use controllers.make("
                             f"{self.files.algo!r}, model_path=...) (pam-eval --controller "
                             f"{self.files.algo})")
        self.policy_hz = self.files.policy_hz
        self.deterministic = bool(deterministic)
        self.model = _load_model(algo, self.files.model)
        self.obs_rms, self._clip_obs, self._eps = _load_stats(self.files.vecnormalize)
        self.dt_s: float | None = None
        self.decimation = 1
        self.u_max_v = 2.5
        #: the last observation given to the policy (before normalisation), float32 (9,)
        self.policy_obs = np.zeros(OBS_SIZE, np.float32)
        self.decisions = 0
        self._k = 0
        self._x_last = 0.0
        self._action = np.zeros(1, np.float32)

    # --- the protocol -----------------------------------------------------------------
    def reset(self, *, dt_s: float, observation_space: gym.spaces.Box,
              action_space: gym.spaces.Box, u_max_v: float = 2.5) -> None:
        """Clear the state before an episode; see :class:`pam_gym.controllers.base.Controller`.

        :raises ValueError: spaces of the wrong shape, or a loop period that is not an
            integer fraction of the policy's period.
        """
        dt_s = float(dt_s)
        if not math.isfinite(dt_s) or dt_s <= 0.0:
            raise ValueError(f"{self.name}: dt_s = {dt_s!r} must be a positive period, s")
        if not isinstance(observation_space, gym.spaces.Box) or observation_space.shape != (
                OBS_SIZE,):
            raise ValueError(f"{self.name} needs the PAM-Track observation, a Box of shape "
                             f"({OBS_SIZE},), got {observation_space!r}")
        if not isinstance(action_space, gym.spaces.Box) or action_space.shape != (1,):
            raise ValueError(f"{self.name} needs a Box action space of shape (1,), got "
                             f"{action_space!r}")
        ratio = 1.0 / (self.policy_hz * dt_s)
        n = round(ratio)
        if n < 1 or abs(ratio - n) > 1e-6 * n:
            raise ValueError(
                f"{self.name}: the policy acts at {self.policy_hz:g} Hz; the loop's "
                f"{1.0 / dt_s:g} Hz must be an integer multiple of it (e.g. 1000 Hz)")
        self.dt_s = dt_s
        self.decimation = n
        self.u_max_v = float(u_max_v)
        self._low = float(action_space.low[0])
        self._high = float(action_space.high[0])
        self._k = 0
        self.decisions = 0
        self._x_last = 0.0
        self._action = np.zeros(1, np.float32)
        self.policy_obs = np.zeros(OBS_SIZE, np.float32)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The action for one (loop-rate) observation: float32, shape (1,), in [-1, 1]."""
        if self.dt_s is None:
            raise RuntimeError(f"{self.name}: call reset(dt_s=..., ...) before act()")
        obs = np.asarray(obs, dtype=np.float32)
        if obs.shape != (OBS_SIZE,):
            raise ValueError(f"{self.name}: one observation of shape ({OBS_SIZE},) "
                             f"expected, got {obs.shape}")
        if self._k % self.decimation == 0:
            x = decode(obs).x_meas
            p_obs = obs.copy()
            if self.decisions == 0:
                v = 0.0
            else:
                v = (x - self._x_last) / (self.decimation * self.dt_s) / OBS_SCALES[OBS_V_MEAS]
            bound = OBS_BOUNDS[OBS_V_MEAS]
            p_obs[OBS_V_MEAS] = min(max(v, -bound), bound)
            p_obs[OBS_U_PREV] = self._action[0]
            self._x_last = x
            self.policy_obs = p_obs
            self._action = self._policy_action(p_obs)
            self.decisions += 1
        self._k += 1
        return self._action.copy()

    # --- internals --------------------------------------------------------------------
    def _policy_action(self, p_obs: np.ndarray) -> np.ndarray:
        o = p_obs
        if self.obs_rms is not None:
            o = np.clip((p_obs - self.obs_rms.mean) / np.sqrt(self.obs_rms.var + self._eps),
                        -self._clip_obs, self._clip_obs).astype(np.float32)
        a, _ = self.model.predict(o, deterministic=self.deterministic)
        a = float(np.asarray(a).reshape(-1)[0])
        if not math.isfinite(a):
            raise FloatingPointError(f"{self.name} computed a non-finite action from {p_obs}")
        return np.array([min(max(a, self._low), self._high)], np.float32)

    def __repr__(self) -> str:
        return (f"PolicyController(algo={self.algo!r}, model={str(self.files.model)!r}, "
                f"policy_hz={self.policy_hz:g})")


def _load_model(algo: str, path: Path) -> Any:
    from stable_baselines3 import PPO, SAC, TD3

    cls = {"ppo": PPO, "sac": SAC, "td3": TD3}[algo]
    try:
        model = cls.load(path, device="cpu")
    except Exception as err:  # noqa: BLE001 - SB3 raises many kinds on a foreign zip
        raise ValueError(f"cannot load {str(path)!r} as a {algo.upper()} model: "
                         f"{type(err).__name__}: {' '.join(str(err).split())}") from None
    shape = getattr(model.observation_space, "shape", None)
    if shape != (OBS_SIZE,):
        raise ValueError(f"{str(path)!r} was trained on observations of shape {shape}; "
                         f"PAM-Track-v0 gives ({OBS_SIZE},)")
    return model


def _load_stats(path: Path | None) -> tuple[Any, float, float]:
    """(obs_rms or None, clip_obs, epsilon) from a pickled ``VecNormalize``."""
    if path is None:
        return None, math.inf, 0.0
    try:
        with path.open("rb") as f:
            vn = pickle.load(f)  # noqa: S301 - the user's own training output
    except Exception as err:  # noqa: BLE001 - any unpickling failure is a bad file
        raise ValueError(f"cannot read the VecNormalize statistics {str(path)!r}: "
                         f"{type(err).__name__}: {err}") from None
    if not hasattr(vn, "obs_rms") or not hasattr(vn, "clip_obs"):
        raise ValueError(f"{str(path)!r} holds a {type(vn).__name__}, not SB3 VecNormalize "
                         "statistics")
    if not getattr(vn, "norm_obs", False):
        return None, math.inf, 0.0
    if np.shape(vn.obs_rms.mean) != (OBS_SIZE,):
        raise ValueError(f"the statistics {str(path)!r} are for observations of shape "
                         f"{np.shape(vn.obs_rms.mean)}; PAM-Track-v0 gives ({OBS_SIZE},)")
    return vn.obs_rms, float(vn.clip_obs), float(vn.epsilon)


def make_ppo(model_path: str | Path | None = None, **kwargs: Any) -> PolicyController:
    """The shipped PPO agent, or the one at ``model_path`` (``controllers.make("ppo")``)."""
    return PolicyController("ppo", model_path, **kwargs)


def make_sac(model_path: str | Path | None = None, **kwargs: Any) -> PolicyController:
    """The shipped SAC agent, or the one at ``model_path`` (``controllers.make("sac")``)."""
    return PolicyController("sac", model_path, **kwargs)


def make_td3(model_path: str | Path | None = None, **kwargs: Any) -> PolicyController:
    """The shipped TD3 agent, or the one at ``model_path`` (``controllers.make("td3")``)."""
    return PolicyController("td3", model_path, **kwargs)
