"""The controller protocols and the base classes of the built-in controllers and yours.

A controller sees only the observation (``pam_gym.observation``: what the rig measures,
the reference and its own last command); it never sees the environment's ``info``.

Two protocols. :class:`Controller` acts on one rig::

    ctrl = controllers.make("pismc")
    ctrl.reset(dt_s=1e-3, observation_space=env.observation_space,
               action_space=env.action_space)
    obs, info = env.reset(seed=0)
    while True:
        obs, reward, terminated, truncated, info = env.step(ctrl.act(obs))

:class:`BatchController` acts on ``n`` independent rigs at once, one row each::

    ctrl.reset_batch(n, dt_s=1e-3, observation_space=single_observation_space,
                     action_space=single_action_space)
    actions = ctrl.act_batch(obs)      # obs (n, 9) -> actions (n, 1), float32

``reset_batch(n, *, dt_s, observation_space, action_space, u_max_v=2.5)`` clears the
state of n rigs (the spaces are those of ONE rig: Box (9,) and Box (1,)), and
``act_batch(obs)`` takes an (n, 9) float32 (or float64) batch in the observation layout
of :mod:`pam_gym.observation` and returns (n, 1) float32 actions inside the action
space. Row i of the result depends on row i of the inputs only: rig i of a batch gets,
bit for bit, the actions it gets alone. Every built-in controller is both: its ``reset``
is ``reset_batch(1, ...)`` and its ``act(obs)`` is ``act_batch(obs[None])[0]``, the same
compiled code. :func:`is_batched` tells a harness whether it may batch a controller; a
third-party controller with only ``reset``/``act`` still follows :class:`Controller`,
and a harness runs it one rig at a time.

Two base classes. :class:`BaseController` is for your own controllers in Python: one
rig, ``_control(measurement) -> volts``. :class:`BaseBatchController` is what the
built-in classical controllers derive from: the state of n rigs in one float64 array
and the law in one numba kernel over the rigs.

Errors: a batch of the wrong shape or a count other than reset_batch's ``n`` is a
``ValueError`` naming both; a non-float observation a ``TypeError``; a non-finite
command a :class:`NonFiniteCommandError` (a ``FloatingPointError``) that says which
rigs failed and carries the other rigs' actions.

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
from numba import njit
from numpy.typing import NDArray

from pam_gym.controllers.filters import check_batch_size, check_sample_time, clip
from pam_gym.observation import OBS_SIZE, Measurement, decode

__all__ = [
    "BatchController",
    "Controller",
    "BaseBatchController",
    "BaseController",
    "NonFiniteCommandError",
    "build_gains",
    "check_observation",
    "check_observation_batch",
    "check_spaces",
    "gain",
    "is_batched",
    "validate_gains",
]


@runtime_checkable
class Controller(Protocol):
    """What the evaluation harness and the registry expect of a controller: one rig.

    A controller that can also step many rigs at once follows :class:`BatchController`
    as well (``reset_batch(n, ...)``, ``act_batch(obs (n, 9)) -> (n, 1)``); its
    ``reset``/``act`` must then be the case n = 1 of the same code. :func:`is_batched`
    tells the two kinds apart.
    """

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


@runtime_checkable
class BatchController(Protocol):
    """A controller that steps ``n`` independent rigs at once (module docstring).

    Rig i's actions depend on row i of the observations only, bit for bit the actions
    the same rig gets alone through :class:`Controller`'s ``reset``/``act``.
    """

    name: str

    def reset_batch(
        self,
        n: int,
        *,
        dt_s: float,
        observation_space: gym.spaces.Box,
        action_space: gym.spaces.Box,
        u_max_v: float = 2.5,
    ) -> None:
        """Clear the state of ``n`` independent rigs before their episodes.

        :param n: number of rigs (rows of every later batch), >= 1.
        :param dt_s: sample (control) period, s, the same for every rig.
        :param observation_space: ONE rig's observation space, Box of shape (9,).
        :param action_space: ONE rig's action space, Box(-1, 1, (1,)).
        :param u_max_v: the valve voltage that the action 1.0 stands for, V.
        """

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        """The actions for one observation per rig: (n, 9) float32 in (the layout of
        :mod:`pam_gym.observation`), (n, 1) float32 out, inside the action space."""


def is_batched(ctrl: Any) -> bool:
    """Whether ``ctrl`` follows :class:`BatchController` (has ``name``, ``reset_batch``
    and ``act_batch``); a harness runs any other controller one rig at a time."""
    return isinstance(ctrl, BatchController)


class NonFiniteCommandError(FloatingPointError):
    """A controller computed a non-finite command for one or more rigs of a batch.

    The other rigs' state has advanced normally and their actions are valid; a failed
    rig's state is no longer finite, so it fails again at every later call until the next
    reset (a harness records it and carries on with the others' actions).

    :param message: what happened. :param rigs: indices of the failing rigs, int64.
    :param actions: the batch's actions, (n, 1) float32, NaN at the failing rigs.
    """

    def __init__(self, message: str, rigs: NDArray[np.int64], actions: NDArray[np.float32]):
        super().__init__(message)
        self.rigs = rigs
        self.actions = actions


# --- input checks shared by every built-in controller -------------------------------------
def check_spaces(owner: str, observation_space: Any, action_space: Any) -> tuple[float, float]:
    """Check ONE rig's spaces: Box (9,) observations and a Box (1,) action.

    :return: the action bounds (low, high).
    :raises ValueError: naming the space and the shape expected.
    """
    if not isinstance(action_space, gym.spaces.Box) or action_space.shape != (1,):
        raise ValueError(
            f"{owner} needs a Box action space of shape (1,) (the valve command), "
            f"got {action_space!r}; pass one rig's space (a vector env's "
            "single_action_space)"
        )
    if not isinstance(observation_space, gym.spaces.Box) or observation_space.shape != (
        OBS_SIZE,
    ):
        raise ValueError(
            f"{owner} needs the PAM-Track observation, a Box of shape ({OBS_SIZE},) "
            f"(pam_gym.observation), got {observation_space!r}; pass one rig's space (a "
            "vector env's single_observation_space)"
        )
    return float(action_space.low[0]), float(action_space.high[0])


_F32 = np.dtype(np.float32)
_ONE = (OBS_SIZE,)


def _float_array(obs: Any, owner: str) -> np.ndarray:
    arr = obs if isinstance(obs, np.ndarray) else np.asarray(obs)
    if arr.dtype != np.float32 and arr.dtype != np.float64:
        raise TypeError(
            f"{owner}: observations must be float32 (the env's dtype) or float64, got "
            f"dtype {arr.dtype}; pass the env's observation unchanged"
        )
    return arr


def check_observation(obs: Any, owner: str) -> np.ndarray:
    """One observation as a float32/float64 array of shape (9,).

    :raises TypeError: another dtype. :raises ValueError: another shape.
    """
    if type(obs) is np.ndarray and obs.dtype is _F32 and obs.shape == _ONE:
        return obs  # the env's observation: the common case, checked in a few 100 ns
    arr = _float_array(obs, owner)
    if arr.shape != (OBS_SIZE,):
        raise ValueError(
            f"{owner}: one observation of shape ({OBS_SIZE},) expected, got {arr.shape}; "
            "for a batch of rigs use reset_batch(n, ...) and act_batch(obs)"
        )
    return arr


def check_observation_batch(obs: Any, n: int, owner: str) -> np.ndarray:
    """A batch of observations as a float32/float64 array of shape (n, 9).

    :raises TypeError: another dtype. :raises ValueError: another shape, or a number
        of rows other than the ``n`` of ``reset_batch``.
    """
    arr = _float_array(obs, owner)
    if arr.ndim != 2 or arr.shape[1] != OBS_SIZE:
        raise ValueError(
            f"{owner}: act_batch takes a batch of shape (n, {OBS_SIZE}), one observation "
            f"per row, got shape {arr.shape}"
        )
    if arr.shape[0] != n:
        raise ValueError(
            f"{owner}: the batch has {arr.shape[0]} rows but reset_batch was given "
            f"n = {n} rigs; pass one observation per rig, or reset_batch({arr.shape[0]}, "
            "...) first"
        )
    return arr


def raise_non_finite(owner: str, out: NDArray[np.float32], obs: np.ndarray,
                     commands: NDArray[np.float64]) -> None:
    """Raise :class:`NonFiniteCommandError` for the rigs whose action is NaN."""
    rigs = np.flatnonzero(np.isnan(out[:, 0]))
    i = int(rigs[0])
    raise NonFiniteCommandError(
        f"{owner} computed a non-finite command ({commands[i]}) from observation "
        f"{obs[i]} (rig {i}; {rigs.size} of {out.shape[0]} rigs failed)", rigs, out)


@njit(cache=True, inline="always")
def store_action(out: np.ndarray, i: int, u_v: float, u_max_v: float, low: float,
                 high: float) -> int:
    """Write rig i's action ``clip(u_v / u_max_v, low, high)`` (float32) into ``out``;
    NaN and return 1 when the command is not finite, else return 0."""
    if not math.isfinite(u_v):
        out[i, 0] = np.nan
        return 1
    out[i, 0] = clip(u_v / u_max_v, low, high)
    return 0


# --- gains ----------------------------------------------------------------------------------
def gain(default: Any, unit: str, constraint: str = "positive", doc: str = "",
         tune: tuple[float, float] | None = None, log: bool = True) -> Any:
    """A gain field: ``constraint`` is ``positive`` (> 0), ``nonnegative`` (>= 0),
    ``positive_or_inf`` (> 0, ``math.inf`` allowed: "switched off") or ``bool``; ``unit``
    and ``doc`` go into error messages and docs.

    ``tune`` is the range ``pam-tune`` searches (:mod:`pam_gym.eval.tune`), in ``unit``:
    ``(low, high)``, log-uniform with ``log=True`` (the default: gains span decades, and
    ``low`` must then be > 0), uniform with ``log=False``. A bool gain is a structural
    switch and is searched only when declared with ``tune=(False, True)``. ``None`` (the
    default): the gain is not tuned and keeps its default. The range must be finite, hold
    the default and meet the constraint; anything else is a ``ValueError`` here, when the
    controller's module is imported.
    """
    metadata: dict[str, Any] = {"unit": unit, "constraint": constraint, "doc": doc}
    if tune is not None:
        metadata["tune"] = _check_tune_range(default, unit, constraint, tune, log)
        metadata["log"] = bool(log) and constraint != "bool"
    return dataclasses.field(default=default, metadata=metadata)


def _check_tune_range(default: Any, unit: str, constraint: str, tune: Any,
                      log: bool) -> tuple[Any, Any]:
    """``tune`` as a checked ``(low, high)`` pair (see :func:`gain`)."""
    if constraint == "bool":
        if tuple(tune) != (False, True) or not all(isinstance(v, bool) for v in tune):
            raise ValueError(f"tune = {tune!r} of a bool gain must be (False, True): a "
                             "switch is searched over both values or not at all (tune=None)")
        return (False, True)
    try:
        low, high = (float(v) for v in tune)
    except (TypeError, ValueError):
        raise ValueError(f"tune = {tune!r} must be a pair (low, high) of numbers in "
                         f"{unit}, or None (not tuned)") from None
    where = f"tune = ({low:g}, {high:g}) {unit}"
    if not (math.isfinite(low) and math.isfinite(high) and low < high):
        raise ValueError(f"{where}: must be finite with low < high")
    if log and low <= 0.0:
        raise ValueError(f"{where}: a log-uniform range needs low > 0; raise low or pass "
                         "log=False")
    floor_ok = low > 0.0 if constraint in ("positive", "positive_or_inf") else low >= 0.0
    if not floor_ok:
        raise ValueError(f"{where}: reaches values the constraint {constraint!r} refuses")
    if not low <= float(default) <= high:
        raise ValueError(f"{where}: must hold the default {default!r} (the search starts "
                         "there)")
    return (low, high)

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


class _GainsController:
    """What both base classes share: gains, the reset checks, the repr."""

    name: str = "base"
    Gains: ClassVar[type]

    def __init__(self, **overrides: Any) -> None:
        self.gains = build_gains(self.Gains, overrides)
        self.dt_s: float | None = None
        self.u_max_v = 2.5
        self._low = -1.0
        self._high = 1.0

    def _check_reset(self, dt_s: float, observation_space: Any, action_space: Any,
                     u_max_v: float) -> None:
        dt_s = check_sample_time(dt_s)
        u_max = float(u_max_v)
        if not math.isfinite(u_max) or u_max <= 0.0:
            raise ValueError(f"u_max_v = {u_max_v!r} must be finite and > 0 V (paper: 2.5)")
        self._low, self._high = check_spaces(self.name, observation_space, action_space)
        self.dt_s = dt_s
        self.u_max_v = u_max

    def __repr__(self) -> str:
        return f"{type(self).__name__}(name={self.name!r}, gains={self.gains})"


class BaseController(_GainsController, abc.ABC):
    """A one-rig controller written in Python: the base class for your own.

    Gives the space checks, the observation decoded into SI units, gain validation and
    volts -> action. Subclasses set ``name`` and ``Gains`` (a frozen dataclass built with
    :func:`gain`), and implement :meth:`_reset_state` and :meth:`_control` (a
    :class:`~pam_gym.observation.Measurement` in SI units -> valve command in V). Such a
    controller follows :class:`Controller` only; a harness runs it one rig at a time.
    The built-in controllers derive from :class:`BaseBatchController` instead.

    :param overrides: gain name -> value, replacing the defaults of ``Gains``.
    """

    def reset(
        self,
        *,
        dt_s: float,
        observation_space: gym.spaces.Box,
        action_space: gym.spaces.Box,
        u_max_v: float = 2.5,
    ) -> None:
        """Clear all internal state; see :class:`Controller`."""
        self._check_reset(dt_s, observation_space, action_space, u_max_v)
        self._reset_state()

    def act(self, obs: np.ndarray) -> NDArray[np.float32]:
        """The action for one observation (float32, shape (1,), inside the action space).

        :raises NonFiniteCommandError: the command is not finite.
        """
        if self.dt_s is None:
            raise RuntimeError(f"{self.name}: call reset(dt_s=..., ...) before act()")
        obs = check_observation(obs, self.name)
        u_v = float(self._control(decode(obs)))
        if not math.isfinite(u_v):
            raise NonFiniteCommandError(
                f"{self.name} computed a non-finite command ({u_v}) from observation {obs}",
                np.zeros(1, np.int64), np.full((1, 1), np.nan, np.float32))
        return self.volts_to_action(u_v)

    def volts_to_action(self, u_v: float) -> NDArray[np.float32]:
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


def act_one_rig(ctrl: Any, obs: np.ndarray) -> NDArray[np.float32]:
    """The scalar ``act(obs)`` of a batch controller reset for one rig:
    ``ctrl._act(obs[None])[0]`` after the checks (shape (1,) float32 out).

    Shared by :class:`BaseBatchController` and the policy controllers, whose
    ``_act`` takes an already checked (n, 9) batch.

    :raises RuntimeError: before ``reset``, or after a ``reset_batch`` of n > 1.
    """
    if ctrl.dt_s is None:
        raise RuntimeError(f"{ctrl.name}: call reset(dt_s=..., ...) before act()")
    if ctrl.n != 1:
        raise RuntimeError(f"{ctrl.name} was reset for n = {ctrl.n} rigs: use "
                           "act_batch(obs) with one row per rig, or reset(...) for one")
    return ctrl._act(check_observation(obs, ctrl.name)[None])[0]


class BaseBatchController(_GainsController, abc.ABC):
    """The built-in classical controllers' base: both protocols on one compiled kernel.

    Subclasses set ``name``, ``Gains`` (a frozen dataclass built with :func:`gain`),
    ``COLUMNS`` (the number of float64 state values per rig) and ``LAST`` (the names of
    the internals their law records per rig), and implement :meth:`_reset_state` (the
    constants of the law for ``self.dt_s``) and the law: normally one numba kernel
    looping over the rigs (decode the observation row, the law in volts,
    :func:`store_action`), offered by a method ``compiled_step()`` (what the built-in
    controllers do; a harness can then run the whole episode loop compiled,
    :mod:`pam_gym.eval.rollout`), or else :meth:`_step` in any Python. The state of the
    n rigs is ONE array
    ``self._st`` of shape (n, COLUMNS + len(LAST)), zeroed by every reset: the law's
    state in the first COLUMNS columns, the recorded internals after them. Everything
    numeric happens in the kernel, so :meth:`act` (n = 1) and :meth:`act_batch` run the
    same code, and a rig's row never reads another's.

    :param overrides: gain name -> value, replacing the defaults of ``Gains``.
    """

    #: float64 state values per rig
    COLUMNS: ClassVar[int] = 0
    #: names of the per-rig internals the law records each sample (see :attr:`last`)
    LAST: ClassVar[tuple[str, ...]] = ()

    def __init__(self, **overrides: Any) -> None:
        super().__init__(**overrides)
        #: number of rigs of the last reset_batch (1 after reset)
        self.n = 0
        self._st = np.zeros((0, self.COLUMNS + len(self.LAST)))
        self._stepped = False

    # --- the protocols --------------------------------------------------------------------
    def reset_batch(
        self,
        n: int,
        *,
        dt_s: float,
        observation_space: gym.spaces.Box,
        action_space: gym.spaces.Box,
        u_max_v: float = 2.5,
    ) -> None:
        """Clear the state of ``n`` independent rigs; see :class:`BatchController`.

        :raises TypeError: ``n`` not an integer. :raises ValueError: ``n < 1``, a bad
            sample time, voltage or space.
        """
        n = check_batch_size(n)
        self._check_reset(dt_s, observation_space, action_space, u_max_v)
        self.n = n
        self._st = np.zeros((n, self.COLUMNS + len(self.LAST)))
        self._stepped = False
        self._reset_state()

    def reset(
        self,
        *,
        dt_s: float,
        observation_space: gym.spaces.Box,
        action_space: gym.spaces.Box,
        u_max_v: float = 2.5,
    ) -> None:
        """Clear all internal state for one rig: ``reset_batch(1, ...)``; see
        :class:`Controller`."""
        self.reset_batch(1, dt_s=dt_s, observation_space=observation_space,
                         action_space=action_space, u_max_v=u_max_v)

    def act_batch(self, obs: np.ndarray) -> NDArray[np.float32]:
        """The actions of all ``n`` rigs: (n, 9) observations in, (n, 1) float32 out.

        :raises RuntimeError: before :meth:`reset_batch`.
        :raises NonFiniteCommandError: a rig's command is not finite.
        """
        if self.dt_s is None:
            raise RuntimeError(f"{self.name}: call reset_batch(n, dt_s=..., ...) before "
                               "act_batch()")
        return self._act(check_observation_batch(obs, self.n, self.name))

    def act(self, obs: np.ndarray) -> NDArray[np.float32]:
        """The action for one observation (float32, shape (1,), inside the action space):
        ``act_batch(obs[None])[0]``.

        :raises RuntimeError: before :meth:`reset`, or after a ``reset_batch`` of n > 1.
        """
        return act_one_rig(self, obs)

    def _act(self, obs: np.ndarray) -> NDArray[np.float32]:
        out = np.empty((obs.shape[0], 1), np.float32)
        self._stepped = True
        if self._step(obs, out):
            commands = (self._st[:, self.COLUMNS + self.LAST.index("u")] if "u" in self.LAST
                        else np.full(obs.shape[0], np.nan))
            raise_non_finite(self.name, out, obs, commands)
        return out

    @property
    def last(self) -> dict[str, NDArray[np.float64]]:
        """The latest internals of every rig (for plots and tests): name -> array (n,)
        in SI units, the names in ``LAST``; empty before the first sample after a reset."""
        if not self._stepped:
            return {}
        return {k: self._st[:, self.COLUMNS + j].copy() for j, k in enumerate(self.LAST)}

    # --- for subclasses ---------------------------------------------------------------------
    @abc.abstractmethod
    def _reset_state(self) -> None:
        """Prepare the law's constants for ``self.dt_s`` and any state beyond ``self._st``
        (which reset_batch has zeroed for ``self.n`` rigs)."""

    def _step(self, obs: np.ndarray, out: NDArray[np.float32]) -> int:
        """One sample of every rig: write the actions into ``out`` (n, 1) (NaN for a
        non-finite command, see :func:`store_action`) and the internals into the LAST
        columns of ``self._st``; return the number of rigs whose command was not finite.

        By default ``kernel(obs, *args, out)`` with ``(kernel, args)`` from the
        subclass's ``compiled_step()``; a subclass without one overrides this.
        """
        hook = getattr(self, "compiled_step", None)
        if hook is None:
            raise NotImplementedError(
                f"{type(self).__name__} must define compiled_step() (its law as one numba "
                "kernel and its arguments) or override _step(obs, out)")
        kernel, args = hook()
        return kernel(obs, *args, out)

    # ``compiled_step()`` is optional, so not defined here (a harness tests for it with
    # pam_gym.eval.rollout.has_compiled_step). After reset_batch(n, ...) it returns
    # (kernel, args): a numba-compiled kernel with kernel(obs, *args, out) -> int doing
    # exactly what _step does for the rows of obs (r <= n of them; row i reads and
    # writes row i of the per-rig arrays only), and args the arrays it reads and
    # updates in place (the controller's state and constants), so that later
    # act_batch calls continue from them.
