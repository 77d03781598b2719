"""The native vector env of ``PAM-Joint-v0``: n joints stepped by one compiled call.

``gym.make_vec("PAM-Joint-v0", num_envs=n, vectorization_mode="vector_entry_point")``
builds :class:`PAMJointVectorEnv`. Each env is exactly a
:class:`pam_gym.joint_env.PAMJointEnv`: the same compiled kernel
(:func:`pam_gym.joint_kernel.step_batch` runs the phases of
:func:`pam_gym.joint_kernel.step_one` for every env, on as many threads as
:class:`pam_gym.threads.ThreadPolicy` chooses), its own ``numpy.random.Generator``
drawing its episodes in the same order (:func:`pam_gym.joint_settings.draw_joint_episode`),
its own reference, joint and noise block. So env i of a vector env reset with
``seed=s`` produces bit for bit the observations, rewards and info of a scalar env reset
with ``seed=s + i`` and given the same actions (and, after an autoreset, of that scalar
env reset again without a seed). :func:`throughput` measures its env-steps per second.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from pam_gym.episode import fill_noise
from pam_gym.inputs import check_reset_options, vector_seeds
from pam_gym.joint import CO_CONTRACTION_PA, JointParams
from pam_gym.joint_inputs import joint_vector_actions
from pam_gym.joint_kernel import (
    INFO_KEYS,
    N_SIM,
    NOISE_BLOCK,
    NOISE_COLUMNS,
    NOISE_I,
    NONFINITE,
    REPORT_SLOTS,
    configure,
    read_batch_report,
    read_report,
    simulation_error,
    step_batch,
)
from pam_gym.joint_lab import JointLabConfig
from pam_gym.joint_observation import DEFAULT_REWARD_WEIGHTS, joint_observation_bounds
from pam_gym.joint_randomization import JointRandomization
from pam_gym.joint_render import JointRenderer
from pam_gym.joint_settings import (
    JointEpisode,
    JointSettings,
    draw_joint_episode,
    resolve_joint_reference_spec,
    resolve_joint_settings,
)
from pam_gym.params import PAMParams
from pam_gym.references import DEFAULT_MAX_REST_S, Reference
from pam_gym.render import RENDER_FPS, TRACE_S, TraceBuffer
from pam_gym.threads import ThreadPolicy
from pam_gym.vector_env import MAX_RENDERED_ENVS, _first_nonfinite

__all__ = ["PAMJointVectorEnv", "throughput"]


def _settings_per_env(n: int, fidelity: Any, params: Any, *common: Any) -> list[JointSettings]:
    """The checked settings of each env: ``fidelity`` and ``params`` are one value for
    all envs or a list or tuple of ``n`` (a dict of overrides is one value)."""
    per_env = {}
    for name, value in (("fidelity", fidelity), ("params", params)):
        if isinstance(value, (list, tuple)):
            if len(value) != n:
                raise ValueError(f"{name} is a sequence of {len(value)}; pass one value for all "
                                 f"envs or a sequence of num_envs = {n}")
            per_env[name] = value
    if not per_env:
        return [resolve_joint_settings(fidelity, params, *common)] * n
    made: dict[tuple[int, int], JointSettings] = {}
    out = []
    for i in range(n):
        f = per_env["fidelity"][i] if "fidelity" in per_env else fidelity
        p = per_env["params"][i] if "params" in per_env else params
        key = (id(f), id(p))
        if key not in made:
            try:
                made[key] = resolve_joint_settings(f, p, *common)
            except ValueError as err:
                raise ValueError(f"env {i}: {err}") from None
        out.append(made[key])
    return out


class PAMJointVectorEnv(VectorEnv):
    """``num_envs`` independent ``PAM-Joint-v0`` joints in one batched, parallel env.

    Arguments are those of :class:`pam_gym.joint_env.PAMJointEnv` (whose docstring is the
    manual) plus ``num_envs`` and ``num_threads``. Spaces are the scalar env's, batched:
    actions (n, 2) in [-1, 1], observations (n, 11) float32; rewards (n,) float64;
    ``info`` is a dict of (n,) float64 arrays with the scalar env's keys (``t``,
    ``theta``, ``theta_dot``, ``pressure1``, ``pressure2``, ``theta_ref``, ``voltage1``,
    ``voltage2``, ``spool_voltage1``, ``spool_voltage2``) and all-True masks ``_t``, ... .

    - Autoreset: NEXT_STEP, as PAM-Track-v0's vector env: an env that ended is reset by
      the next ``step``, which returns its first observation with reward 0 and
      terminated = truncated = False (its action is ignored).
    - Seeding: ``reset(seed=s)`` seeds env i with ``s + i``, or pass a list of
      ``num_envs`` seeds. Each env draws from its own Generator.
    - ``reset(options={"reference": r})`` sets every env's reference; ``r`` may be one
      id or Reference, or a sequence of ``num_envs``.
    - Joints per env: ``params`` and ``fidelity`` may each be a list or tuple of
      ``num_envs`` values (env i gets entry i; with ``randomize`` each env draws around its
      own joint). Each entry is checked as the scalar env checks it (a ``ValueError``
      names the env).
    - Actions: real numbers of shape (num_envs, 2); anything else is a ``TypeError`` or
      ``ValueError`` and a refused ``step`` changes nothing.
    - ``render_mode="rgb_array"``: ``render()`` returns a tuple of frames of the first
      ``pam_gym.vector_env.MAX_RENDERED_ENVS`` envs.
    - Threads: ``num_threads=None`` (default) chooses before every step
      (:mod:`pam_gym.threads`), an integer fixes it; results are the same bit for bit
      whatever the count; ``last_step_threads`` is the count the last step used.

    Attributes per env (lists, current episode): ``references``, ``joints``, ``labs``.
    """

    metadata = {
        "render_modes": ["rgb_array"],
        "render_fps": RENDER_FPS,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    def __init__(
        self,
        num_envs: int = 1,
        reference: str | Reference = "random",
        fidelity: str | JointLabConfig | Sequence[str | JointLabConfig] = "lab",
        params: JointParams | Mapping[str, Any] | str | PAMParams | Sequence[Any] | None = None,
        control_hz: float = 1000.0,
        randomize: bool | JointRandomization = False,
        render_mode: str | None = None,
        reward_weights: tuple[float, float] = DEFAULT_REWARD_WEIGHTS,
        random_duration_s: float = 10.0,
        random_max_rest_s: float = DEFAULT_MAX_REST_S,
        co_contraction_pa: float = CO_CONTRACTION_PA,
        num_threads: int | None = None,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or (
                num_envs < 1):
            raise ValueError(f"num_envs = {num_envs!r} must be an integer >= 1, e.g. "
                             "num_envs=64")
        n = int(num_envs)
        self._policy = ThreadPolicy(num_threads)
        self._timed = self._policy.timed(n)
        self._env_settings = _settings_per_env(
            n, fidelity, params, control_hz, randomize, reward_weights, random_duration_s,
            random_max_rest_s, co_contraction_pa)
        self._settings = self._env_settings[0]
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode = {render_mode!r} is not supported by the vector "
                             "env; pass None or 'rgb_array'")
        self.num_envs = n
        self.render_mode = render_mode
        self.single_action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.action_space = batch_space(self.single_action_space, n)
        bounds = joint_observation_bounds()
        self.single_observation_space = spaces.Box(-bounds, bounds, bounds.shape, np.float32)
        self.observation_space = batch_space(self.single_observation_space, n)

        self._ref_specs = self._resolve_references(reference)
        self._rngs: list[np.random.Generator] | None = None
        #: Current episode of each env: reference, joint and lab.
        self.references: list[Reference | None] = [None] * n
        self.joints: list[JointParams] = [s.joint for s in self._env_settings]
        self.labs: list[JointLabConfig] = [s.lab for s in self._env_settings]

        self._sims = np.zeros((n, N_SIM))
        self._params = np.tile(self._settings.joint.muscle.as_array(), (n, 1))
        self._joints = np.tile(self._settings.joint.as_array(), (n, 1))
        self._breaks = np.zeros((n, 2))
        self._coefs = np.zeros((n, 1, 8))
        self._sines = np.zeros((n, 1, 3))
        self._sizes = np.zeros((n, 3), dtype=np.int64)
        self._noise = np.zeros((n, NOISE_BLOCK, NOISE_COLUMNS))
        self._has_noise = np.zeros(n, dtype=bool)
        self._done = np.zeros(n, dtype=bool)
        self._status = np.zeros(n, dtype=np.int64)
        self._n_flag = 0
        self._n_done = 0
        self._needs_reset = True
        mask = np.ones(n, dtype=bool)
        mask.setflags(write=False)
        self._masks = {f"_{key}": mask for key in INFO_KEYS}
        self._n_rendered = min(n, MAX_RENDERED_ENVS) if render_mode is not None else 0
        self._traces = [TraceBuffer(max(1, round(TRACE_S * self._settings.control_hz)))
                        for _ in range(self._n_rendered)]
        self._renderers: list[JointRenderer] | None = None

    @property
    def last_step_threads(self) -> int:
        """Threads the last step used."""
        return self._policy.last

    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every env; see the class docstring for ``seed`` and ``options``.

        :raises TypeError: a seed that is not an integer, options that are not a dict.
        :raises ValueError: a seed out of range or a list of the wrong length, an unknown
            option or reference. A refused reset changes nothing.
        """
        n = self.num_envs
        seeds = vector_seeds(seed, n)
        options = check_reset_options(options)
        specs = self._ref_specs
        if "reference" in options:
            specs = self._resolve_references(options["reference"])
        super().reset(seed=seeds[0] if seeds is not None else None)
        if seeds is not None:
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        elif self._rngs is None:
            master = int(np.random.SeedSequence().entropy) % (2**63)
            self._rngs = [seeding.np_random(master + i)[0] for i in range(n)]
        self._ref_specs = specs
        for i in range(n):
            self._install(i, draw_joint_episode(self._env_settings[i], specs[i], self._rngs[i],
                                                self._noise[i]))
        self._done[:] = True  # step_batch resets every env whose done flag is set
        obs, _, _, _, info = self._run(np.zeros((n, 2)))
        self._needs_reset = False
        for trace in self._traces:
            trace.clear()
        self._record_traces(info)
        return obs, info

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every env (NEXT_STEP autoreset of those that ended last step).

        :param actions: real numbers of shape (num_envs, 2), in [-1, 1] (clipped).
        :raises TypeError: not real numbers. :raises ValueError: NaN or inf, another
            shape (nothing is stepped). :raises SimulationError: a non-finite state.
        """
        a = joint_vector_actions(actions, self.num_envs)
        bad = _first_nonfinite(a.reshape(-1))
        if bad >= 0:
            raise ValueError(f"action of env {bad // 2} = {a[bad // 2].tolist()!r} is not "
                             "finite; pass numbers in [-1, 1] (finite values outside are "
                             "clipped). No env was stepped.")
        if self._needs_reset:
            raise ResetNeeded("call reset() before step() (also after a SimulationError)")
        resetting = None
        if self._n_done:
            resetting = self._done.copy()
            for i in np.flatnonzero(self._done):
                self._install(i, draw_joint_episode(self._env_settings[i], self._ref_specs[i],
                                                    self._rngs[i], self._noise[i]))
        if self._n_flag:
            idx = np.flatnonzero((self._sims[:, NOISE_I] >= NOISE_BLOCK) & ~self._done)
            for i in idx:
                fill_noise(self._rngs[i], self._noise[i], bool(self._has_noise[i]))
                self._sims[i, NOISE_I] = 0.0
        result = self._run(a)
        if self._traces:
            if resetting is not None:
                for i in np.flatnonzero(resetting[: self._n_rendered]):
                    self._traces[i].clear()
            self._record_traces(result[4])
        return result

    def render(self) -> tuple[np.ndarray, ...] | None:
        """Frames (uint8 (400, 720, 3)) of the first ``MAX_RENDERED_ENVS`` envs."""
        if self.render_mode is None:
            return None
        if self._renderers is None:
            self._renderers = [JointRenderer(self.joints[i], trace_s=TRACE_S)
                               for i in range(self._n_rendered)]
        frames = []
        for i, renderer in enumerate(self._renderers):
            renderer.set_joint(self.joints[i])
            _, info = read_report(self._sims[i])
            frames.append(renderer.draw(info["t"], info["theta"], info["theta_ref"],
                                        info["pressure1"], info["pressure2"], info["voltage1"],
                                        info["voltage2"], self._traces[i].samples()))
        return tuple(frames)

    def close_extras(self, **kwargs: Any) -> None:
        """Release the renderers' figures."""
        for renderer in self._renderers or ():
            renderer.close()
        self._renderers = None

    def _resolve_references(self, new_ref: Any) -> list[str | Reference]:
        n = self.num_envs
        if isinstance(new_ref, (list, tuple)):
            if len(new_ref) != n:
                raise ValueError(f"reference is a sequence of {len(new_ref)}; pass one "
                                 f"reference for all envs or a sequence of num_envs = {n}")
            return [resolve_joint_reference_spec(r, s)
                    for r, s in zip(new_ref, self._env_settings, strict=True)]
        if all(s is self._settings for s in self._env_settings):
            return [resolve_joint_reference_spec(new_ref, self._settings)] * n
        return [resolve_joint_reference_spec(new_ref, s) for s in self._env_settings]

    def _install(self, i: int, episode: JointEpisode) -> None:
        """Write env i's new episode into the batched arrays."""
        s = self._settings
        self._params[i] = episode.joint.muscle.as_array()
        self._joints[i] = episode.joint.as_array()
        configure(self._sims[i], self._params[i], self._joints[i], episode.lab, s.control_hz,
                  s.reward_weights, episode.n_steps, episode.rest)
        ref = episode.reference
        nb, nk, ns = ref.breaks.shape[0], ref.coefs.shape[0], ref.sines.shape[0]
        self._ensure_capacity(nb, nk, ns)
        self._breaks[i, :nb] = ref.breaks
        self._coefs[i, :nk] = ref.coefs
        self._sines[i, :ns] = ref.sines
        self._sizes[i] = (nb, nk, ns)
        self._has_noise[i] = episode.has_noise
        self.references[i] = ref
        self.joints[i] = episode.joint
        self.labs[i] = episode.lab

    def _ensure_capacity(self, nb: int, nk: int, ns: int) -> None:
        n = self.num_envs
        if nb > self._breaks.shape[1]:
            grown = np.zeros((n, max(nb, 2 * self._breaks.shape[1])))
            grown[:, : self._breaks.shape[1]] = self._breaks
            self._breaks = grown
        if nk > self._coefs.shape[1]:
            grown = np.zeros((n, max(nk, 2 * self._coefs.shape[1]), 8))
            grown[:, : self._coefs.shape[1]] = self._coefs
            self._coefs = grown
        if ns > self._sines.shape[1]:
            grown = np.zeros((n, max(ns, 2 * self._sines.shape[1]), 3))
            grown[:, : self._sines.shape[1]] = self._sines
            self._sines = grown

    def _run(self, actions: np.ndarray):
        n = self.num_envs
        obs = np.empty((n, self.single_observation_space.shape[0]), dtype=np.float32)
        out = np.empty((len(REPORT_SLOTS), n))
        terminated = np.empty(n, dtype=bool)
        truncated = np.empty(n, dtype=bool)
        threads = self._policy.threads_for(n)
        start = time.perf_counter() if self._timed else 0.0
        self._n_flag, self._n_done = step_batch(
            self._sims, self._params, self._joints, self._breaks, self._coefs, self._sines,
            self._sizes, self._noise, obs, actions, self._done, out, terminated, truncated,
            self._status, threads, self._policy.numba_threads)
        if self._timed:
            self._policy.record(threads, n, time.perf_counter() - start)
        if self._n_flag:
            failed = np.flatnonzero(self._status & NONFINITE)
            if failed.size:
                self._needs_reset = True
                raise simulation_error(self._sims[failed[0]], f" in env {failed[0]}")
        rewards, info = read_batch_report(out)
        info.update(self._masks)
        return obs, rewards, terminated, truncated, info

    def _record_traces(self, info: dict[str, Any]) -> None:
        for i, trace in enumerate(self._traces):
            trace.push(float(info["t"][i]), float(info["theta"][i]), float(info["theta_ref"][i]))


def throughput(num_envs: int = 256, steps: int = 2000, num_threads: int | None = 1,
               fidelity: str = "lab", seed: int = 0) -> float:
    """Env-steps per second of the native vector env, wall clock (``pam-bench`` can call it).

    Builds ``PAMJointVectorEnv(num_envs, reference="random", fidelity=fidelity,
    num_threads=num_threads)``, resets it with ``seed``, takes 20 warm-up steps, then times
    ``steps`` steps of actions drawn once from a seeded generator (uniform in [-0.2, 0.2];
    episodes that end autoreset, as in training).

    :param num_envs: envs, >= 1. :param steps: timed steps, >= 1.
    :param num_threads: as the env's (1: the calling thread; None: chosen per step).
    :param fidelity: ``"lab"`` or ``"ideal"``. :param seed: the reset seed.
    :return: num_envs * steps / wall seconds.
    :raises ValueError: steps < 1 (the env refuses a bad num_envs).
    """
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise ValueError(f"steps = {steps!r} must be an integer >= 1")
    env = PAMJointVectorEnv(num_envs, fidelity=fidelity, num_threads=num_threads)
    env.reset(seed=seed)
    actions = np.random.default_rng(seed).uniform(-0.2, 0.2, (num_envs, 2))
    for _ in range(20):
        env.step(actions)
    start = time.perf_counter()
    for _ in range(steps):
        env.step(actions)
    seconds = time.perf_counter() - start
    env.close()
    return num_envs * steps / seconds if seconds > 0 else math.inf
