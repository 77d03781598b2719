"""Residual RL on PISMC: a policy adds a bounded correction to the paper's controller.

The controller ``pismc+ppo`` (:data:`pam_gym.baselines.families.FAMILIES`) runs the
paper's PISMC (:class:`pam_gym.controllers.pismc.PISMC`, at its registry defaults: the
paper's gains) at the harness's rate, 1 kHz, on the observation only, and a PPO policy
that acts at its own rate (``policy_hz``, 100 Hz) adds a correction to PISMC's command:

.. math::

    u_k = \\mathrm{clip}\\big(u_{PISMC,k} + b\\, a_j, \\; \\pm u_{max}\\big),
    \\qquad k = jN, \\dots, jN + N - 1, \\quad N = f_{loop} / f_{policy}

with the policy's action ``a_j`` in [-1, 1] chosen at call ``jN`` and held for N calls
(zero-order hold), the bound ``b`` (``bound_v``, volts, default
:data:`DEFAULT_BOUND_V` = 0.5 V, a fifth of the valve's range; it must lie in
(0, u_max]) and ``u_max`` = 2.5 V. PISMC's own command changes every call. The policy
therefore cannot move the valve by more than ``b`` away from what PISMC asks; with
``a = 0`` the command is PISMC's, bit for bit.

What the policy sees at decision j (:class:`ResidualCore`): the observation a
``policy_hz`` env would give, rebuilt from the loop-rate one exactly as the plain policy
controllers rebuild it (:class:`pam_gym.baselines.policy.PolicyObservation`: velocity
over the policy period, the error integral if trained with it, ``u_prev`` = the
policy's own previous action ``a_{j-1}``), plus one field: PISMC's command at that
call, :data:`pam_gym.observation.BASE_COMMAND_FIELD` (divided by u_max: the action
PISMC asks for, in [-1, 1]), last in the vector.

Training uses the same code (:class:`ResidualCore`) inside an env at the policy rate:

- :class:`PISMCResidual`, a Gymnasium wrapper of one ``PAM-Track-v0`` env at the loop
  rate (1 kHz): each ``step(a)`` runs N env steps with PISMC inside, applying the
  command above; its reward is the env's own reward summed over the N steps and
  divided by N (the scale of one step of a policy-rate env). It is rl-zoo3's
  ``env_wrapper`` in ``baselines/hyperparams/pismc_ppo.yml``.
- :class:`pam_gym.baselines.vec_env.ResidualVecEnv`, the same for ``n`` envs as one
  SB3 ``VecEnv`` over the native vector env (one compiled step for all envs per 1 kHz
  step, one batched PISMC): bit for bit the numbers of SB3's ``DummyVecEnv`` of
  :class:`PISMCResidual` envs (``tests/test_residual.py``), SB3's autoreset
  conventions included.

At episode end (a ``terminal_observation``, used only to bootstrap a truncated
episode's value) PISMC is not run on the last observation (nothing will be applied
after it): its command field is PISMC's last command.

The controller (:class:`ResidualController`) applies, over an episode, bit for bit the
commands the training env applied for the same policy, seed and reference
(``tests/test_residual.py``). Its model card (written by ``pam-train``) records, under
``residual``, the base controller and its gains, the bound, the policy rate and whether
the policy sees the error integral, and the controller is rebuilt from those.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import gymnasium as gym
import numpy as np

from pam_gym.controllers.base import NonFiniteCommandError
from pam_gym.observation import (
    observation_bounds,
    residual_observation_size,
)

__all__ = [
    "BASE_CONTROLLER",
    "DEFAULT_BOUND_V",
    "DEFAULT_POLICY_HZ",
    "PISMCResidual",
    "ResidualController",
    "ResidualCore",
    "ResidualSpec",
    "check_bound",
    "residual_observation_space",
]

#: The controller the policy corrects (its registry defaults: the paper's gains).
BASE_CONTROLLER = "pismc"
#: The default bound of the correction, V (a fifth of the valve's 2.5 V).
DEFAULT_BOUND_V = 0.5
#: The default policy rate, Hz (the other agents' rate).
DEFAULT_POLICY_HZ = 100.0
#: The valve's range the bound may not exceed, V (the env maps the action 1 to it).
_U_MAX_V = 2.5


def check_bound(bound_v: Any, u_max_v: float = _U_MAX_V) -> float:
    """The correction's bound, checked: a real number in (0, u_max_v] volts.

    :raises TypeError: not a real number (a bool, a string, None).
    :raises ValueError: not finite, <= 0 or above ``u_max_v``.
    """
    if isinstance(bound_v, (bool, np.bool_)) or not isinstance(
            bound_v, (int, float, np.integer, np.floating)):
        raise TypeError(f"bound_v = {bound_v!r} must be a number of volts in (0, "
                        f"{u_max_v:g}], e.g. {DEFAULT_BOUND_V}")
    b = float(bound_v)
    if not math.isfinite(b) or b <= 0.0 or b > u_max_v:
        raise ValueError(f"bound_v = {bound_v!r} V: the correction's bound must lie in "
                         f"(0, {u_max_v:g}] V (the valve's range u_max); pass e.g. "
                         f"{DEFAULT_BOUND_V}")
    return b


def _check_policy_hz(policy_hz: Any) -> float:
    if isinstance(policy_hz, (bool, np.bool_)) or not isinstance(
            policy_hz, (int, float, np.integer, np.floating)):
        raise TypeError(f"policy_hz = {policy_hz!r} must be a rate in Hz, e.g. "
                        f"{DEFAULT_POLICY_HZ:g}")
    hz = float(policy_hz)
    if not math.isfinite(hz) or hz <= 0.0:
        raise ValueError(f"policy_hz = {policy_hz!r} must be a positive rate, Hz (e.g. "
                         f"{DEFAULT_POLICY_HZ:g})")
    return hz


@dataclasses.dataclass(frozen=True)
class ResidualSpec:
    """Everything that defines a residual policy's env and controller (the model card's
    ``residual``).

    :param bound_v: the correction's bound b, V, in (0, 2.5].
    :param policy_hz: the policy's rate, Hz; the loop rate must be a multiple of it.
    :param error_integral: whether the policy's observation has the error integral.
    :param base: the corrected controller's registry name (``pismc``).
    :param base_gains: its gains (its registry defaults: the paper's), by name.
    """

    bound_v: float = DEFAULT_BOUND_V
    policy_hz: float = DEFAULT_POLICY_HZ
    error_integral: bool = False
    base: str = BASE_CONTROLLER
    base_gains: dict[str, Any] = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "bound_v", check_bound(self.bound_v))
        object.__setattr__(self, "policy_hz", _check_policy_hz(self.policy_hz))
        if not isinstance(self.error_integral, (bool, np.bool_)):
            raise TypeError(f"error_integral = {self.error_integral!r} must be True or False")
        object.__setattr__(self, "error_integral", bool(self.error_integral))
        if self.base != BASE_CONTROLLER:
            raise ValueError(f"base = {self.base!r}: the residual corrects {BASE_CONTROLLER!r} "
                             "only")
        if not self.base_gains:
            from pam_gym import controllers

            gains = dataclasses.asdict(controllers.make(self.base).gains)
            object.__setattr__(self, "base_gains", gains)

    def as_dict(self) -> dict[str, Any]:
        """For the model card (JSON)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, doc: Any, where: str = "the model card") -> ResidualSpec:
        """Read a card's ``residual``.

        :raises ValueError: not a mapping, an unknown key or a bad value (naming where).
        """
        if not isinstance(doc, dict):
            raise ValueError(f"{where}: residual = {doc!r} must be a mapping")
        fields = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(doc) - fields)
        if unknown:
            raise ValueError(f"{where}: residual has unknown key(s) {', '.join(unknown)}; "
                             f"valid: {', '.join(sorted(fields))}")
        try:
            return cls(**doc)
        except (TypeError, ValueError) as err:
            raise ValueError(f"{where}: {err}") from None

    def make_base(self) -> Any:
        """A fresh base controller with the recorded gains."""
        from pam_gym import controllers

        return controllers.make(self.base, **self.base_gains)


def residual_observation_space(error_integral: bool) -> gym.spaces.Box:
    """The policy's observation space: the env's fields (with the error integral if
    asked), then PISMC's command (bound 1)."""
    bounds = np.concatenate([observation_bounds(error_integral),
                             np.ones(1, np.float32)]).astype(np.float32)
    assert bounds.shape == (residual_observation_size(error_integral),)
    return gym.spaces.Box(-bounds, bounds, bounds.shape, np.float32)


class ResidualCore:
    """The residual's arithmetic for n rigs, shared by the controller and the training
    envs (module docs): PISMC every loop call, the policy's observation at its
    decisions, the held correction, and the applied command.

    The callers drive it in this order, per loop call k of each rig: :meth:`base_actions`
    on the call's observation (PISMC, one batched call), at a decision
    :meth:`observe` (the policy's observation) and :meth:`hold` (its action), then
    :meth:`applied`.

    :param spec: the residual's settings.
    """

    def __init__(self, spec: ResidualSpec) -> None:
        from pam_gym.baselines.policy import PolicyObservation

        self.spec = spec
        self.base = spec.make_base()
        self.rebuild = PolicyObservation(spec.error_integral, extra=1)
        self.n = 0
        self.decimation = 1
        self.delta = np.zeros((0, 1), np.float32)
        self._gain = 0.0
        self._low, self._high = -1.0, 1.0

    def reset(self, n: int, *, dt_s: float, observation_space: gym.spaces.Box,
              action_space: gym.spaces.Box, u_max_v: float = _U_MAX_V) -> None:
        """Clear the state of n rigs (PISMC's with it) for a loop of period ``dt_s``.

        :raises ValueError: a loop rate that is not an integer multiple of the policy's,
            a bound above ``u_max_v``, or what PISMC's reset refuses.
        """
        hz = self.spec.policy_hz
        ratio = 1.0 / (hz * float(dt_s))
        decimation = round(ratio)
        if decimation < 1 or abs(ratio - decimation) > 1e-6 * decimation:
            raise ValueError(f"the residual policy acts at {hz:g} Hz; the loop's "
                             f"{1.0 / float(dt_s):g} Hz must be an integer multiple of it "
                             "(e.g. 1000 Hz)")
        check_bound(self.spec.bound_v, float(u_max_v))
        self.base.reset_batch(n, dt_s=dt_s, observation_space=observation_space,
                              action_space=action_space, u_max_v=u_max_v)
        self.n = n
        self.decimation = decimation
        self._gain = self.spec.bound_v / float(u_max_v)
        self._low = float(action_space.low[0])
        self._high = float(action_space.high[0])
        self.rebuild.reset(n, decimation * float(dt_s))
        self.delta = np.zeros((n, 1), np.float32)

    def reset_rows(self, rows: np.ndarray) -> None:
        """Start new episodes on some rigs only (the others keep their state)."""
        self.base._st[rows] = 0.0  # BaseBatchController: the state a reset zeroes
        self.rebuild.reset_rows(rows)
        self.delta[rows] = 0.0

    def base_actions(self, obs: np.ndarray) -> np.ndarray:
        """PISMC's actions (its command / u_max) for one loop observation per rig:
        (n, 9) in, (n, 1) float32 out; NaN for a rig whose command is not finite."""
        try:
            return self.base.act_batch(obs)
        except NonFiniteCommandError as err:
            return err.actions

    def observe(self, obs: np.ndarray, base: np.ndarray,
                rows: np.ndarray | None = None) -> np.ndarray:
        """The policy's observation at a decision: (m, size) float32 for the ``rows``
        (default all) of the loop observations ``obs`` and PISMC's actions ``base``."""
        sel = slice(None) if rows is None else rows
        p = self.rebuild.rebuild(obs[sel], self.delta[sel, 0], rows)
        p[:, -1] = base[sel, 0]
        return p

    def hold(self, delta: np.ndarray, rows: np.ndarray | None = None) -> None:
        """Hold the policy's actions (n, 1), clipped to [-1, 1], until its next decision."""
        d = np.clip(np.asarray(delta, np.float32).reshape(-1, 1), -1.0, 1.0)
        if rows is None:
            self.delta = d.astype(np.float32)
        else:
            self.delta[rows] = d

    def applied(self, base: np.ndarray) -> np.ndarray:
        """The commands applied now: ``clip(base + (b / u_max) delta)`` (n, 1) float32."""
        return np.clip(base.astype(np.float64) + self._gain * self.delta.astype(np.float64),
                       self._low, self._high).astype(np.float32)


def _inner_env(env: gym.Env) -> Any:
    """The ``PAM-Track-v0`` env under ``env``'s wrappers, checked for a residual."""
    from pam_gym.env import PAMTrackEnv

    base = env.unwrapped
    if not isinstance(base, PAMTrackEnv):
        raise TypeError(f"PISMCResidual wraps a PAM-Track-v0 env, not {type(base).__name__}")
    if env.observation_space.shape != observation_bounds(False).shape:
        raise ValueError("PISMCResidual needs the env's nine-field observation (PISMC reads "
                         "it): make the env without error_integral and pass "
                         "error_integral=True to PISMCResidual instead")
    return base


class PISMCResidual(gym.Wrapper):
    """One ``PAM-Track-v0`` env at the loop rate as an env at the policy rate whose
    action is the correction to PISMC's command (module docs); rl-zoo3's
    ``env_wrapper`` of ``baselines/hyperparams/pismc_ppo.yml``.

    Spaces: action Box(-1, 1, (1,)) (the correction over the bound); observation
    :func:`residual_observation_space`. ``step(a)`` runs N = ``control_hz /
    policy_hz`` env steps (fewer if the episode ends first) and returns the policy's
    next observation, the env's rewards summed and divided by N, the env's
    ``terminated`` and ``truncated`` and its last ``info``. :attr:`applied` holds the
    commands (actions) the N steps applied, :attr:`pismc` PISMC's own.

    :param env: a ``PAM-Track-v0`` env (its nine-field observation) at the loop rate.
    :param bound_v: the correction's bound, V, in (0, 2.5] (default 0.5).
    :param policy_hz: the policy's rate, Hz (default 100); the env's ``control_hz``
        must be an integer multiple of it.
    :param error_integral: give the policy the error integral (rebuilt at its rate).
    :raises TypeError, ValueError: a bad bound or rate, or an env that is not
        ``PAM-Track-v0`` with its nine-field observation.
    """

    def __init__(self, env: gym.Env, bound_v: float = DEFAULT_BOUND_V,
                 policy_hz: float = DEFAULT_POLICY_HZ, error_integral: bool = False) -> None:
        super().__init__(env)
        self._pam = _inner_env(env)
        self.spec_residual = ResidualSpec(bound_v, policy_hz, error_integral)
        self.core = ResidualCore(self.spec_residual)
        self.observation_space = residual_observation_space(self.spec_residual.error_integral)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        # checks the rates now, not at the first reset
        self.core.reset(1, dt_s=self._pam.dt, observation_space=env.observation_space,
                        action_space=env.action_space)
        self._base = np.zeros((1, 1), np.float32)
        #: the actions applied to the env over the last step, (steps, 1) float32
        self.applied = np.zeros((0, 1), np.float32)
        #: PISMC's actions over the last step (before the correction), (steps, 1) float32
        self.pismc = np.zeros((0, 1), np.float32)

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset the env and PISMC; the policy's first observation."""
        obs, info = self.env.reset(seed=seed, options=options)
        self.core.reset(1, dt_s=self._pam.dt, observation_space=self.env.observation_space,
                        action_space=self.env.action_space, u_max_v=float(self._pam.params.u_max))
        self._base = self.core.base_actions(obs[None])
        self.applied = np.zeros((0, 1), np.float32)
        return self.core.observe(obs[None], self._base)[0], info

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One policy step: N env steps with the correction ``action`` held."""
        a = np.asarray(action, dtype=np.float32).reshape(1, 1)
        if not np.isfinite(a).all():
            raise ValueError(f"action = {action!r} is not finite; pass a number in [-1, 1]")
        core, n = self.core, self.core.decimation
        core.hold(a)
        total = 0.0
        applied, pismc = [], []
        for i in range(n):
            u = core.applied(self._base)
            if not np.isfinite(u).all():
                raise NonFiniteCommandError(f"PISMC's command is not finite at step {i}",
                                            np.zeros(1, np.int64), u)
            applied.append(u[0])
            pismc.append(self._base[0])
            obs, r, terminated, truncated, info = self.env.step(u[0])
            total += float(r)
            if terminated or truncated:
                break
            self._base = core.base_actions(obs[None])
        self.applied = np.array(applied, np.float32)
        self.pismc = np.array(pismc, np.float32)
        if terminated or truncated:
            return (core.observe(obs[None], self._base)[0], total / n, terminated,
                    truncated, info)
        return core.observe(obs[None], self._base)[0], total / n, False, False, info


def _policy_controller() -> type:
    from pam_gym.baselines.policy import PolicyController

    return PolicyController


class ResidualController(_policy_controller()):  # type: ignore[misc]
    """``controllers.make("pismc+ppo")``: PISMC at the loop rate plus a trained policy's
    bounded, held correction (module docs); a
    :class:`pam_gym.baselines.policy.PolicyController` in everything else (files,
    statistics, the compiled actor, batches: rig i of a batch gets bit for bit what it
    gets alone).

    The residual's settings (bound, base gains, policy rate, error integral) come from
    the model card pam-train wrote (``residual``); a bare zip needs ``bound_v`` and
    ``policy_hz``.

    :param family: a residual family (``pismc+ppo``).
    :param model_path: as :class:`~pam_gym.baselines.policy.PolicyController` (default:
        the family's shipped agent, else its lowest shipped seed).
    :param bound_v: the bound, V: needed for a zip nothing describes; elsewhere it must
        agree with the card.
    :raises ValueError: a bound that is bad or contradicts the card, a card without its
        ``residual``, or what :class:`~pam_gym.baselines.policy.PolicyController` refuses.
    """

    def __init__(self, family: str = "pismc+ppo", model_path: Any = None, *,
                 policy_hz: float | None = None, vecnormalize: Any = None,
                 deterministic: bool = True, bound_v: float | None = None) -> None:
        if bound_v is not None:
            bound_v = check_bound(bound_v)
        self._bound_given = bound_v
        super().__init__(family, model_path, policy_hz=policy_hz, vecnormalize=vecnormalize,
                         deterministic=deterministic)
        if not self.family.is_residual:
            raise ValueError(f"{self.family.name!r} is not a residual family")
        self.spec = self._residual_spec()
        self.core = ResidualCore(self.spec)

    # --- what differs from a plain policy ---------------------------------------------
    def observation_sizes(self) -> dict[int, bool]:
        """Observation length -> whether it has the error integral (one field more than
        a plain policy's: PISMC's command)."""
        return {residual_observation_size(False): False, residual_observation_size(True): True}

    def _residual_spec(self) -> ResidualSpec:
        files = self.files
        doc = files.residual
        if doc is None:
            if files.layout != "zip":
                raise ValueError(f"{str(files.model)!r}: its files do not describe a residual "
                                 "policy (no 'residual' in its model card or env_wrapper in "
                                 "its config); it is not a pismc+ppo agent")
            if self._bound_given is None:
                raise ValueError(f"{str(files.model)!r} is a bare zip: pass the bound it was "
                                 f"trained with, bound_v=... V (e.g. {DEFAULT_BOUND_V})")
            return ResidualSpec(self._bound_given, self.policy_hz, self.error_integral)
        spec = ResidualSpec.from_dict(doc, str(files.model))
        if self._bound_given is not None and not math.isclose(self._bound_given, spec.bound_v):
            raise ValueError(f"bound_v = {self._bound_given:g} V contradicts "
                             f"{str(files.model)!r}, trained with {spec.bound_v:g} V; drop "
                             "bound_v")
        if spec.error_integral != self.error_integral or spec.policy_hz != self.policy_hz:
            raise ValueError(f"{str(files.model)!r}: its residual settings {doc} do not match "
                             "the model and its card")
        return spec

    # --- the protocols ------------------------------------------------------------------
    def reset_batch(self, n: int, *, dt_s: float, observation_space: gym.spaces.Box,
                    action_space: gym.spaces.Box, u_max_v: float = 2.5) -> None:
        """Clear the state of ``n`` rigs (PISMC's too); see
        :class:`pam_gym.controllers.base.BatchController`.

        :raises ValueError: as :meth:`PolicyController.reset_batch`, or a bound above
            ``u_max_v``.
        """
        super().reset_batch(n, dt_s=dt_s, observation_space=observation_space,
                            action_space=action_space, u_max_v=u_max_v)
        self.core.reset(self.n, dt_s=self.dt_s, observation_space=observation_space,
                        action_space=action_space, u_max_v=self.u_max_v)

    def _act(self, obs: np.ndarray) -> np.ndarray:
        core = self.core
        base = core.base_actions(obs)
        if self._k % self.decimation == 0:
            p_obs = core.observe(obs, base)
            self.policy_obs = p_obs
            self.decisions += 1
            try:
                delta = self._policy_actions(p_obs)
            except NonFiniteCommandError as err:
                delta = err.actions
            core.hold(delta)
        self._k += 1
        u = core.applied(base)
        bad = ~np.isfinite(u[:, 0])
        if bad.any():
            rigs = np.flatnonzero(bad)
            raise NonFiniteCommandError(
                f"{self.name}: the command of rig {rigs[0]} is not finite (PISMC's action "
                f"{base[rigs[0], 0]}, correction {core.delta[rigs[0], 0]}; {rigs.size} of "
                f"{u.shape[0]} rigs failed)", rigs, u)
        return u

    def __repr__(self) -> str:
        return (f"ResidualController(family={self.name!r}, model={str(self.files.model)!r}, "
                f"bound_v={self.spec.bound_v:g}, policy_hz={self.policy_hz:g})")
