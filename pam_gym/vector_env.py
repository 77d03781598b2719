"""The native vector env of ``PAM-Track-v0``: n rigs stepped by one compiled call.

``gym.make_vec("PAM-Track-v0", num_envs=4096)`` builds :class:`PAMTrackVectorEnv`. Each
env is exactly a :class:`pam_gym.env.PAMTrackEnv`: the same compiled kernel
(:func:`pam_gym.kernel.step_batch` runs the phases of :func:`pam_gym.kernel.step_one`
for every env, on as many threads as pay: :mod:`pam_gym.threads`), its own
``numpy.random.Generator`` drawing its episodes in the same order
(:func:`pam_gym.episode.draw_episode`), its own reference, plant and noise block. So
env i of a vector env reset with ``seed=s`` produces bit for bit the observations,
rewards and info of a scalar env reset with ``seed=s + i`` and given the same actions
(and, after an autoreset, of that scalar env reset again without a seed).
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
from numba import njit

from pam_gym.episode import Episode, draw_episode, fill_noise
from pam_gym.inputs import check_reset_options, vector_actions, vector_seeds
from pam_gym.kernel import (
    INFO_KEYS,
    N_SIM,
    NOISE_BLOCK,
    NOISE_I,
    NONFINITE,
    REPORT_SLOTS,
    configure,
    read_batch_report,
    read_report,
    simulation_error,
    step_batch,
)
from pam_gym.lab import LabConfig
from pam_gym.observation import DEFAULT_REWARD_WEIGHTS, observation_bounds
from pam_gym.params import PAMParams
from pam_gym.randomization import DomainRandomization
from pam_gym.references import DEFAULT_MAX_REST_S, Reference
from pam_gym.render import RENDER_FPS, TRACE_S, TraceBuffer, TrackRenderer
from pam_gym.settings import TrackSettings, resolve_reference_spec, resolve_settings
from pam_gym.threads import ThreadPolicy

__all__ = ["PAMTrackVectorEnv", "MAX_RENDERED_ENVS"]

#: ``render()`` draws the first this many envs.
MAX_RENDERED_ENVS = 4


def _settings_per_env(n: int, fidelity: Any, params: Any, *common: Any) -> list[TrackSettings]:
    """The checked settings of each of ``n`` envs: ``fidelity`` and ``params`` are one
    value for all envs or a list or tuple of ``n`` (the class docstring)."""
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
        return [resolve_settings(fidelity, params, *common)] * n
    made: dict[tuple[int, int], TrackSettings] = {}  # one check per distinct pair
    out = []
    for i in range(n):
        f = per_env["fidelity"][i] if "fidelity" in per_env else fidelity
        p = per_env["params"][i] if "params" in per_env else params
        key = (id(f), id(p))  # the objects live in the caller's sequences meanwhile
        if key not in made:
            try:
                made[key] = resolve_settings(f, p, *common)
            except ValueError as err:
                raise ValueError(f"env {i}: {err}") from None
        out.append(made[key])
    return out


@njit(cache=True)
def _first_nonfinite(values: np.ndarray) -> int:
    for i in range(values.shape[0]):
        if not math.isfinite(values[i]):
            return i
    return -1


class PAMTrackVectorEnv(VectorEnv):
    """``num_envs`` independent ``PAM-Track-v0`` rigs in one batched, parallel env.

    Arguments are those of :class:`pam_gym.env.PAMTrackEnv` (whose docstring is the
    manual) plus ``num_envs``. Spaces are the scalar env's, batched: actions (n, 1) in
    [-1, 1], observations (n, 9) float32; rewards (n,) float64; ``info`` is a dict of
    (n,) float64 arrays ``t``, ``x``, ``x_dot``, ``pressure``, ``x_ref``, ``voltage``,
    ``spool_voltage`` (SI units) with the usual all-True masks ``_t``, ``_x``, ... .

    - Autoreset: NEXT_STEP. An env that terminated or truncated is reset by the next
      ``step`` call, which returns its first observation with reward 0 and
      terminated = truncated = False (its action is ignored). So no env's time runs
      past its reference's end, and ``step`` never needs a ``reset`` between episodes.
    - Seeding: ``reset(seed=s)`` seeds env i with ``s + i``; ``seed`` may also be a list
      of ``num_envs`` seeds (ints or None). Each env draws from its own Generator:
      random references, domain randomisation and sensor noise are per env. Every seed
      is an integer in [0, 2**63) (Python or numpy, not a bool; ``s + num_envs - 1``
      included).
    - ``reset(options={"reference": r})`` sets the reference of every env (kept for
      later resets); ``r`` may be one id or Reference, or a sequence of ``num_envs``.
    - Plants and rigs per env: ``params`` and ``fidelity`` may each be a list or tuple
      of ``num_envs`` values (env i gets entry i, kept for every episode; with
      ``randomize`` each env draws around its own plant and rig). Each entry is checked
      as the scalar env checks its argument (a ``ValueError`` names the env), so env i
      reproduces a scalar env made with ``params[i]`` and ``fidelity[i]``. The other
      arguments (control rate, reward weights, ...) are common to all envs.
    - Actions: real numbers (any int or float dtype, a list, or anything with
      ``__array__``) of shape (num_envs, 1) or (num_envs,). As in the scalar env,
      strings, None, bools, complex numbers and dicts are a ``TypeError``, another
      shape or a non-finite action a ``ValueError``, and a refused ``step`` or
      ``reset`` changes nothing (``pam_gym.inputs`` holds the checks).
    - ``render_mode="rgb_array"``: ``render()`` returns a tuple of frames of the first
      ``MAX_RENDERED_ENVS`` envs.
    - Threads: ``num_threads=None`` (default) chooses the thread count before every
      step (:mod:`pam_gym.threads`): one thread below
      ``pam_gym.threads.PARALLEL_MIN_ENVS`` envs or while other processes keep the
      cores busy, else one per idle core. An integer fixes it (1: the calling thread
      only). Results are the same bit for bit whatever the thread count;
      ``last_step_threads`` is the count the last step used.

    Attributes per env (lists, current episode): ``references``, ``plants``, ``labs``.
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
        fidelity: str | LabConfig | Sequence[str | LabConfig] = "lab",
        params: PAMParams | str | Mapping[str, float] | Sequence[Any] | None = None,
        control_hz: float = 1000.0,
        randomize: bool | DomainRandomization = False,
        render_mode: str | None = None,
        reward_weights: tuple[float, float] = DEFAULT_REWARD_WEIGHTS,
        random_duration_s: float = 10.0,
        error_integral: bool = False,
        random_max_rest_s: float = DEFAULT_MAX_REST_S,
        num_threads: int | None = None,
    ) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or (
            num_envs < 1
        ):
            raise ValueError(
                f"num_envs = {num_envs!r} must be an integer >= 1, e.g. num_envs=4096"
            )
        n = int(num_envs)
        self._policy = ThreadPolicy(num_threads)
        self._timed = self._policy.timed(int(num_envs))
        #: The settings of each env (its plant and rig; the rest is common to all).
        self._env_settings = _settings_per_env(
            n, fidelity, params, control_hz, randomize, reward_weights, random_duration_s,
            error_integral, random_max_rest_s,
        )
        self._settings = self._env_settings[0]
        spec = resolve_reference_spec(reference, self._settings.control_hz)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode = {render_mode!r} is not supported by the vector env; pass "
                "None or 'rgb_array'"
            )
        self.num_envs = n
        self.render_mode = render_mode
        self.single_action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.action_space = batch_space(self.single_action_space, n)
        bounds = observation_bounds(self._settings.error_integral)
        self.single_observation_space = spaces.Box(-bounds, bounds, bounds.shape, np.float32)
        self.observation_space = batch_space(self.single_observation_space, n)

        self._ref_specs: list[str | Reference] = [spec] * n
        self._rngs: list[np.random.Generator] | None = None
        #: Current episode of each env: reference, plant and lab.
        self.references: list[Reference | None] = [None] * n
        self.plants: list[PAMParams] = [s.params for s in self._env_settings]
        self.labs: list[LabConfig] = [s.lab for s in self._env_settings]

        self._sims = np.zeros((n, N_SIM))
        self._params = np.tile(self._settings.params.as_array(), (n, 1))
        self._breaks = np.zeros((n, 2))
        self._coefs = np.zeros((n, 1, 8))
        self._sines = np.zeros((n, 1, 3))
        self._sizes = np.zeros((n, 3), dtype=np.int64)
        self._noise = np.zeros((n, NOISE_BLOCK, 2))
        self._has_noise = np.zeros(n, dtype=bool)
        self._done = np.zeros(n, dtype=bool)
        self._status = np.zeros(n, dtype=np.int64)
        self._n_flag = 0
        self._n_done = 0
        self._needs_reset = True
        mask = np.ones(n, dtype=bool)
        mask.setflags(write=False)
        self._masks = {f"_{key}": mask for key in INFO_KEYS}  # shared, read-only

        self._n_rendered = min(n, MAX_RENDERED_ENVS) if render_mode is not None else 0
        self._traces = [
            TraceBuffer(max(1, round(TRACE_S * self._settings.control_hz)))
            for _ in range(self._n_rendered)
        ]
        self._renderers: list[TrackRenderer] | None = None

    # --- the Gymnasium API ------------------------------------------------------------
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
            self._install(i, draw_episode(self._env_settings[i], self._ref_specs[i],
                                          self._rngs[i], self._noise[i]))
        self._done[:] = True  # step_batch resets every env whose done flag is set
        obs, _, _, _, info = self._run(np.zeros(n))
        self._needs_reset = False
        for trace in self._traces:
            trace.clear()
        self._record_traces(info)
        return obs, info

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every env (NEXT_STEP autoreset of those that ended last step).

        :param actions: real numbers of shape (num_envs, 1) or (num_envs,), in [-1, 1]
            (clipped): an array of any real dtype, a list or tuple, or anything with
            ``__array__``.
        :raises TypeError: actions that are not real numbers (strings, None, bools,
            complex numbers, dicts; nothing is stepped).
        :raises ValueError: an action is NaN or inf, or another shape (nothing is stepped).
        :raises SimulationError: an env's integration became non-finite.
        """
        a = vector_actions(actions, self.num_envs)
        bad = _first_nonfinite(a)
        if bad >= 0:
            raise ValueError(
                f"action of env {bad} = {float(a[bad])!r} is not finite; pass numbers in [-1, 1] "
                "(finite values outside are clipped). No env was stepped."
            )
        if self._needs_reset:
            raise ResetNeeded("call reset() before step() (also after a SimulationError)")
        resetting = None
        if self._n_done:
            resetting = self._done.copy()
            for i in np.flatnonzero(self._done):
                self._install(i, draw_episode(self._env_settings[i], self._ref_specs[i],
                                              self._rngs[i], self._noise[i]))
        if self._n_flag:
            # Noise blocks used up on the last step: refill those of the envs that step
            # now (an env that resets draws a fresh block instead), as the scalar env does.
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
            self._renderers = [TrackRenderer(self.plants[i], trace_s=TRACE_S)
                               for i in range(self._n_rendered)]
        frames = []
        for i, renderer in enumerate(self._renderers):
            renderer.set_params(self.plants[i])
            _, info = read_report(self._sims[i])
            frames.append(renderer.draw(info["t"], info["x"], info["x_ref"], info["pressure"],
                                        info["voltage"], self._traces[i].samples()))
        return tuple(frames)

    def close_extras(self, **kwargs: Any) -> None:
        """Release the renderers' figures."""
        if self._renderers is not None:
            for renderer in self._renderers:
                renderer.close()
            self._renderers = None

    @property
    def last_step_threads(self) -> int:
        """Threads the last ``step`` or ``reset`` used (1 before the first)."""
        return self._policy.last

    # --- internals --------------------------------------------------------------------
    def _resolve_references(self, new_ref: Any) -> list[str | Reference]:
        """The reference spec of each env for the ``reference`` reset option (checked)."""
        n = self.num_envs
        hz = self._settings.control_hz
        if isinstance(new_ref, (list, tuple)):
            if len(new_ref) != n:
                raise ValueError(
                    f"options['reference'] is a sequence of {len(new_ref)}; pass one "
                    f"reference for all envs or a sequence of num_envs = {n}"
                )
            return [resolve_reference_spec(r, hz) for r in new_ref]
        return [resolve_reference_spec(new_ref, hz)] * n

    def _install(self, i: int, episode: Episode) -> None:
        """Write env i's new episode into the batched arrays."""
        s = self._settings
        self._params[i] = episode.params.as_array()
        configure(self._sims[i], self._params[i], episode.lab, s.control_hz, s.reward_weights,
                  episode.n_steps)
        ref = episode.reference
        nb, nk, ns = ref.breaks.shape[0], ref.coefs.shape[0], ref.sines.shape[0]
        self._ensure_capacity(nb, nk, ns)
        self._breaks[i, :nb] = ref.breaks
        self._coefs[i, :nk] = ref.coefs
        self._sines[i, :ns] = ref.sines
        self._sizes[i] = (nb, nk, ns)
        self._has_noise[i] = episode.has_noise
        self.references[i] = ref
        self.plants[i] = episode.params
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
        out = np.empty((len(REPORT_SLOTS), n))  # rows: the info values, then the reward
        terminated = np.empty(n, dtype=bool)
        truncated = np.empty(n, dtype=bool)
        threads = self._policy.threads_for(n)
        start = time.perf_counter() if self._timed else 0.0
        self._n_flag, self._n_done = step_batch(
            self._sims, self._params, self._breaks, self._coefs, self._sines, self._sizes,
            self._noise, obs, actions, self._done, out, terminated, truncated, self._status,
            threads, self._policy.numba_threads,
        )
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
            trace.push(float(info["t"][i]), float(info["x"][i]), float(info["x_ref"][i]))

