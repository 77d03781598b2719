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

What does not depend on the plant (seeding, the batched arrays, autoreset, noise refill,
threads, report, traces and renderers) is :class:`pam_gym.vector_base.KernelVectorEnv`,
shared with PAM-Joint-v0's vector env; this module holds the rig's parts.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from pam_gym import kernel
from pam_gym.episode import Episode, draw_episode
from pam_gym.inputs import vector_actions
from pam_gym.kernel import configure, step_batch
from pam_gym.lab import LabConfig
from pam_gym.observation import DEFAULT_REWARD_WEIGHTS, observation_bounds
from pam_gym.params import PAMParams
from pam_gym.randomization import DomainRandomization
from pam_gym.references import DEFAULT_MAX_REST_S, Reference
from pam_gym.render import TRACE_S, TrackRenderer
from pam_gym.settings import TrackSettings, resolve_reference_spec, resolve_settings
from pam_gym.threads import ThreadPolicy
from pam_gym.vector_base import (
    MAX_RENDERED_ENVS,
    KernelVectorEnv,
    check_num_envs,
    first_nonfinite,
    settings_per_env,
)

__all__ = ["PAMTrackVectorEnv", "MAX_RENDERED_ENVS"]

#: The check of an action batch's finiteness (:func:`pam_gym.vector_base.first_nonfinite`).
_first_nonfinite = first_nonfinite


def _settings_per_env(n: int, fidelity: Any, params: Any, *common: Any) -> list[TrackSettings]:
    """The checked settings of each of ``n`` envs: ``fidelity`` and ``params`` are one
    value for all envs or a list or tuple of ``n`` (the class docstring)."""
    return settings_per_env(n, fidelity, params, resolve_settings, *common)


class PAMTrackVectorEnv(KernelVectorEnv):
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

    _kernel = kernel
    _draw_episode = staticmethod(draw_episode)
    _trace_keys = ("x", "x_ref")
    _reference_arg = "options['reference']"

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
        n = check_num_envs(num_envs, 4096)
        policy = ThreadPolicy(num_threads)
        env_settings = _settings_per_env(
            n, fidelity, params, control_hz, randomize, reward_weights, random_duration_s,
            error_integral, random_max_rest_s,
        )
        spec = resolve_reference_spec(reference, env_settings[0].control_hz)
        self._init_batch(n, policy, env_settings, render_mode, 1,
                         observation_bounds(env_settings[0].error_integral),
                         env_settings[0].params.as_array(), 2)
        self._ref_specs: list[str | Reference] = [spec] * n
        #: Current episode of each env's plant (``references`` and ``labs``: the base's).
        self.plants: list[PAMParams] = [s.params for s in self._env_settings]

    # --- the plant's parts (the rest: pam_gym.vector_base.KernelVectorEnv) -------------
    def _check_actions(self, actions: Any) -> np.ndarray:
        """Actions of shape (num_envs, 1) or (num_envs,), real and finite (class docs)."""
        a = vector_actions(actions, self.num_envs)
        bad = _first_nonfinite(a)
        if bad >= 0:
            raise ValueError(
                f"action of env {bad} = {float(a[bad])!r} is not finite; pass numbers in [-1, 1] "
                "(finite values outside are clipped). No env was stepped."
            )
        return a

    def _resolve_reference(self, ref: Any, settings: TrackSettings) -> str | Reference:
        return resolve_reference_spec(ref, settings.control_hz)

    def _references_shared(self) -> bool:
        return True  # a reference depends on the control rate only, common to all envs

    def _install_plant(self, i: int, episode: Episode) -> None:
        s = self._settings
        self._params[i] = episode.params.as_array()
        configure(self._sims[i], self._params[i], episode.lab, s.control_hz, s.reward_weights,
                  episode.n_steps)
        self.plants[i] = episode.params

    def _step_kernel(self, obs, actions, out, terminated, truncated, threads):
        return step_batch(
            self._sims, self._params, self._breaks, self._coefs, self._sines, self._sizes,
            self._noise, obs, actions, self._done, out, terminated, truncated, self._status,
            threads, self._policy.numba_threads,
        )

    def _make_renderer(self, i: int) -> TrackRenderer:
        return TrackRenderer(self.plants[i], trace_s=TRACE_S)

    def _draw_frame(self, i, renderer, info, trace):
        renderer.set_params(self.plants[i])
        return renderer.draw(info["t"], info["x"], info["x_ref"], info["pressure"],
                             info["voltage"], trace)
