"""An SB3 ``VecEnv`` over the native vector env: n rigs, one compiled step, one process.

:class:`NativeVecEnv` is to :class:`pam_gym.vector_env.PAMTrackVectorEnv` what SB3's
``DummyVecEnv`` is to n scalar ``PAM-Track-v0`` envs, with the same numbers: made with
the same env arguments and seeded the same way (``seed(s)``: env i gets ``s + i``), it
returns bit for bit the observations, rewards, dones and ``infos`` of
``DummyVecEnv([lambda: gym.make("PAM-Track-v0", **kwargs)] * n)`` (one factory per env)
given the same actions, over any number of autoresets. So an agent trains to the same
weights on either (``tests/test_vec_env_sb3.py`` checks both), only faster: one
compiled call steps every env instead of a Python loop over n envs.

SB3's conventions, as ``DummyVecEnv`` of SB3 2.x keeps them:

- ``reset()`` returns the observations only. The seeds come from ``seed(s)`` (kept in
  ``_seeds``, used by the next ``reset()`` only) and the options from
  ``set_options({"reference": r})`` (per env, kept for later episodes as the scalar
  env keeps them); ``reset_infos`` holds each env's reset ``info``.
- ``step_async(actions)`` / ``step_wait()`` return ``(obs, rewards, dones, infos)``:
  rewards float32, ``dones = terminated | truncated``, ``infos`` a list of one dict per
  env (the scalar env's ``info``: ``t``, ``x``, ... as Python floats) with
  ``"TimeLimit.truncated"`` (truncated and not terminated) on every step.
- Autoreset in the same step (SB3's rule): an env whose episode ended returns the first
  observation of its next episode, with the last one in
  ``infos[i]["terminal_observation"]``, and the reward and ``info`` of its last step.
  The native env resets an env on the step AFTER it ended (Gymnasium's NEXT_STEP mode,
  that step ignoring its action); here the ended envs are reset right away instead,
  drawing their next episode from their own generator exactly as the scalar env's
  ``reset()`` does, so no step is lost and every action counts.

The rest of the ``VecEnv`` interface acts on the one native env: ``get_attr`` gives each
env's ``reference``, ``params`` and ``lab`` (the scalar env's attribute names), its
``observation_space`` and ``action_space`` (one env's), and otherwise the native env's
attribute, the same for every index; ``set_attr`` and ``env_method`` act on the native
env once, for all envs (a subset of indices is refused: the envs are one object);
``env_is_wrapped`` is False (no Gymnasium wrappers); ``render`` tiles the frames of the
first :data:`pam_gym.vector_env.MAX_RENDERED_ENVS` envs (``render_mode="rgb_array"``).

:class:`ResidualVecEnv` is the residual policy's training env on the same native env
(:mod:`pam_gym.baselines.residual`: n 1 kHz envs stepped ten times per policy step with
one batched PISMC inside), bit for bit a ``DummyVecEnv`` of the residual wrapper.

Wrap it as any VecEnv: ``VecMonitor`` for episode statistics (``DummyVecEnv`` users get
them from a ``Monitor`` per env), ``VecNormalize``, ``VecCheckNan``. Under rl-zoo3,
:func:`native_vec_env` is a ``vec_env_wrapper`` that swaps the ``DummyVecEnv`` rl-zoo3
builds for this one (docs/rl.md).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pam_gym.extras import require_extra

require_extra("rl", "pam_gym.baselines.vec_env")  # one line naming the install, not a traceback

from stable_baselines3.common.vec_env import VecEnv, VecMonitor  # noqa: E402
from stable_baselines3.common.vec_env.base_vec_env import (  # noqa: E402
    VecEnvIndices,
    VecEnvStepReturn,
)

from pam_gym.episode import draw_episode, fill_noise  # noqa: E402
from pam_gym.joint_kernel import INFO_KEYS as JOINT_INFO_KEYS  # noqa: E402
from pam_gym.joint_kernel import REPORT_SLOTS as JOINT_REPORT_SLOTS  # noqa: E402
from pam_gym.joint_kernel import read_batch_report as read_joint_report  # noqa: E402
from pam_gym.joint_kernel import step_batch as joint_step_batch  # noqa: E402
from pam_gym.joint_settings import draw_joint_episode  # noqa: E402
from pam_gym.joint_vector_env import PAMJointVectorEnv  # noqa: E402
from pam_gym.kernel import (  # noqa: E402
    INFO_KEYS,
    NOISE_BLOCK,
    NOISE_I,
    NONFINITE,
    REPORT_SLOTS,
    read_batch_report,
    simulation_error,
    step_batch,
)
from pam_gym.registration import ENV_ID, JOINT_ENV_ID  # noqa: E402
from pam_gym.vector_env import PAMTrackVectorEnv  # noqa: E402

__all__ = ["NATIVE_VEC_ENVS", "NativeJointVecEnv", "NativeVecEnv", "ResidualVecEnv",
           "make_native_vec_env", "make_residual_vec_env", "native_vec_env",
           "pin_torch_threads"]

#: ``get_attr`` names that differ per env: the scalar env's attribute -> the native
#: env's list of them.
_PER_ENV_ATTRS = {"reference": "references", "params": "plants", "lab": "labs"}
#: ``get_attr`` names answered with one env's space (the scalar env's, as DummyVecEnv).
_SINGLE_SPACES = {"observation_space": "single_observation_space",
                  "action_space": "single_action_space"}
#: Methods ``env_method`` refuses: the VecEnv's own reset and step drive the envs.
_DRIVING_METHODS = ("reset", "step")


class _SameStepVectorEnv(PAMTrackVectorEnv):
    """The native vector env, plus :meth:`reset_ended`: reset the envs that ended now.

    The native env resets an ended env at the start of its next ``step`` (NEXT_STEP);
    :meth:`reset_ended` does the same work at once for those envs only: draws each one's
    next episode from its own generator (:func:`pam_gym.episode.draw_episode`, as the
    native and the scalar env do) and runs the kernel's reset on them
    (:func:`pam_gym.kernel.step_batch` with their done flags set, the native env's own
    reset path), leaving every other env untouched.

    It works on the native env's internal arrays (``_sims``, ``_done``, ``_install``,
    ...), which have no public form for this: a change there shows in
    ``tests/test_vec_env_sb3.py``, which holds every step, reset and autoreset to a
    ``DummyVecEnv`` of scalar envs bit for bit.
    """

    def reset_ended(self) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """Reset every env that ended on the last step.

        :return: ``(idx, obs, info)``: the envs reset (int array), their first
            observations (len(idx), 9) float32 ((len(idx), 10) with the error integral)
            and their reset ``info`` (arrays of len(idx), SI units).
        """
        idx = np.flatnonzero(self._done)
        for i in idx:
            self._install(i, draw_episode(self._env_settings[i], self._ref_specs[i],
                                          self._rngs[i], self._noise[i]))
        m = idx.size
        sims = self._sims[idx]
        obs = np.empty((m, self.single_observation_space.shape[0]), dtype=np.float32)
        out = np.empty((len(REPORT_SLOTS), m))
        done = np.ones(m, dtype=bool)  # on entry: reset these
        step_batch(sims, self._params[idx], self._breaks[idx], self._coefs[idx],
                   self._sines[idx], self._sizes[idx], self._noise[idx], obs, np.zeros(m),
                   done, out, np.empty(m, dtype=bool), np.empty(m, dtype=bool),
                   np.empty(m, dtype=np.int64), 1)
        self._sims[idx] = sims
        self._done[idx] = False
        self._n_done = 0
        _, info = read_batch_report(out)
        for k, i in enumerate(idx[idx < self._n_rendered]):
            self._traces[i].clear()
            self._traces[i].push(float(info["t"][k]), float(info["x"][k]),
                                 float(info["x_ref"][k]))
        return idx, obs, info

    def step_rows(self, idx: np.ndarray, actions: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                             dict[str, np.ndarray]]:
        """Step the envs ``idx`` only (none of them ended), leaving the others as they
        are: each gets bit for bit what :meth:`step` gives it (the kernel computes every
        env on its own), its noise block refilled first when used up, as ``step`` does.

        :param idx: the envs (int array). :param actions: their actions (len(idx),) float.
        :return: ``(obs, rewards, terminated, truncated, info)`` of those envs.
        :raises SimulationError: an env's state became non-finite.
        """
        for i in idx:
            if self._sims[i, NOISE_I] >= NOISE_BLOCK:
                fill_noise(self._rngs[i], self._noise[i], bool(self._has_noise[i]))
                self._sims[i, NOISE_I] = 0.0
        m = idx.size
        sims = self._sims[idx]
        obs = np.empty((m, self.single_observation_space.shape[0]), dtype=np.float32)
        out = np.empty((len(REPORT_SLOTS), m))
        done = np.zeros(m, dtype=bool)
        terminated = np.empty(m, dtype=bool)
        truncated = np.empty(m, dtype=bool)
        status = np.empty(m, dtype=np.int64)
        n_flag, _ = step_batch(sims, self._params[idx], self._breaks[idx], self._coefs[idx],
                               self._sines[idx], self._sizes[idx], self._noise[idx], obs,
                               np.asarray(actions, np.float64), done, out, terminated,
                               truncated, status, 1)
        self._sims[idx] = sims
        self._done[idx] = done
        self._n_done = int(self._done.sum())
        self._n_flag = max(self._n_flag, 1)  # the next step() checks every noise block
        if n_flag:
            failed = np.flatnonzero(status & NONFINITE)
            if failed.size:
                self._needs_reset = True
                raise simulation_error(self._sims[idx[failed[0]]], f" in env {idx[failed[0]]}")
        rewards, info = read_batch_report(out)
        return obs, rewards, terminated, truncated, info


class _SameStepJointVectorEnv(PAMJointVectorEnv):
    """The joint's native vector env, plus :meth:`reset_ended`, as
    :class:`_SameStepVectorEnv` does it for the rig: the ended envs draw their next
    episode from their own generator (:func:`pam_gym.joint_settings.draw_joint_episode`)
    and the joint kernel's reset runs on them only
    (:func:`pam_gym.joint_kernel.step_batch` with their done flags set). It works on the
    joint env's internal arrays; ``tests/test_joint_rl.py`` holds it to a
    ``DummyVecEnv`` of scalar joint envs bit for bit.
    """

    def reset_ended(self) -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
        """Reset every env that ended on the last step.

        :return: ``(idx, obs, info)``: the envs reset (int array), their first
            observations (len(idx), 11) float32 and their reset ``info`` (arrays of
            len(idx), SI units).
        """
        idx = np.flatnonzero(self._done)
        for i in idx:
            self._install(i, draw_joint_episode(self._env_settings[i], self._ref_specs[i],
                                                self._rngs[i], self._noise[i]))
        m = idx.size
        sims = self._sims[idx]
        obs = np.empty((m, self.single_observation_space.shape[0]), dtype=np.float32)
        out = np.empty((len(JOINT_REPORT_SLOTS), m))
        done = np.ones(m, dtype=bool)  # on entry: reset these
        joint_step_batch(sims, self._params[idx], self._joints[idx], self._breaks[idx],
                         self._coefs[idx], self._sines[idx], self._sizes[idx],
                         self._noise[idx], obs, np.zeros((m, 2)), done, out,
                         np.empty(m, dtype=bool), np.empty(m, dtype=bool),
                         np.empty(m, dtype=np.int64), 1)
        self._sims[idx] = sims
        self._done[idx] = False
        self._n_done = 0
        _, info = read_joint_report(out)
        for k, i in enumerate(idx[idx < self._n_rendered]):
            self._traces[i].clear()
            self._traces[i].push(float(info["t"][k]), float(info["theta"][k]),
                                 float(info["theta_ref"][k]))
        return idx, obs, info


def _info_dicts(info: dict[str, np.ndarray],
                keys: tuple[str, ...] = INFO_KEYS) -> list[dict[str, Any]]:
    """One scalar-env ``info`` dict (Python floats) per env, from the batched ``info``
    (``keys``: the env's info keys, the rig's by default)."""
    columns = [info[key].tolist() for key in keys]
    return [dict(zip(keys, values, strict=True)) for values in zip(*columns, strict=True)]


class NativeVecEnv(VecEnv):
    """``num_envs`` ``PAM-Track-v0`` rigs as one SB3 ``VecEnv`` (see the module docs).

    :param num_envs: number of envs, >= 1.
    :param env_kwargs: the arguments of ``gym.make("PAM-Track-v0", ...)`` (``reference``,
        ``fidelity``, ``params``, ``control_hz``, ``randomize``, ``render_mode``,
        ``reward_weights``, ``random_duration_s``) and the native env's ``num_threads``;
        each env gets them all, as each scalar env of a ``DummyVecEnv`` would.
    :raises ValueError: a bad ``num_envs`` or argument (the native env's checks).
    """

    #: The env id whose scalar envs this VecEnv reproduces.
    env_id: str = ENV_ID
    #: The native vector env class (with ``reset_ended``).
    _vector_class: type = _SameStepVectorEnv
    #: The scalar env's ``info`` keys.
    _info_keys: tuple[str, ...] = INFO_KEYS
    #: ``get_attr`` names that differ per env -> the native env's list of them.
    _per_env_attrs: dict[str, str] = _PER_ENV_ATTRS

    def __init__(self, num_envs: int, **env_kwargs: Any) -> None:
        self.vector_env = self._vector_class(num_envs=num_envs, **env_kwargs)
        #: The reference each env keeps for its later episodes (for per-env options).
        self._references: list[Any] = [env_kwargs.get("reference", "random")] * num_envs
        self._actions: np.ndarray | None = None
        super().__init__(int(num_envs), self.vector_env.single_observation_space,
                         self.vector_env.single_action_space)

    # --- reset and step -----------------------------------------------------------------
    def reset(self) -> np.ndarray:
        """Reset every env with the seeds of ``seed()`` and the options of
        ``set_options()`` (each used once), as ``DummyVecEnv.reset``.

        :return: observations (num_envs, 9) float32.
        :raises ValueError: seeds given for some envs but not others (the native env
            seeds every env or none: call ``seed(s)``), or unknown options.
        """
        seeds = list(self._seeds)
        given = [s is not None for s in seeds]
        if any(given) and not all(given):
            missing = [i for i, g in enumerate(given) if not g]
            raise ValueError(f"seeds are set for some envs but not for env(s) {missing[:5]}; "
                             "the native vector env seeds every env or none: call "
                             "seed(s) (env i gets s + i) or set no seed")
        options, references = self._reset_options_for_native()
        obs, info = self.vector_env.reset(seed=seeds if all(given) else None,
                                          options=options)
        self._references = references
        self.reset_infos = _info_dicts(info, self._info_keys)
        self._reset_seeds()
        self._reset_options()
        return obs

    def _reset_options_for_native(self) -> tuple[dict[str, Any] | None, list[Any]]:
        """The native env's reset options for the per-env ``_options``, and each env's
        reference after the reset."""
        if not any(self._options):
            return None, self._references
        unknown = sorted({key for opt in self._options for key in opt} - {"reference"})
        if unknown:
            raise ValueError(f"unknown reset option(s) {unknown}; {self.env_id} takes only "
                             "{'reference': id or Reference}")
        references = [opt.get("reference", ref)
                      for opt, ref in zip(self._options, self._references, strict=True)]
        return {"reference": references}, references

    def step_async(self, actions: np.ndarray) -> None:
        """Keep the actions, (num_envs, 1) or (num_envs,), for :meth:`step_wait`."""
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        """Step every env (one compiled call) and reset those that ended (module docs).

        :return: ``(obs, rewards, dones, infos)``: (num_envs, 9) float32, (num_envs,)
            float32, (num_envs,) bool, a list of num_envs dicts.
        :raises ResetNeeded: before the first ``reset()``. :raises ValueError, TypeError:
            bad actions (nothing is stepped). :raises SimulationError: a non-finite state.
        """
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async(actions); call step(actions)")
        actions, self._actions = self._actions, None
        obs, rewards, terminated, truncated, info = self.vector_env.step(actions)
        dones = terminated | truncated
        infos = _info_dicts(info, self._info_keys)
        for entry, cut in zip(infos, (truncated & ~terminated).tolist(), strict=True):
            entry["TimeLimit.truncated"] = cut
        if dones.any():
            idx, first_obs, reset_info = self.vector_env.reset_ended()
            for i in idx:
                infos[i]["terminal_observation"] = obs[i].copy()
            obs[idx] = first_obs
            for i, entry in zip(idx, _info_dicts(reset_info, self._info_keys), strict=True):
                self.reset_infos[i] = entry
        return obs, rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        """Release the native env's renderers."""
        self.vector_env.close()

    # --- attributes and methods -----------------------------------------------------------
    def _indices(self, indices: VecEnvIndices) -> list[int]:
        """The indices as a checked list of env numbers."""
        out = list(self._get_indices(indices))
        for i in out:
            if isinstance(i, bool) or not isinstance(i, (int, np.integer)) or not (
                0 <= i < self.num_envs
            ):
                raise IndexError(f"env index {i!r} is not in [0, {self.num_envs}); pass None, "
                                 "an int or a list of them")
        return [int(i) for i in out]

    def _all_envs(self, indices: VecEnvIndices, what: str) -> list[int]:
        """The indices, which must cover every env (the native env is one object)."""
        idx = self._indices(indices)
        if sorted(set(idx)) != list(range(self.num_envs)):
            raise ValueError(f"{what} with indices {idx[:5]}{'...' if len(idx) > 5 else ''}: "
                             "the native vector env's envs are one object, so it acts on all "
                             "of them at once; pass indices=None")
        return idx

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """Each env's ``reference``, ``params`` or ``lab`` (current episode), one env's
        ``observation_space`` or ``action_space``, else the native env's attribute.

        :raises AttributeError: the native env has no such attribute.
        """
        idx = self._indices(indices)
        if attr_name in self._per_env_attrs:
            values = getattr(self.vector_env, self._per_env_attrs[attr_name])
            return [values[i] for i in idx]
        value = getattr(self.vector_env, _SINGLE_SPACES.get(attr_name, attr_name))
        return [value for _ in idx]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of the native env (for all envs; ``indices`` must be all).

        :raises ValueError: a subset of the envs, or a per-env attribute (``reference``:
            use ``set_options``; ``params``, ``lab``: make the env with them).
        """
        self._all_envs(indices, "set_attr")
        if attr_name in self._per_env_attrs or attr_name in _SINGLE_SPACES:
            raise ValueError(f"set_attr({attr_name!r}) would not change the envs; pass the "
                             "reference with set_options({'reference': r}) before reset(), "
                             "and params or fidelity when making the env")
        setattr(self.vector_env, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        """Call a method of the native env once; its result is given for each index.

        :raises ValueError: ``reset`` or ``step`` (use the VecEnv's own), or a subset of
            the envs.
        """
        if method_name in _DRIVING_METHODS:
            raise ValueError(f"env_method({method_name!r}): call the VecEnv's own "
                             f"{method_name}() instead; it drives every env")
        idx = self._all_envs(indices, f"env_method({method_name!r})")
        result = getattr(self.vector_env, method_name)(*method_args, **method_kwargs)
        return [result for _ in idx]

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """False for every env: the native env has no Gymnasium wrappers."""
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        """Frames (uint8 (400, 720, 3)) of the first ``MAX_RENDERED_ENVS`` envs."""
        if self.render_mode != "rgb_array":
            warnings.warn(f"The render mode is {self.render_mode}, but get_images() needs "
                          "'rgb_array'; make the env with render_mode='rgb_array'",
                          stacklevel=2)
            return [None for _ in range(self.num_envs)]
        return list(self.vector_env.render())


class NativeJointVecEnv(NativeVecEnv):
    """``num_envs`` ``PAM-Joint-v0`` joints as one SB3 ``VecEnv``: :class:`NativeVecEnv`
    on the joint's native vector env (:class:`pam_gym.joint_vector_env.PAMJointVectorEnv`),
    with the same conventions and the same guarantee: bit for bit SB3's ``DummyVecEnv``
    of scalar ``PAM-Joint-v0`` envs made with the same arguments and seeds (env i gets
    ``s + i``), over any number of autoresets; one compiled step for all envs.

    Observations (num_envs, 11) float32, actions (num_envs, 2); ``infos`` hold the scalar
    joint env's keys (``t``, ``theta``, ``theta_ref``, ...). ``get_attr`` gives each env's
    ``reference``, ``joint`` and ``lab`` (the scalar env's attribute names).

    :param num_envs: number of envs, >= 1.
    :param env_kwargs: the arguments of ``gym.make("PAM-Joint-v0", ...)``
        (:class:`pam_gym.joint_env.PAMJointEnv`) and the native env's ``num_threads``.
    """

    env_id = JOINT_ENV_ID
    _vector_class = _SameStepJointVectorEnv
    _info_keys = JOINT_INFO_KEYS
    _per_env_attrs = {"reference": "references", "joint": "joints", "lab": "labs"}


#: The SB3 VecEnv over each env's native vector env, by env id.
NATIVE_VEC_ENVS: dict[str, type[NativeVecEnv]] = {ENV_ID: NativeVecEnv,
                                                  JOINT_ENV_ID: NativeJointVecEnv}


def _native_class(env_id: str) -> type[NativeVecEnv]:
    """The :data:`NATIVE_VEC_ENVS` entry of ``env_id``.

    :raises ValueError: an env without one.
    """
    try:
        return NATIVE_VEC_ENVS[env_id]
    except (KeyError, TypeError):
        raise ValueError(f"env_id = {env_id!r} has no native SB3 VecEnv; choose one of "
                         f"{', '.join(NATIVE_VEC_ENVS)}") from None


def pin_torch_threads(n: int = 1) -> None:
    """Run torch on ``n`` threads, and keep it there once the native env runs in parallel.

    numba's OpenMP thread pool, started by the native env's first parallel step (or any
    numba thread call), sets GNU OpenMP's thread count, which torch shares: a
    ``torch.set_num_threads(1)`` made before it becomes ``NUMBA_NUM_THREADS`` (with
    numba 0.68's ``omp`` layer, 1 -> 2 on this project's 2-core machine; a test holds
    this), and torch's extra thread then competes with the env's for the cores.
    Starting the pool first (``numba.get_num_threads()``) and setting torch's count
    after keeps it.

    :param n: torch's intra-op threads, >= 1.
    """
    import numba
    import torch

    numba.get_num_threads()  # starts the pool (and its OpenMP setting) now, not later
    torch.set_num_threads(n)


def make_native_vec_env(n_envs: int, seed: int | None = None,
                        env_kwargs: dict[str, Any] | None = None,
                        monitor_file: str | Path | None = None,
                        env_id: str = ENV_ID) -> VecMonitor:
    """SB3's ``make_vec_env`` for the native env: a :class:`NativeVecEnv` (or, for
    ``env_id="PAM-Joint-v0"``, a :class:`NativeJointVecEnv`) in a ``VecMonitor``.

    The same envs, seeds and episode statistics as
    ``make_vec_env(env_id, n_envs, seed, env_kwargs)`` (a ``Monitor`` per scalar env
    in a ``DummyVecEnv``), in one process and one compiled step.

    :param n_envs: number of envs. :param seed: env i gets ``seed + i`` at the first
        reset (None: fresh entropy). :param env_kwargs: ``gym.make`` arguments.
    :param monitor_file: ``VecMonitor``'s csv file, or None for none.
    :param env_id: ``PAM-Track-v0`` (default) or ``PAM-Joint-v0`` (:data:`NATIVE_VEC_ENVS`).
    :raises ValueError: another env id.
    """
    venv = _native_class(env_id)(n_envs, **(env_kwargs or {}))
    if seed is not None:
        venv.seed(seed)
    return VecMonitor(venv, filename=None if monitor_file is None else str(monitor_file))


def native_vec_env(venv: VecEnv) -> VecEnv:
    """rl-zoo3's ``vec_env_wrapper``: the native env in place of rl-zoo3's ``DummyVecEnv``.

    rl-zoo3 builds its envs with ``make_vec_env`` (a ``DummyVecEnv`` of scalar envs, each
    in a ``Monitor``) and then applies ``vec_env_wrapper``. This one reads the env
    arguments (the ``gym.make`` kwargs in each env's spec), the seeds that
    ``make_vec_env`` set for the first reset and the ``Monitor`` log folder, closes the
    scalar envs and returns a :class:`NativeVecEnv` of as many envs, with the same
    arguments and seeds, in a ``VecMonitor`` writing ``<log folder>/native.monitor.csv``
    (rl-zoo3's per-env ``<i>.monitor.csv`` stay with their header only).

    :param venv: the ``DummyVecEnv`` of ``PAM-Track-v0`` (or ``PAM-Joint-v0``: then a
        :class:`NativeJointVecEnv`) envs rl-zoo3 made.
    :raises TypeError: not a ``DummyVecEnv`` of envs of one of those ids, of one set of
        arguments.
    """
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    if not isinstance(venv, DummyVecEnv):
        raise TypeError(f"native_vec_env wraps rl-zoo3's DummyVecEnv, not "
                        f"{type(venv).__name__}; use rl-zoo3's default --vec-env dummy")
    specs = [env.unwrapped.spec for env in venv.envs]
    ids = {getattr(spec, "id", None) for spec in specs}
    if len(ids) != 1 or next(iter(ids)) not in NATIVE_VEC_ENVS:
        raise TypeError(f"native_vec_env replaces {' or '.join(NATIVE_VEC_ENVS)} envs "
                        f"(all of one id) only; these are {sorted(ids, key=str)}")
    kwargs = dict(specs[0].kwargs)
    if any(spec.kwargs != kwargs for spec in specs):
        raise TypeError("native_vec_env needs every env made with the same arguments")
    seeds = list(venv._seeds)
    folder = None
    env0 = venv.envs[0]
    while env0 is not None and not isinstance(env0, Monitor):
        env0 = getattr(env0, "env", None)
    writer = getattr(env0, "results_writer", None)
    if writer is not None:
        folder = Path(writer.file_handler.name).parent
    venv.close()
    native = NATIVE_VEC_ENVS[specs[0].id](venv.num_envs, **kwargs)
    if all(s is not None for s in seeds):
        native._seeds = seeds
    return VecMonitor(native, filename=None if folder is None else str(folder / "native"))


class ResidualVecEnv(VecEnv):
    """``num_envs`` residual envs on PISMC as one SB3 ``VecEnv``: the native vector env
    at the loop rate (1 kHz), N = ``control_hz / policy_hz`` compiled steps per policy
    step, with one batched PISMC inside (:mod:`pam_gym.baselines.residual`).

    Bit for bit SB3's ``DummyVecEnv`` of
    :class:`pam_gym.baselines.residual.PISMCResidual` envs made with the same arguments
    and seeds (env i gets ``s + i``): the same observations, rewards (the env's summed
    over the N steps and divided by N, float32), dones, ``infos`` (the env's last
    ``info``, ``TimeLimit.truncated``, ``terminal_observation``) over any number of
    autoresets. An env whose episode ends inside a policy step is not stepped further
    in it (:meth:`_SameStepVectorEnv.step_rows` steps the others) and is reset at its
    end, as ``DummyVecEnv`` resets it. Seeds and options as :class:`NativeVecEnv`;
    attributes and methods are the native env's (``get_attr``, ``env_method``, ...).

    :param num_envs: number of envs. :param bound_v: the correction's bound, V.
    :param policy_hz: the policy's rate, Hz. :param error_integral: give the policy the
        error integral. :param env_kwargs: the loop-rate envs' arguments (as
        ``gym.make("PAM-Track-v0", ...)``; without ``error_integral``, PISMC reads the
        nine-field observation).
    :raises ValueError, TypeError: a bad bound, rate or env argument.
    """

    def __init__(self, num_envs: int, bound_v: float = 0.5, policy_hz: float = 100.0,
                 error_integral: bool = False, **env_kwargs: Any) -> None:
        from pam_gym.baselines.residual import (
            ResidualCore,
            ResidualSpec,
            residual_observation_space,
        )

        if env_kwargs.get("error_integral"):
            raise ValueError("the residual env's loop-rate envs give PISMC the nine-field "
                             "observation: pass error_integral to the residual, not in "
                             "env_kwargs")
        self.native = NativeVecEnv(num_envs, **env_kwargs)
        self.vector_env = self.native.vector_env
        self.spec_residual = ResidualSpec(bound_v, policy_hz, error_integral)
        self.core = ResidualCore(self.spec_residual)
        self._dt = 1.0 / self.vector_env._settings.control_hz
        self._reset_core()  # checks the rates now, not at the first reset
        self._base = np.zeros((int(num_envs), 1), np.float32)
        #: the actions applied over the last policy step, (steps, num_envs) float32
        self.applied = np.zeros((0, int(num_envs)), np.float32)
        self._actions: np.ndarray | None = None
        from gymnasium import spaces

        super().__init__(int(num_envs), residual_observation_space(error_integral),
                         spaces.Box(-1.0, 1.0, (1,), np.float32))

    def _reset_core(self) -> None:
        u_max = {float(p.u_max) for p in self.vector_env.plants}
        if len(u_max) != 1:
            raise ValueError(f"the envs' plants have different valve ranges u_max "
                             f"{sorted(u_max)}; one batched PISMC needs one")
        venv = self.vector_env
        self.core.reset(venv.num_envs, dt_s=self._dt,
                        observation_space=venv.single_observation_space,
                        action_space=venv.single_action_space, u_max_v=u_max.pop())

    def reset(self) -> np.ndarray:
        """Reset every env (seeds of ``seed()``, options of ``set_options()``, each used
        once) and PISMC; the policies' first observations (num_envs, size) float32."""
        self.native._seeds = list(self._seeds)
        self.native._options = list(self._options)
        obs = self.native.reset()
        self.reset_infos = self.native.reset_infos
        self._reset_seeds()
        self._reset_options()
        self._reset_core()
        self._base = self.core.base_actions(obs)
        self.applied = np.zeros((0, self.num_envs), np.float32)
        return self.core.observe(obs, self._base)

    def step_async(self, actions: np.ndarray) -> None:
        """Keep the corrections, (num_envs, 1) or (num_envs,), for :meth:`step_wait`."""
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        """One policy step of every env (class docs).

        :raises ValueError: actions of the wrong shape or not finite (nothing stepped).
        :raises NonFiniteCommandError: PISMC's command of an env is not finite.
        """
        from pam_gym.controllers.base import NonFiniteCommandError

        if self._actions is None:
            raise RuntimeError("step_wait() without step_async(actions); call step(actions)")
        actions, self._actions = self._actions, None
        n = self.num_envs
        a = np.asarray(actions, dtype=np.float32)
        if a.size != n:
            raise ValueError(f"actions of shape {a.shape}: pass ({n}, 1) or ({n},)")
        a = a.reshape(n, 1)
        if not np.isfinite(a).all():
            raise ValueError("an action is not finite; pass numbers in [-1, 1]")
        core, venv, steps = self.core, self.vector_env, self.core.decimation
        core.hold(a)
        total = np.zeros(n)
        running = np.ones(n, dtype=bool)
        terminated = np.zeros(n, dtype=bool)
        truncated = np.zeros(n, dtype=bool)
        terminal: dict[int, np.ndarray] = {}
        last_info: dict[str, np.ndarray] = {}
        obs = np.zeros((n, venv.single_observation_space.shape[0]), np.float32)
        base = self._base
        applied = []
        for i in range(steps):
            u = core.applied(base)
            bad = np.flatnonzero(running & ~np.isfinite(u[:, 0]))
            if bad.size:
                raise NonFiniteCommandError(f"PISMC's command for env {bad[0]} is not finite",
                                            bad, u)
            applied.append(u[:, 0])
            if running.all():
                obs, r, te, tr, info = venv.step(u)
                rows = slice(None)
            else:
                rows = np.flatnonzero(running)
                o, r, te, tr, info = venv.step_rows(rows, u[rows, 0])
                obs[rows] = o
            total[rows] += r
            for key in INFO_KEYS:
                last_info.setdefault(key, np.zeros(n))[rows] = info[key]
            ended = np.zeros(n, dtype=bool)
            ended[rows] = te | tr
            if ended.any():
                idx = np.flatnonzero(ended)
                terminated[idx] = _scatter(te, rows, n)[idx]
                truncated[idx] = _scatter(tr, rows, n)[idx]
                for k, row in zip(idx, core.observe(obs, base, idx), strict=True):
                    terminal[int(k)] = row
                running &= ~ended
                if not running.any():
                    break
            if i < steps - 1:
                base = core.base_actions(obs)
        self.applied = np.array(applied, np.float32)
        dones = terminated | truncated
        infos = _info_dicts(last_info)
        for k, entry in enumerate(infos):
            entry["TimeLimit.truncated"] = bool(truncated[k] and not terminated[k])
        if dones.any():
            idx, first_obs, reset_info = venv.reset_ended()
            obs[idx] = first_obs
            core.reset_rows(idx)
            for k, entry in zip(idx, _info_dicts(reset_info), strict=True):
                self.reset_infos[k] = entry
                infos[k]["terminal_observation"] = terminal[int(k)]
        self._base = core.base_actions(obs)
        p_obs = core.observe(obs, self._base)
        return p_obs, (total / steps).astype(np.float32), dones, infos

    def close(self) -> None:
        """Release the native env's renderers."""
        self.native.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """As :meth:`NativeVecEnv.get_attr`, but this env's own spaces."""
        if attr_name in ("observation_space", "action_space"):
            return [getattr(self, attr_name) for _ in self._get_indices(indices)]
        return self.native.get_attr(attr_name, indices)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """:meth:`NativeVecEnv.set_attr`."""
        self.native.set_attr(attr_name, value, indices)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        """:meth:`NativeVecEnv.env_method`."""
        return self.native.env_method(method_name, *method_args, indices=indices,
                                      **method_kwargs)

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        """False for every env (the residual is this VecEnv, not a Gymnasium wrapper)."""
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        """:meth:`NativeVecEnv.get_images`."""
        return self.native.get_images()


def _scatter(values: np.ndarray, rows: Any, n: int) -> np.ndarray:
    """``values`` of the ``rows`` (a slice of all, or indices) as an array of all n."""
    out = np.zeros(n, dtype=values.dtype)
    out[rows] = values
    return out


def make_residual_vec_env(n_envs: int, seed: int | None = None,
                          env_kwargs: dict[str, Any] | None = None,
                          residual: dict[str, Any] | None = None,
                          monitor_file: str | Path | None = None) -> VecMonitor:
    """:func:`make_native_vec_env` for the residual: a :class:`ResidualVecEnv` in a
    ``VecMonitor``.

    :param residual: ``bound_v``, ``policy_hz``, ``error_integral`` (the wrapper's
        arguments in the config's ``env_wrapper``).
    """
    venv = ResidualVecEnv(n_envs, **(residual or {}), **(env_kwargs or {}))
    if seed is not None:
        venv.seed(seed)
    return VecMonitor(venv, filename=None if monitor_file is None else str(monitor_file))
