"""The scaffolding both native vector envs share: batched arrays, autoreset, noise, report.

:class:`KernelVectorEnv` is the part of :class:`pam_gym.vector_env.PAMTrackVectorEnv`
(``PAM-Track-v0``) and :class:`pam_gym.joint_vector_env.PAMJointVectorEnv`
(``PAM-Joint-v0``) that does not depend on the plant: the per-env generators and their
seeding, the padded reference arrays, the NEXT_STEP autoreset, the refill of used-up
noise blocks, the thread choice and timing around the compiled ``step_batch``, the
``info`` masks, the traces and the renderers' life cycle. A subclass names its compiled
kernel module (:attr:`KernelVectorEnv._kernel`: slots, noise block, report readers) and
provides the plant-specific parts: how an action batch is checked, how an episode's
plant is written into the batched arrays and configured, the call of its
``step_batch``, and its renderer. Every env runs the same operations in the same order
as before this base existed, so the numbers are unchanged bit for bit.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from types import ModuleType
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded
from gymnasium.utils import seeding
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space
from numba import njit

from pam_gym.episode import fill_noise
from pam_gym.inputs import check_reset_options, vector_seeds
from pam_gym.references import Reference
from pam_gym.render import RENDER_FPS, TRACE_S, TraceBuffer
from pam_gym.threads import ThreadPolicy

__all__ = [
    "MAX_RENDERED_ENVS",
    "KernelVectorEnv",
    "check_num_envs",
    "first_nonfinite",
    "settings_per_env",
    "steps_per_second",
]

#: ``render()`` draws the first this many envs.
MAX_RENDERED_ENVS = 4


def check_num_envs(num_envs: Any, example: int) -> int:
    """``num_envs`` as an int, or a ``ValueError`` naming it (``example``: the fix shown)."""
    if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or (
        num_envs < 1
    ):
        raise ValueError(
            f"num_envs = {num_envs!r} must be an integer >= 1, e.g. num_envs={example}"
        )
    return int(num_envs)


def settings_per_env(n: int, fidelity: Any, params: Any, resolve: Callable[..., Any],
                     *common: Any) -> list[Any]:
    """The checked settings of each of ``n`` envs, ``resolve(fidelity, params, *common)``.

    ``fidelity`` and ``params`` are one value for all envs or a list or tuple of ``n``
    (a dict of overrides is one value); each distinct pair is checked once, and a
    ``ValueError`` of ``resolve`` names the env.
    """
    per_env = {}
    for name, value in (("fidelity", fidelity), ("params", params)):
        if isinstance(value, (list, tuple)):
            if len(value) != n:
                raise ValueError(
                    f"{name} is a sequence of {len(value)}; pass one value for all envs or "
                    f"a sequence of num_envs = {n}"
                )
            per_env[name] = value
    if not per_env:
        return [resolve(fidelity, params, *common)] * n
    made: dict[tuple[int, int], Any] = {}  # one check per distinct pair
    out = []
    for i in range(n):
        f = per_env["fidelity"][i] if "fidelity" in per_env else fidelity
        p = per_env["params"][i] if "params" in per_env else params
        key = (id(f), id(p))  # the objects live in the caller's sequences meanwhile
        if key not in made:
            try:
                made[key] = resolve(f, p, *common)
            except ValueError as err:
                raise ValueError(f"env {i}: {err}") from None
        out.append(made[key])
    return out


@njit(cache=True)
def first_nonfinite(values: np.ndarray) -> int:
    """Index of the first NaN or inf of a 1-d array, -1 if every value is finite."""
    for i in range(values.shape[0]):
        if not math.isfinite(values[i]):
            return i
    return -1


def steps_per_second(env: VectorEnv, steps: int, seed: int = 0) -> float:
    """Env-steps per wall second of a vector env, the protocol of
    :func:`pam_gym.joint_vector_env.throughput`: ``env.reset(seed=seed)``, 20 warm-up
    steps, then ``steps`` timed steps of one action batch drawn once, uniform in
    [-0.2, 0.2], from a generator seeded ``seed`` (episodes that end autoreset, as in
    training). Closes ``env``.

    :param env: a native vector env with a Box action space. :param steps: >= 1.
    :return: num_envs * steps / wall seconds (inf if no time passed).
    """
    env.reset(seed=seed)
    actions = np.random.default_rng(seed).uniform(
        -0.2, 0.2, (env.num_envs, *env.single_action_space.shape))
    for _ in range(20):
        env.step(actions)
    start = time.perf_counter()
    for _ in range(steps):
        env.step(actions)
    seconds = time.perf_counter() - start
    env.close()
    return env.num_envs * steps / seconds if seconds > 0 else math.inf


class KernelVectorEnv(VectorEnv):
    """``num_envs`` envs of one compiled kernel, stepped as a batch (module docs).

    Not an env by itself: a subclass calls :meth:`_init_batch` from its ``__init__`` and
    defines the plant-specific hooks (:attr:`_kernel`, :attr:`_draw_episode`,
    :attr:`_trace_keys`, :attr:`_reference_arg`, :meth:`_check_actions`,
    :meth:`_install_plant`, :meth:`_step_kernel`, :meth:`_resolve_reference`,
    :meth:`_make_renderer`, :meth:`_draw_frame`).
    """

    metadata = {
        "render_modes": ["rgb_array"],
        "render_fps": RENDER_FPS,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
    }

    #: The compiled kernel module (``NOISE_I``, ``NOISE_BLOCK``, ``REPORT_SLOTS``,
    #: ``INFO_KEYS``, ``NONFINITE``, ``read_report``, ``read_batch_report``,
    #: ``simulation_error``).
    _kernel: ModuleType
    #: ``draw(settings, reference_spec, rng, noise) -> episode``, in the scalar env's order.
    _draw_episode: Callable[..., Any]
    #: The ``info`` keys of the traced value and its reference.
    _trace_keys: tuple[str, str]
    #: How the reference option is named in the error of a sequence of the wrong length.
    _reference_arg: str = "reference"

    # --- set-up ----------------------------------------------------------------------
    def _init_batch(self, n: int, policy: ThreadPolicy, env_settings: list[Any],
                    render_mode: str | None, n_actions: int, bounds: np.ndarray,
                    params_row: np.ndarray, noise_columns: int) -> None:
        """The spaces, the batched arrays and the traces of ``n`` envs.

        :param policy: the thread policy. :param env_settings: each env's settings.
        :param render_mode: None or ``"rgb_array"`` (checked here).
        :param n_actions: actions per env. :param bounds: observation bounds, (obs size,).
        :param params_row: the packed plant every row of ``_params`` starts as.
        :param noise_columns: columns of an env's noise block.
        """
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode = {render_mode!r} is not supported by the vector env; pass "
                "None or 'rgb_array'"
            )
        k = self._kernel
        self._policy = policy
        self._timed = policy.timed(n)
        #: The settings of each env (its plant and rig; the rest is common to all).
        self._env_settings = env_settings
        self._settings = env_settings[0]
        self.num_envs = n
        self.render_mode = render_mode
        self.single_action_space = spaces.Box(-1.0, 1.0, (n_actions,), np.float32)
        self.action_space = batch_space(self.single_action_space, n)
        self.single_observation_space = spaces.Box(-bounds, bounds, bounds.shape, np.float32)
        self.observation_space = batch_space(self.single_observation_space, n)
        self._zero_actions_shape = (n,) if n_actions == 1 else (n, n_actions)

        self._rngs: list[np.random.Generator] | None = None
        #: Current episode of each env: reference and lab (the plant: the subclass's).
        self.references: list[Reference | None] = [None] * n
        self.labs: list[Any] = [s.lab for s in env_settings]

        self._sims = np.zeros((n, k.N_SIM))
        self._params = np.tile(params_row, (n, 1))
        self._breaks = np.zeros((n, 2))
        self._coefs = np.zeros((n, 1, 8))
        self._sines = np.zeros((n, 1, 3))
        self._sizes = np.zeros((n, 3), dtype=np.int64)
        self._noise = np.zeros((n, k.NOISE_BLOCK, noise_columns))
        self._has_noise = np.zeros(n, dtype=bool)
        self._done = np.zeros(n, dtype=bool)
        self._status = np.zeros(n, dtype=np.int64)
        self._n_flag = 0
        self._n_done = 0
        self._needs_reset = True
        mask = np.ones(n, dtype=bool)
        mask.setflags(write=False)
        self._masks = {f"_{key}": mask for key in k.INFO_KEYS}  # shared, read-only

        self._n_rendered = min(n, MAX_RENDERED_ENVS) if render_mode is not None else 0
        self._traces = [
            TraceBuffer(max(1, round(TRACE_S * self._settings.control_hz)))
            for _ in range(self._n_rendered)
        ]
        self._renderers: list[Any] | None = None

    # --- the Gymnasium API -----------------------------------------------------------
    def reset(
        self,
        *,
        seed: int | Sequence[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every env; see the class docstring for ``seed`` and ``options``.

        :param seed: int s (env i gets s + i), a list of num_envs seeds, or None; each
            seed an integer in [0, 2**63) (Python or numpy, not a bool) or None.
        :param options: ``{"reference": r}`` or None.
        :raises TypeError: a seed that is not an integer, options that are not a dict.
        :raises ValueError: a seed out of range, a seed list of the wrong length, an
            unknown option or reference. A refused reset changes nothing.
        """
        n = self.num_envs
        seeds = vector_seeds(seed, n)  # every check before anything changes
        options = check_reset_options(options)
        specs = self._ref_specs
        if "reference" in options:
            specs = self._resolve_references(options["reference"])
        super().reset(seed=seeds[0] if seeds is not None else None)
        if seeds is not None:
            self._rngs = [seeding.np_random(s)[0] for s in seeds]
        elif self._rngs is None:
            master = int(np.random.SeedSequence().entropy) % (2**63)  # fresh OS entropy
            self._rngs = [seeding.np_random(master + i)[0] for i in range(n)]
        self._ref_specs = specs
        for i in range(n):
            self._install(i, self._draw_episode(self._env_settings[i], specs[i],
                                                self._rngs[i], self._noise[i]))
        self._done[:] = True  # step_batch resets every env whose done flag is set
        obs, _, _, _, info = self._run(np.zeros(self._zero_actions_shape))
        self._needs_reset = False
        for trace in self._traces:
            trace.clear()
        self._record_traces(info)
        return obs, info

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every env (NEXT_STEP autoreset of those that ended last step).

        :param actions: real numbers of the batched action shape, in [-1, 1] (clipped).
        :raises TypeError: actions that are not real numbers (nothing is stepped).
        :raises ValueError: an action is NaN or inf, or another shape (nothing is stepped).
        :raises SimulationError: an env's integration became non-finite.
        """
        a = self._check_actions(actions)
        if self._needs_reset:
            raise ResetNeeded("call reset() before step() (also after a SimulationError)")
        resetting = None
        if self._n_done:
            resetting = self._done.copy()
            for i in np.flatnonzero(self._done):
                self._install(i, self._draw_episode(self._env_settings[i], self._ref_specs[i],
                                                    self._rngs[i], self._noise[i]))
        if self._n_flag:
            # Noise blocks used up on the last step: refill those of the envs that step
            # now (an env that resets draws a fresh block instead), as the scalar env does.
            k = self._kernel
            idx = np.flatnonzero((self._sims[:, k.NOISE_I] >= k.NOISE_BLOCK) & ~self._done)
            for i in idx:
                fill_noise(self._rngs[i], self._noise[i], bool(self._has_noise[i]))
                self._sims[i, k.NOISE_I] = 0.0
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
            self._renderers = [self._make_renderer(i) for i in range(self._n_rendered)]
        frames = []
        for i, renderer in enumerate(self._renderers):
            _, info = self._kernel.read_report(self._sims[i])
            frames.append(self._draw_frame(i, renderer, info, self._traces[i].samples()))
        return tuple(frames)

    def close_extras(self, **kwargs: Any) -> None:
        """Release the renderers' figures."""
        for renderer in self._renderers or ():
            renderer.close()
        self._renderers = None

    @property
    def last_step_threads(self) -> int:
        """Threads the last ``step`` or ``reset`` used (1 before the first)."""
        return self._policy.last

    # --- the plant's hooks -----------------------------------------------------------
    def _check_actions(self, actions: Any) -> np.ndarray:
        """The checked float64 action batch the kernel takes (TypeError, ValueError)."""
        raise NotImplementedError

    def _install_plant(self, i: int, episode: Any) -> None:
        """Write env i's plant into the batched arrays and configure its ``sim`` row."""
        raise NotImplementedError

    def _step_kernel(self, obs: np.ndarray, actions: np.ndarray, out: np.ndarray,
                     terminated: np.ndarray, truncated: np.ndarray, threads: int
                     ) -> tuple[int, int]:
        """The kernel's ``step_batch`` on the batched arrays; (flagged, done)."""
        raise NotImplementedError

    def _resolve_reference(self, ref: Any, settings: Any) -> str | Reference:
        """One env's checked reference spec under its settings."""
        raise NotImplementedError

    def _references_shared(self) -> bool:
        """Whether one reference resolves the same for every env (one spec for all)."""
        return all(s is self._settings for s in self._env_settings)

    def _make_renderer(self, i: int) -> Any:
        """A renderer of env i (with ``close()``)."""
        raise NotImplementedError

    def _draw_frame(self, i: int, renderer: Any, info: dict[str, float],
                    trace: np.ndarray) -> np.ndarray:
        """Env i's frame from its report and trace samples."""
        raise NotImplementedError

    # --- internals -------------------------------------------------------------------
    def _resolve_references(self, new_ref: Any) -> list[str | Reference]:
        """The reference spec of each env: one reference, or a sequence of ``num_envs``."""
        n = self.num_envs
        if isinstance(new_ref, (list, tuple)):
            if len(new_ref) != n:
                raise ValueError(
                    f"{self._reference_arg} is a sequence of {len(new_ref)}; pass one "
                    f"reference for all envs or a sequence of num_envs = {n}"
                )
            return [self._resolve_reference(r, s)
                    for r, s in zip(new_ref, self._env_settings, strict=True)]
        if self._references_shared():
            return [self._resolve_reference(new_ref, self._settings)] * n
        return [self._resolve_reference(new_ref, s) for s in self._env_settings]

    def _install(self, i: int, episode: Any) -> None:
        """Write env i's new episode into the batched arrays."""
        self._install_plant(i, episode)
        ref = episode.reference
        nb, nk, ns = ref.breaks.shape[0], ref.coefs.shape[0], ref.sines.shape[0]
        self._ensure_capacity(nb, nk, ns)
        self._breaks[i, :nb] = ref.breaks
        self._coefs[i, :nk] = ref.coefs
        self._sines[i, :ns] = ref.sines
        self._sizes[i] = (nb, nk, ns)
        self._has_noise[i] = episode.has_noise
        self.references[i] = ref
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
        k = self._kernel
        obs = np.empty((n, self.single_observation_space.shape[0]), dtype=np.float32)
        out = np.empty((len(k.REPORT_SLOTS), n))  # rows: the info values, then the reward
        terminated = np.empty(n, dtype=bool)
        truncated = np.empty(n, dtype=bool)
        threads = self._policy.threads_for(n)
        start = time.perf_counter() if self._timed else 0.0
        self._n_flag, self._n_done = self._step_kernel(obs, actions, out, terminated,
                                                       truncated, threads)
        if self._timed:
            self._policy.record(threads, n, time.perf_counter() - start)
        if self._n_flag:
            failed = np.flatnonzero(self._status & k.NONFINITE)
            if failed.size:
                self._needs_reset = True
                raise k.simulation_error(self._sims[failed[0]], f" in env {failed[0]}")
        rewards, info = k.read_batch_report(out)
        info.update(self._masks)
        return obs, rewards, terminated, truncated, info

    def _record_traces(self, info: dict[str, Any]) -> None:
        value, ref = self._trace_keys
        for i, trace in enumerate(self._traces):
            trace.push(float(info["t"][i]), float(info[value][i]), float(info[ref][i]))
