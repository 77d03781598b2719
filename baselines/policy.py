"""A trained SB3 policy as a controller: ``controllers.make("sac")`` and friends.

Every policy family of :data:`pam_gym.baselines.families.FAMILIES` (``ppo``, ``sac``,
``td3``, ``ppo_rig``, ``pismc+ppo``, ...) is registered with a factory of this module
(:func:`make_policy`; ``make_<family>`` by name); the residual family builds
:class:`pam_gym.baselines.residual.ResidualController`, which reuses all of this with
PISMC underneath.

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
error_integral  only for an agent trained with ``error_integral=True``: the controller's
                own running sum ``I_j = I_{j-1} + e_j N dt_s`` of the current
                observation's error_meas ``e_j`` (``I_0 = 0``), clamped to +-10 mm s and
                scaled by 0.1 mm s as the env does (:mod:`pam_gym.observation`)
==============  =========================================================================

so the policy sees its training distribution (:class:`PolicyObservation` rebuilds it,
per rig; the residual policy reuses it).

A family of ``PAM-Joint-v0`` (``ppo_joint``, ``sac_joint``;
:attr:`pam_gym.baselines.families.PolicyFamily.env_id`) acts on the joint's shapes:
observations (11,) (:mod:`pam_gym.joint_observation`), actions (2,), both valves. Its
decimation is the same, and its rebuilt fields are the joint's: ``omega_meas`` from the
measured angle's difference over the policy period, scaled and clipped (0 at the first
decision), and ``u1_prev``, ``u2_prev`` the policy's own previous actions; the others
are the current observation's. A rig family is refused on the joint's spaces and a
joint family on the rig's (the message names the family to use), and a model whose
files say it was trained on the other env is refused when the controller is built.

At ideal fidelity the rebuilt observations equal those of a ``policy_hz`` env to
float32 precision (``tests/test_baselines.py``).
The controller reads nothing but the observations passed to :meth:`act` or
:meth:`act_batch`.

Batches (:class:`pam_gym.controllers.base.BatchController`): n rigs reset together
decide at the same calls; their observations are rebuilt and normalised as one (n, 9)
array and the policy runs once on the batch, through the compiled actor of
:mod:`pam_gym.baselines.actor` rather than ``model.predict``: torch's batched products
do not give a row the result it gets alone, the compiled actor does, so rig i of a batch
gets bit for bit the actions it gets through :meth:`act` (the case n = 1). The compiled
actor agrees with ``model.predict`` to float32 rounding (``tests/test_baselines.py``).

A model is found from ``model_path`` by :func:`pam_gym.baselines.files.find_policy_files`:
a pam-train run folder or one of its zips (final, best, periodic or interrupted
checkpoint), a shipped folder ``baselines/policies/<family>/`` or one of its seeds
``<family>/seed_<s>/`` (the default: the family's own agent, else its lowest seed), an
rl-zoo3 run folder ``logs/<algo>/PAM-Track-v0_<n>/``, or a bare SB3 zip with
``policy_hz`` and ``vecnormalize`` given. Everything is checked when the controller is
built (the files, the algorithm in the zip, the statistics of a model trained with
``VecNormalize``), so a bad model fails before an episode runs. Building one needs the ``rl`` extra
(:func:`pam_gym.extras.require_extra`).
"""

from __future__ import annotations

import math
import pickle
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from pam_gym.baselines.actor import compile_actor
from pam_gym.baselines.families import FAMILIES, PolicyFamily, get_family
from pam_gym.baselines.files import find_policy_files, shipped_model_folder
from pam_gym.controllers.base import (
    NonFiniteCommandError,
    act_one_rig,
    check_observation_batch,
    check_spaces,
)
from pam_gym.controllers.filters import check_batch_size
from pam_gym.extras import require_extra
from pam_gym.joint_observation import (
    JOINT_OBS_BOUNDS,
    JOINT_OBS_SCALES,
    JOINT_OBS_SIZE,
    OBS_OMEGA_MEAS,
    OBS_THETA_MEAS,
    OBS_U1_PREV,
    OBS_U2_PREV,
)
from pam_gym.observation import (
    ERROR_INTEGRAL_LIMIT,
    ERROR_INTEGRAL_SCALE,
    OBS_BOUNDS,
    OBS_ERROR_INTEGRAL,
    OBS_ERROR_MEAS,
    OBS_SCALES,
    OBS_SIZE,
    OBS_U_PREV,
    OBS_V_MEAS,
    OBS_X_MEAS,
    observation_size,
)

__all__ = [
    "JOINT_LAYOUT",
    "RIG_LAYOUT",
    "ObservationLayout",
    "PolicyController",
    "make_policy",
    "make_ppo",
    "make_sac",
    "make_td3",
]


class PolicyController:
    """A trained SB3 policy following :class:`pam_gym.controllers.base.Controller` and
    :class:`pam_gym.controllers.base.BatchController`.

    For n rigs (:meth:`reset_batch`, :meth:`act_batch`) every rig decides at the same
    calls (all rigs are reset together), the observations of the rigs deciding are
    rebuilt and normalised as one (n, 9) array, and the policy runs once on the batch
    through its compiled actor (:mod:`pam_gym.baselines.actor`), whose rows do not depend
    on each other: rig i gets, bit for bit, the actions it gets alone. :meth:`reset` and
    :meth:`act` are the case n = 1. A policy whose architecture the actor module does not
    compile (or ``deterministic=False``) runs ``model.predict`` one row at a time.

    :param family: a policy family of :data:`pam_gym.baselines.families.FAMILIES`
        (``ppo``, ``sac``, ``td3``, ``ppo_rig``, ...); its SB3 algorithm loads the model.
    :param model_path: a run folder (pam-train, rl-zoo3, shipped) or a model ``.zip``
        (default: the family's shipped agent, :func:`pam_gym.baselines.files.
        shipped_model_folder`: ``baselines/policies/<family>/``, else its lowest shipped
        seed); see :mod:`pam_gym.baselines.files`.
    :param policy_hz: the agent's rate, Hz: required for a bare zip, otherwise read from
        the files (a different value is refused).
    :param vecnormalize: the ``VecNormalize`` statistics of a bare zip, or ``False`` if
        it was trained on raw observations; default: what the files say.
    :param deterministic: use the policy's mean action (default True).
    :raises ImportError: the ``rl`` extra is missing (the message says how to install it).
    :raises FileNotFoundError: no model there (a family with nothing shipped: the message
        names its folder and the commands that train and ship it), or the statistics it
        needs are missing.
    :raises ValueError: not a family, a model of another algorithm, one that does not
        load, or a rate or normalisation that cannot be told or contradicts the files.
    """

    def __init__(self, family: str, model_path: str | Path | None = None, *,
                 policy_hz: float | None = None,
                 vecnormalize: str | Path | bool | None = None,
                 deterministic: bool = True) -> None:
        fam = get_family(family)
        require_extra("rl", f"controller {fam.name!r}")
        self.name = fam.name
        #: the row of :data:`pam_gym.baselines.families.FAMILIES`
        self.family: PolicyFamily = fam
        #: where the observation's fields are (the rig's or the joint's)
        self.layout: ObservationLayout = JOINT_LAYOUT if fam.is_joint else RIG_LAYOUT
        algo = self.algo = fam.algo
        self.files = find_policy_files(shipped_model_folder(fam.name) if model_path is None
                                       else model_path, policy_hz, vecnormalize)
        if self.files.algo is not None and self.files.algo != algo:
            env_id = self.files.env_id or fam.env_id
            use = next((f.name for f in FAMILIES.values() if f.algo == self.files.algo
                        and f.env_id == env_id and not f.is_residual), self.files.algo)
            raise ValueError(f"{str(self.files.model)!r} holds a {self.files.algo.upper()} "
                             f"model, not {algo.upper()}; use controllers.make("
                             f"{use!r}, model_path=...) (pam-eval --controller {use})")
        trained_on = self.files.env_id
        if trained_on is not None and trained_on != fam.env_id:
            fits = [f.name for f in FAMILIES.values()
                    if f.env_id == trained_on and f.algo == algo and not f.is_residual]
            raise ValueError(f"{str(self.files.model)!r} was trained on {trained_on} "
                             f"({self.files.layout} files), but {fam.name!r} is a "
                             f"{fam.env_id} family; load it with controllers.make("
                             f"{(fits or ['<a ' + trained_on + ' family>'])[0]!r}, "
                             "model_path=...)")
        self.policy_hz = self.files.policy_hz
        self.deterministic = bool(deterministic)
        sizes = self.observation_sizes()
        self.model = _load_model(algo, self.files.model, sizes)
        #: whether the agent sees the error integral (a field it rebuilds itself)
        self.error_integral = _error_integral(self.model, self.files, sizes)
        self._obs_size = int(self.model.observation_space.shape[0])
        #: the compiled deterministic actor, or None (then ``model.predict`` row by row)
        self.actor = compile_actor(self.model) if self.deterministic else None
        self.obs_rms, self._clip_obs, self._eps = _load_stats(self.files.vecnormalize, sizes)
        if self.obs_rms is not None and np.shape(self.obs_rms.mean) != (self._obs_size,):
            raise ValueError(f"the statistics {str(self.files.vecnormalize)!r} are for "
                             f"observations of shape {np.shape(self.obs_rms.mean)}, the model "
                             f"{str(self.files.model)!r} for ({self._obs_size},)")
        self._std = (None if self.obs_rms is None
                     else np.sqrt(self.obs_rms.var + self._eps))
        self.dt_s: float | None = None
        self.decimation = 1
        self.u_max_v = 2.5
        self._low, self._high = -1.0, 1.0  # the action space's, set again at each reset
        #: number of rigs of the last reset_batch (1 after reset)
        self.n = 0
        #: the last observation of each rig given to the policy (before normalisation),
        #: float32 (n, 9)
        self.policy_obs = np.zeros((0, self._obs_size), np.float32)
        self.decisions = 0
        self._k = 0
        n_act = self.layout.n_actions
        if tuple(getattr(self.model.action_space, "shape", ())) != (n_act,):
            raise ValueError(f"{str(self.files.model)!r} acts with shape "
                             f"{getattr(self.model.action_space, 'shape', None)}; "
                             f"{fam.name!r} ({fam.env_id}) needs ({n_act},)")
        self._rebuild = PolicyObservation(
            self.error_integral, self._obs_size - self.layout.size(self.error_integral),
            layout=self.layout)
        self._action = np.zeros((0, n_act), np.float32)

    def observation_sizes(self) -> dict[int, bool]:
        """The observation lengths a model of this controller may take -> whether that
        length has the error integral: 9 -> False, 10 -> True (a joint family: 11 ->
        False)."""
        if self.family.is_joint:
            return {JOINT_OBS_SIZE: False}
        return {OBS_SIZE: False, observation_size(True): True}

    # --- the protocols ------------------------------------------------------------------
    def reset_batch(self, n: int, *, dt_s: float, observation_space: gym.spaces.Box,
                    action_space: gym.spaces.Box, u_max_v: float = 2.5) -> None:
        """Clear the state of ``n`` rigs before their episodes; see
        :class:`pam_gym.controllers.base.BatchController`.

        :raises TypeError: ``n`` not an integer.
        :raises ValueError: ``n < 1``, spaces of the wrong shape, or a loop period that
            is not an integer fraction of the policy's period.
        """
        n = check_batch_size(n)
        dt_s = float(dt_s)
        if not math.isfinite(dt_s) or dt_s <= 0.0:
            raise ValueError(f"{self.name}: dt_s = {dt_s!r} must be a positive period, s")
        low, high = self._check_spaces(observation_space, action_space)
        ratio = 1.0 / (self.policy_hz * dt_s)
        decimation = round(ratio)
        if decimation < 1 or abs(ratio - decimation) > 1e-6 * decimation:
            raise ValueError(
                f"{self.name}: the policy acts at {self.policy_hz:g} Hz; the loop's "
                f"{1.0 / dt_s:g} Hz must be an integer multiple of it (e.g. 1000 Hz)")
        self.dt_s = dt_s
        self.decimation = decimation
        self.u_max_v = float(u_max_v)
        self._low, self._high = low, high
        self.n = n
        self._k = 0
        self.decisions = 0
        self._rebuild.reset(n, decimation * dt_s)
        self._action = np.zeros((n, self.layout.n_actions), np.float32)
        self.policy_obs = np.zeros((n, self._obs_size), np.float32)

    def _check_spaces(self, observation_space: Any, action_space: Any) -> tuple[Any, Any]:
        """The action bounds, after checking the spaces are those of the family's env.

        :raises ValueError: another env's spaces (the message names the family to use)
            or other shapes.
        """
        fam = self.family
        joint_like = (getattr(observation_space, "shape", None) == (JOINT_OBS_SIZE,)
                      and getattr(action_space, "shape", None) == (2,))
        if not fam.is_joint:
            if joint_like:
                raise ValueError(f"{self.name!r} is a {fam.env_id} agent (one valve, "
                                 "observation (9,)); these are PAM-Joint-v0's spaces: use "
                                 + " or ".join(repr(f.name) for f in FAMILIES.values()
                                               if f.is_joint and f.algo == fam.algo)
                                 + " on the joint")
            return check_spaces(self.name, observation_space, action_space)
        if not (isinstance(action_space, gym.spaces.Box) and action_space.shape == (2,)
                and isinstance(observation_space, gym.spaces.Box)
                and observation_space.shape == (JOINT_OBS_SIZE,)):
            rigs = [f.name for f in FAMILIES.values()
                    if f.env_id != fam.env_id and f.algo == fam.algo and not f.is_residual]
            raise ValueError(f"{self.name!r} is a {fam.env_id} agent: it needs the joint's "
                             f"spaces, a Box observation of shape ({JOINT_OBS_SIZE},) and a "
                             f"Box action of shape (2,), got {observation_space!r} and "
                             f"{action_space!r}; on PAM-Track-v0 use {rigs[0]!r}")
        return action_space.low.astype(np.float32), action_space.high.astype(np.float32)

    def reset(self, *, dt_s: float, observation_space: gym.spaces.Box,
              action_space: gym.spaces.Box, u_max_v: float = 2.5) -> None:
        """Clear the state before an episode of one rig: ``reset_batch(1, ...)``; see
        :class:`pam_gym.controllers.base.Controller`."""
        self.reset_batch(1, dt_s=dt_s, observation_space=observation_space,
                         action_space=action_space, u_max_v=u_max_v)

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        """The actions of all ``n`` rigs for one (loop-rate) observation each: (n, 9)
        in, (n, 1) float32 out, in the action space.

        :raises RuntimeError: before :meth:`reset_batch`.
        :raises NonFiniteCommandError: the policy's action for a rig is not finite.
        """
        if self.dt_s is None:
            raise RuntimeError(f"{self.name}: call reset_batch(n, dt_s=..., ...) before "
                               "act_batch()")
        if self.family.is_joint:
            return self._act(_joint_batch(obs, self.n, self.name))
        return self._act(check_observation_batch(obs, self.n, self.name))

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The action for one (loop-rate) observation: float32, shape (1,) ((2,) for a
        joint family), in [-1, 1]: ``act_batch(obs[None])[0]``."""
        if not self.family.is_joint:
            return act_one_rig(self, obs)
        if self.dt_s is None:
            raise RuntimeError(f"{self.name}: call reset(dt_s=..., ...) before act()")
        if self.n != 1:
            raise RuntimeError(f"{self.name} was reset for n = {self.n} joints: use "
                               "act_batch(obs) with one row per joint, or reset(...) for one")
        arr = obs if isinstance(obs, np.ndarray) else np.asarray(obs)
        if arr.shape != (JOINT_OBS_SIZE,):
            raise ValueError(f"{self.name}: one observation of shape ({JOINT_OBS_SIZE},) "
                             f"expected, got {arr.shape}; for a batch use reset_batch(n, "
                             "...) and act_batch(obs)")
        return self._act(_joint_batch(arr[None], 1, self.name))[0]

    # --- internals --------------------------------------------------------------------
    def _act(self, obs: np.ndarray) -> np.ndarray:
        if self._k % self.decimation == 0:
            p_obs = self._rebuild.rebuild(obs, self._action[:, 0] if self._action.shape[1] == 1
                                          else self._action)
            self.policy_obs = p_obs
            self.decisions += 1
            try:
                self._action = self._policy_actions(p_obs)
            except NonFiniteCommandError as err:
                # the other rigs' decision stands and their state moves on (protocol)
                self._action = err.actions
                self._k += 1
                raise
        self._k += 1
        return self._action.copy()

    def _policy_actions(self, p_obs: np.ndarray) -> np.ndarray:
        """The policy's actions for rebuilt observations (n, 9): (n, 1) float32 ((n, 11)
        and (n, 2) for a joint family), clipped to the action space."""
        o = p_obs
        if self.obs_rms is not None:
            o = np.clip((p_obs - self.obs_rms.mean) / self._std,
                        -self._clip_obs, self._clip_obs).astype(np.float32)
        if self.actor is not None:
            a = self.actor(np.ascontiguousarray(o))
        else:
            a = np.concatenate([np.asarray(self.model.predict(
                row[None], deterministic=self.deterministic)[0], np.float32).reshape(1, -1)
                for row in o])
        a = a[:, :self.layout.n_actions]
        bad = ~np.isfinite(a).all(axis=1)
        if bad.any():
            rigs = np.flatnonzero(bad)
            out = np.clip(a, self._low, self._high).astype(np.float32)
            raise NonFiniteCommandError(
                f"{self.name} computed a non-finite action ({a[rigs[0]].tolist()}) from "
                f"{p_obs[rigs[0]]} (rig {rigs[0]}; {rigs.size} of {a.shape[0]} rigs "
                "failed)", rigs, out)
        return np.clip(a, self._low, self._high).astype(np.float32)

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(family={self.name!r}, algo={self.algo!r}, "
                f"model={str(self.files.model)!r}, policy_hz={self.policy_hz:g})")


class ObservationLayout:
    """Where a policy observation's rebuilt fields are, and their scales (SI).

    :param n_fields: the env's observation length (without the error integral).
    :param position: the measured position's index (x_meas or theta_meas).
    :param velocity: the measured rate's index (v_meas or omega_meas).
    :param u_prev: the previous action's index, or a slice of them (the joint's two).
    :param n_actions: the action's length.
    :param position_scale: the position field's scale, SI.
    :param velocity_scale: the rate field's scale, SI.
    :param velocity_bound: the rate field's bound (scaled).
    :param with_integral: whether the env has an error integral option (the rig).
    """

    def __init__(self, n_fields: int, position: int, velocity: int, u_prev: int | slice,
                 n_actions: int, position_scale: float, velocity_scale: float,
                 velocity_bound: float, with_integral: bool) -> None:
        self.n_fields, self.position, self.velocity = n_fields, position, velocity
        self.u_prev, self.n_actions = u_prev, n_actions
        self.position_scale, self.velocity_scale = position_scale, velocity_scale
        self.velocity_bound, self.with_integral = velocity_bound, with_integral

    def size(self, error_integral: bool) -> int:
        """The observation's length, with the error integral if asked (rig only)."""
        return observation_size(error_integral) if self.with_integral else self.n_fields


#: PAM-Track-v0's observation (:mod:`pam_gym.observation`).
RIG_LAYOUT = ObservationLayout(OBS_SIZE, OBS_X_MEAS, OBS_V_MEAS, OBS_U_PREV, 1,
                               OBS_SCALES[OBS_X_MEAS], OBS_SCALES[OBS_V_MEAS],
                               OBS_BOUNDS[OBS_V_MEAS], True)
#: PAM-Joint-v0's observation (:mod:`pam_gym.joint_observation`).
JOINT_LAYOUT = ObservationLayout(JOINT_OBS_SIZE, OBS_THETA_MEAS, OBS_OMEGA_MEAS,
                                 slice(OBS_U1_PREV, OBS_U2_PREV + 1), 2,
                                 JOINT_OBS_SCALES[OBS_THETA_MEAS],
                                 JOINT_OBS_SCALES[OBS_OMEGA_MEAS],
                                 JOINT_OBS_BOUNDS[OBS_OMEGA_MEAS], False)


def _joint_batch(obs: Any, n: int, owner: str) -> np.ndarray:
    """A batch of joint observations as a float32/float64 array of shape (n, 11).

    :raises TypeError: another dtype. :raises ValueError: another shape or row count.
    """
    arr = obs if isinstance(obs, np.ndarray) else np.asarray(obs)
    if arr.dtype != np.float32 and arr.dtype != np.float64:
        raise TypeError(f"{owner}: observations must be float32 (the env's dtype) or "
                        f"float64, got dtype {arr.dtype}; pass the env's observation "
                        "unchanged")
    if arr.ndim != 2 or arr.shape != (n, JOINT_OBS_SIZE):
        raise ValueError(f"{owner}: act_batch takes a batch of shape ({n}, "
                         f"{JOINT_OBS_SIZE}) (n = {n} from reset_batch; PAM-Joint-v0's "
                         f"observation), got shape {arr.shape}")
    return arr


class PolicyObservation:
    """The observation a ``policy_hz`` env would give at a decision, rebuilt per rig from
    the loop-rate observation (the module table), for the plain policies and the residual
    one (:mod:`pam_gym.baselines.residual`, which appends PISMC's command).

    :param error_integral: add the error integral (the controller's own running sum).
    :param extra: trailing fields the caller fills (0, or 1 for the residual), zero here.
    :param layout: the env's fields (:data:`RIG_LAYOUT`, default, or
        :data:`JOINT_LAYOUT`).
    """

    def __init__(self, error_integral: bool, extra: int = 0,
                 layout: ObservationLayout = RIG_LAYOUT) -> None:
        self.error_integral = bool(error_integral)
        if self.error_integral and not layout.with_integral:
            raise ValueError("PAM-Joint-v0's observation has no error integral; pass "
                             "error_integral=False")
        self.layout = layout
        self.size = layout.size(self.error_integral) + int(extra)
        self.period = 0.0
        self._x_last = np.zeros(0)
        self._integral = np.zeros(0)
        self._fresh = np.zeros(0, dtype=bool)

    def reset(self, n: int, period_s: float) -> None:
        """Start n rigs' episodes; ``period_s`` is the policy's period, s."""
        self.period = float(period_s)
        self._x_last = np.zeros(n)
        self._integral = np.zeros(n)
        self._fresh = np.ones(n, dtype=bool)

    def reset_rows(self, rows: np.ndarray) -> None:
        """Start new episodes on some rigs only."""
        self._x_last[rows] = 0.0
        self._integral[rows] = 0.0
        self._fresh[rows] = True

    def rebuild(self, obs: np.ndarray, u_prev: np.ndarray,
                rows: np.ndarray | None = None) -> np.ndarray:
        """The policy's observations at a decision: (m, size) float32.

        :param obs: the loop-rate observations (m, 9) of the ``rows`` (default all;
            (m, 11) on the joint's layout).
        :param u_prev: each rig's previous policy action (m,) (0 at its first decision;
            (m, 2) on the joint's layout).
        """
        lay = self.layout
        sel = slice(None) if rows is None else rows
        obs = obs.astype(np.float32, copy=False)
        x = obs[:, lay.position].astype(np.float64) * lay.position_scale
        p_obs = np.zeros((obs.shape[0], self.size), np.float32)
        p_obs[:, :lay.n_fields] = obs
        period = self.period
        fresh = self._fresh[sel]
        v = (x - self._x_last[sel]) / period / lay.velocity_scale
        e = obs[:, OBS_ERROR_MEAS].astype(np.float64) * OBS_SCALES[OBS_ERROR_MEAS]
        integral = np.clip(self._integral[sel] + e * period, -ERROR_INTEGRAL_LIMIT,
                           ERROR_INTEGRAL_LIMIT)
        v = np.where(fresh, 0.0, v)  # 0 at a rig's first decision
        integral = np.where(fresh, 0.0, integral)
        if self.error_integral:
            p_obs[:, OBS_ERROR_INTEGRAL] = integral / ERROR_INTEGRAL_SCALE
        bound = lay.velocity_bound
        p_obs[:, lay.velocity] = np.clip(v, -bound, bound)
        p_obs[:, lay.u_prev] = u_prev
        self._integral[sel] = integral
        self._x_last[sel] = x
        self._fresh[sel] = False
        return p_obs


def _load_model(algo: str, path: Path, sizes: dict[int, bool] | None = None) -> Any:
    from stable_baselines3 import PPO, SAC, TD3

    cls = {"ppo": PPO, "sac": SAC, "td3": TD3}[algo]
    try:
        model = cls.load(path, device="cpu")
    except Exception as err:  # noqa: BLE001 - SB3 raises many kinds on a foreign zip
        raise ValueError(f"cannot load {str(path)!r} as a {algo.upper()} model: "
                         f"{type(err).__name__}: {' '.join(str(err).split())}") from None
    shape = getattr(model.observation_space, "shape", None)
    if sizes is None:  # a plain policy's
        sizes = {OBS_SIZE: False, observation_size(True): True}
    if shape not in {(k,) for k in sizes} and len(sizes) == 1:
        (size,) = sizes
        raise ValueError(f"{str(path)!r} was trained on observations of shape {shape}; "
                         f"this controller gives ({size},) (PAM-Joint-v0's observation); a "
                         "PAM-Track-v0 model loads with a rig family (e.g. 'ppo', 'sac')")
    if shape not in {(k,) for k in sizes}:
        without, with_ = (k for k, v in sorted(sizes.items(), key=lambda kv: kv[1]))
        raise ValueError(f"{str(path)!r} was trained on observations of shape {shape}; "
                         f"this controller gives ({without},), or ({with_},) with "
                         "error_integral=True")
    return model


def _error_integral(model: Any, files: Any, sizes: dict[int, bool]) -> bool:
    """Whether the model sees the error integral: its observation shape, checked against
    what its files say (:attr:`pam_gym.baselines.files.PolicyFiles.error_integral`)."""
    has = sizes[model.observation_space.shape[0]]
    if files.error_integral is not None and files.error_integral != has:
        said = "with" if files.error_integral else "without"
        raise ValueError(f"{str(files.model)!r} takes observations of shape "
                         f"{model.observation_space.shape}, but its files say it was trained "
                         f"{said} error_integral; the zip and its model card or config do not "
                         "belong together")
    return has


def _load_stats(path: Path | None, sizes: dict[int, bool]) -> tuple[Any, float, float]:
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
    if np.shape(vn.obs_rms.mean) not in {(k,) for k in sizes}:
        raise ValueError(f"the statistics {str(path)!r} are for observations of shape "
                         f"{np.shape(vn.obs_rms.mean)}; this controller's are "
                         + " or ".join(f"({k},)" for k in sorted(sizes)))
    return vn.obs_rms, float(vn.clip_obs), float(vn.epsilon)


def make_policy(family: str, model_path: str | Path | None = None,
                **kwargs: Any) -> PolicyController:
    """The shipped agent of ``family``, or the one at ``model_path``
    (``controllers.make(family)``; a residual family builds its own controller,
    :mod:`pam_gym.baselines.residual`).

    :raises ValueError: not a family (the message lists them); see :class:`PolicyController`.
    """
    fam = get_family(family)
    if model_path is None:
        model_path = shipped_model_folder(fam.name)  # nothing shipped: refused here
    if fam.is_residual:
        from pam_gym.baselines.residual import ResidualController

        return ResidualController(fam.name, model_path, **kwargs)
    return PolicyController(fam.name, model_path, **kwargs)


def __getattr__(name: str) -> Any:
    """``make_<family>`` for every family of the table (the factory
    :attr:`pam_gym.baselines.families.PolicyFamily.factory` names): ``make_ppo_rig``,
    ``make_pismc_ppo``, ..."""
    for fam in FAMILIES.values():
        if fam.factory.rpartition(":")[2] == name:
            def factory(model_path: str | Path | None = None, *, _family: str = fam.name,
                        **kwargs: Any) -> PolicyController:
                return make_policy(_family, model_path, **kwargs)

            factory.__name__ = name
            factory.__doc__ = (f"The shipped {fam.name!r} agent, or the one at model_path "
                               f"(``controllers.make({fam.name!r})``).")
            return factory
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def make_ppo(model_path: str | Path | None = None, **kwargs: Any) -> PolicyController:
    """The shipped PPO agent, or the one at ``model_path`` (``controllers.make("ppo")``)."""
    return PolicyController("ppo", model_path, **kwargs)


def make_sac(model_path: str | Path | None = None, **kwargs: Any) -> PolicyController:
    """The shipped SAC agent, or the one at ``model_path`` (``controllers.make("sac")``)."""
    return PolicyController("sac", model_path, **kwargs)


def make_td3(model_path: str | Path | None = None, **kwargs: Any) -> PolicyController:
    """The shipped TD3 agent, or the one at ``model_path`` (``controllers.make("td3")``)."""
    return PolicyController("td3", model_path, **kwargs)
