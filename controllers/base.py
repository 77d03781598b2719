"""The controller protocol and the small base class every built-in controller shares.

A controller sees only the observation (``pam_gym.observation``: what the rig measures,
the reference and its own last command); it never sees the environment's ``info``.
The loop is::

    ctrl = controllers.make("pismc")
    ctrl.reset(dt_s=1e-3, observation_space=env.observation_space,
               action_space=env.action_space)
    obs, info = env.reset(seed=0)
    while True:
        obs, reward, terminated, truncated, info = env.step(ctrl.act(obs))

Units: the built-in controllers compute a valve command in volts and return the action
``u / u_max_v`` (the environment maps the action [-1, 1] linearly onto +-2.5 V).

Gains are frozen dataclasses (one per controller): each field's metadata carries its
unit and the constraint it must meet, checked once at construction by
:func:`validate_gains`; a bad value raises ``ValueError`` naming the gain, the
constraint and a fix.
"""

from __future__ import annotations

import abc
import dataclasses
import math
from typing import Any, ClassVar, Protocol, runtime_checkable

import gymnasium as gym
import numpy as np

from pam_gym.controllers.filters import check_sample_time
from pam_gym.observation import OBS_SIZE, Measurement, decode

__all__ = [
    "Controller",
    "BaseController",
    "gain",
    "validate_gains",
    "build_gains",
]


@runtime_checkable
class Controller(Protocol):
    """What the evaluation harness and the registry expect of a controller."""

    name: str

    def reset(
        self,
        *,
        dt_s: float,
        observation_space: gym.spaces.Box,
        action_space: gym.spaces.Box,
        u_max_v: float = 2.5,
    ) -> None:
        """Clear all internal state before an episode.

        :param dt_s: sample (control) period, s.
        :param observation_space: the environment's observation space (9 fields).
        :param action_space: the environment's action space, Box(-1, 1, (1,)).
        :param u_max_v: the valve voltage that the action 1.0 stands for, V.
        """

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The action for one observation: float32, shape (1,), inside the action space."""


def gain(default: Any, unit: str, constraint: str = "positive", doc: str = "") -> Any:
    """A gain field: ``constraint`` is ``positive`` (> 0), ``nonnegative`` (>= 0),
    ``positive_or_inf`` (> 0, ``math.inf`` allowed: "switched off") or ``bool``; ``unit``
    and ``doc`` go into error messages and docs."""
    return dataclasses.field(
        default=default, metadata={"unit": unit, "constraint": constraint, "doc": doc}
    )


def validate_gains(gains: Any) -> None:
    """Check every field of a gains dataclass against its declared constraint.

    :raises ValueError: naming the gain, the constraint and the fix.
    """
    owner = type(gains).__name__
    for f in dataclasses.fields(gains):
        value = getattr(gains, f.name)
        constraint = f.metadata.get("constraint", "positive")
        unit = f.metadata.get("unit", "")
        default = f.default
        if constraint == "bool":
            if not isinstance(value, (bool, np.bool_)):
                raise ValueError(f"{owner}: {f.name} = {value!r} must be True or False")
            continue
        ok_type = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
            value, (bool, np.bool_)
        )
        if not ok_type:
            raise ValueError(
                f"{owner}: {f.name} = {value!r} must be a real number in {unit} "
                f"(default {default!r})"
            )
        value = float(value)
        if constraint == "positive_or_inf":
            if math.isnan(value) or value <= 0.0:
                raise ValueError(
                    f"{owner}: {f.name} = {value!r} must be > 0 ({unit}) or math.inf to "
                    f"switch it off; pass e.g. the default {default!r}"
                )
            continue
        bad = not math.isfinite(value) or (
            value <= 0.0 if constraint == "positive" else value < 0.0
        )
        if bad:
            relation = "> 0" if constraint == "positive" else ">= 0"
            raise ValueError(
                f"{owner}: {f.name} = {value!r} must be finite and {relation} ({unit}); "
                f"pass a value {relation} such as the default {default!r}"
            )


def build_gains(gains_cls: type, overrides: dict[str, Any]) -> Any:
    """Default gains of ``gains_cls`` with ``overrides`` applied and validated.

    :raises ValueError: an unknown gain name (the message lists the valid gains) or a
        bad value.
    """
    valid = [f.name for f in dataclasses.fields(gains_cls)]
    unknown = sorted(set(overrides) - set(valid))
    if unknown:
        raise ValueError(
            f"unknown gain(s) {', '.join(unknown)} for {gains_cls.__name__}; valid gains: "
            + ", ".join(
                f"{f.name} [{f.metadata.get('unit', '')}]" for f in dataclasses.fields(gains_cls)
            )
        )
    gains = gains_cls(**overrides)
    validate_gains(gains)
    return gains


class BaseController(abc.ABC):
    """Shared machinery: space checks, observation decoding, volts -> action.

    Subclasses set ``name`` and ``Gains`` (a frozen dataclass built with :func:`gain`),
    and implement :meth:`_reset_state` and :meth:`_control` (a
    :class:`~pam_gym.observation.Measurement` in SI units -> valve command in V).

    :param overrides: gain name -> value, replacing the defaults of ``Gains``.
    """

    name: str = "base"
    Gains: ClassVar[type]

    def __init__(self, **overrides: Any) -> None:
        self.gains = build_gains(self.Gains, overrides)
        self.dt_s: float | None = None
        self.u_max_v = 2.5
        self._low = -1.0
        self._high = 1.0

    # --- the protocol -----------------------------------------------------------------
    def reset(
        self,
        *,
        dt_s: float,
        observation_space: gym.spaces.Box,
        action_space: gym.spaces.Box,
        u_max_v: float = 2.5,
    ) -> None:
        """Clear all internal state; see :class:`Controller`."""
        self.dt_s = check_sample_time(dt_s)
        u_max_v = float(u_max_v)
        if not math.isfinite(u_max_v) or u_max_v <= 0.0:
            raise ValueError(f"u_max_v = {u_max_v!r} must be finite and > 0 V (paper: 2.5)")
        if not isinstance(action_space, gym.spaces.Box) or action_space.shape != (1,):
            raise ValueError(
                f"{self.name} needs a Box action space of shape (1,) (the valve command), "
                f"got {action_space!r}"
            )
        if not isinstance(observation_space, gym.spaces.Box) or observation_space.shape != (
            OBS_SIZE,
        ):
            raise ValueError(
                f"{self.name} needs the PAM-Track observation, a Box of shape ({OBS_SIZE},) "
                f"(pam_gym.observation), got {observation_space!r}"
            )
        self.u_max_v = u_max_v
        self._low = float(action_space.low[0])
        self._high = float(action_space.high[0])
        self._reset_state()

    def act(self, obs: np.ndarray) -> np.ndarray:
        """The action for one observation (float32, shape (1,), inside the action space)."""
        if self.dt_s is None:
            raise RuntimeError(f"{self.name}: call reset(dt_s=..., ...) before act()")
        obs = np.asarray(obs)
        if obs.shape != (OBS_SIZE,):
            raise ValueError(
                f"{self.name}: one observation of shape ({OBS_SIZE},) expected, got "
                f"{obs.shape}; controllers act on one environment at a time"
            )
        u_v = float(self._control(decode(obs)))
        if not math.isfinite(u_v):
            raise FloatingPointError(
                f"{self.name} computed a non-finite command ({u_v}) from observation {obs}"
            )
        return self.volts_to_action(u_v)

    # --- helpers --------------------------------------------------------------------
    def volts_to_action(self, u_v: float) -> np.ndarray:
        """Valve command (V) -> action u / u_max_v, clipped to the action space."""
        a = min(max(u_v / self.u_max_v, self._low), self._high)
        return np.array([a], dtype=np.float32)

    def clip_volts(self, u_v: float) -> float:
        """Clip a command to +-u_max_v, V."""
        return min(max(u_v, -self.u_max_v), self.u_max_v)

    @abc.abstractmethod
    def _reset_state(self) -> None:
        """Rebuild filters and clear every state (``self.dt_s`` is set)."""

    @abc.abstractmethod
    def _control(self, m: Measurement) -> float:
        """One sample: measurement in SI units -> valve command, V."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, gains={self.gains})"
