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

What does not depend on the plant is :class:`pam_gym.vector_base.KernelVectorEnv`, shared
with PAM-Track-v0's vector env; this module holds the joint's parts.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from pam_gym import joint_kernel
from pam_gym.joint import CO_CONTRACTION_PA, JointParams
from pam_gym.joint_inputs import joint_vector_actions
from pam_gym.joint_kernel import NOISE_COLUMNS, configure, step_batch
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
from pam_gym.render import TRACE_S
from pam_gym.threads import ThreadPolicy
from pam_gym.vector_base import (
    KernelVectorEnv,
    check_num_envs,
    first_nonfinite,
    settings_per_env,
    steps_per_second,
)

__all__ = ["PAMJointVectorEnv", "throughput"]


def _settings_per_env(n: int, fidelity: Any, params: Any, *common: Any) -> list[JointSettings]:
    """The checked settings of each env: ``fidelity`` and ``params`` are one value for
    all envs or a list or tuple of ``n`` (a dict of overrides is one value)."""
    return settings_per_env(n, fidelity, params, resolve_joint_settings, *common)


class PAMJointVectorEnv(KernelVectorEnv):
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

    _kernel = joint_kernel
    _draw_episode = staticmethod(draw_joint_episode)
    _trace_keys = ("theta", "theta_ref")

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
        n = check_num_envs(num_envs, 64)
        policy = ThreadPolicy(num_threads)
        env_settings = _settings_per_env(
            n, fidelity, params, control_hz, randomize, reward_weights, random_duration_s,
            random_max_rest_s, co_contraction_pa)
        joint = env_settings[0].joint
        self._init_batch(n, policy, env_settings, render_mode, 2, joint_observation_bounds(),
                         joint.muscle.as_array(), NOISE_COLUMNS)
        self._ref_specs = self._resolve_references(reference)
        #: Current episode of each env's joint (``references`` and ``labs``: the base's).
        self.joints: list[JointParams] = [s.joint for s in self._env_settings]
        self._joints = np.tile(joint.as_array(), (n, 1))

    # --- the joint's parts (the rest: pam_gym.vector_base.KernelVectorEnv) -------------
    def _check_actions(self, actions: Any) -> np.ndarray:
        """Actions of shape (num_envs, 2), real and finite (class docs)."""
        a = joint_vector_actions(actions, self.num_envs)
        bad = first_nonfinite(a.reshape(-1))
        if bad >= 0:
            raise ValueError(f"action of env {bad // 2} = {a[bad // 2].tolist()!r} is not "
                             "finite; pass numbers in [-1, 1] (finite values outside are "
                             "clipped). No env was stepped.")
        return a

    def _resolve_reference(self, ref: Any, settings: JointSettings) -> str | Reference:
        return resolve_joint_reference_spec(ref, settings)

    def _install_plant(self, i: int, episode: JointEpisode) -> None:
        s = self._settings
        self._params[i] = episode.joint.muscle.as_array()
        self._joints[i] = episode.joint.as_array()
        configure(self._sims[i], self._params[i], self._joints[i], episode.lab, s.control_hz,
                  s.reward_weights, episode.n_steps, episode.rest)
        self.joints[i] = episode.joint

    def _step_kernel(self, obs, actions, out, terminated, truncated, threads):
        return step_batch(
            self._sims, self._params, self._joints, self._breaks, self._coefs, self._sines,
            self._sizes, self._noise, obs, actions, self._done, out, terminated, truncated,
            self._status, threads, self._policy.numba_threads)

    def _make_renderer(self, i: int) -> JointRenderer:
        return JointRenderer(self.joints[i], trace_s=TRACE_S)

    def _draw_frame(self, i, renderer, info, trace):
        renderer.set_joint(self.joints[i])
        return renderer.draw(info["t"], info["theta"], info["theta_ref"], info["pressure1"],
                             info["pressure2"], info["voltage1"], info["voltage2"], trace)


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
    return steps_per_second(PAMJointVectorEnv(num_envs, fidelity=fidelity,
                                              num_threads=num_threads), steps, seed)
