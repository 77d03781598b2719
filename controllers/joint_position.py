"""The linear rig's position laws on PAM-Joint-v0: ``pismc_joint`` and ``pid_joint``.

The law is the existing one (:class:`pam_gym.controllers.pismc.PISMC`,
:class:`pam_gym.controllers.pid.PID`), reused, not copied: its compiled kernel runs on
a PAM-Track-v0 observation made from the joint's, with every angle carried to the cable
length at the pulley, ``x = r theta`` (and ``r omega``, ``r alpha``, ``r jerk``), so
the paper's gains in mm keep their meaning ("units carried through r"). Its
command ``u`` (V) then goes to the differential drive
(:mod:`pam_gym.controllers.joint_drive`): ``u1 = u_c + u``, ``u2 = u_c - u``, with
``u_c`` from the pressure-sum loop. The sign carries over: the rig's ``u > 0`` contracts
its muscle, here it fills muscle 1, whose contraction is ``x0 + r theta``.

What the law reads of the joint's observation (:data:`JOINT_OBS_INDEX`): ``theta_meas``,
``theta_ref``, ``omega_ref``, ``alpha_ref``, ``jerk_ref`` (as the rig's ``x_meas``,
``x_ref``, ``v_ref``, ``a_ref``, ``j_ref``); ``error_meas`` and ``omega_meas`` are carried
too. The rig's ``p_meas`` and ``u_prev`` have no counterpart (two pressures, two valves)
and are 0; only laws that do not read them are accepted (:data:`JOINT_LAWS`). The drive
reads ``p1_meas`` and ``p2_meas``. Nothing reads ``info``.

Gains: the law's own (``make("pismc_joint", kp=1.0)``), the drive's
(:class:`~pam_gym.controllers.joint_drive.DriveGains`: ``sum_setpoint_pa``,
``sum_kp_v_per_pa``, ``sum_ki_v_per_pa_s``) and ``pulley_radius_m`` (r of the carry, m;
the default joint's 20 mm). The names do not overlap; an unknown name is a
``ValueError`` listing all of them.

Both protocols of :mod:`pam_gym.controllers.base` on the joint's shapes: ``reset`` /
``act(obs (11,)) -> (2,)`` and ``reset_batch(n, ...)`` / ``act_batch(obs (n, 11)) ->
(n, 2)``; ``act`` is ``act_batch(obs[None])[0]``, the same compiled code.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
from numba import njit
from numpy.typing import NDArray

from pam_gym.controllers.base import (
    BaseBatchController,
    NonFiniteCommandError,
    build_gains,
    gain,
)
from pam_gym.controllers.filters import check_batch_size, check_sample_time
from pam_gym.controllers.joint_drive import (
    DRIVE_COLUMNS,
    DRIVE_LAST,
    DriveGains,
    drive_constants,
    drive_step,
)
from pam_gym.controllers.pid import PID, _pid_step
from pam_gym.controllers.pismc import PISMC, _pismc_step
from pam_gym.joint_observation import (
    JOINT_OBS_INDEX,
    JOINT_OBS_SCALES,
    JOINT_OBS_SIZE,
    SCALE_PULLEY_M,
)
from pam_gym.observation import OBS_BOUNDS, OBS_INDEX, OBS_SCALES, OBS_SIZE

__all__ = ["JOINT_LAWS", "JointPositionController", "JointCarryGains", "pid_joint",
           "pismc_joint"]

#: The position laws the joint accepts: name -> class. Each reads only the position
#: fields of the rig's observation (x_meas and the reference), which the carry fills.
JOINT_LAWS: dict[str, type[BaseBatchController]] = {"pismc": PISMC, "pid": PID}

#: (rig field, joint field) pairs carried through r: lengths from angles.
_CARRIED = (("x_meas", "theta_meas"), ("x_ref", "theta_ref"), ("v_ref", "omega_ref"),
            ("a_ref", "alpha_ref"), ("j_ref", "jerk_ref"), ("error_meas", "error_meas"),
            ("v_meas", "omega_meas"))
_TRACK_COLS = np.array([OBS_INDEX[t] for t, _ in _CARRIED], np.int64)
_JOINT_COLS = np.array([JOINT_OBS_INDEX[j] for _, j in _CARRIED], np.int64)


@njit(cache=True)
def _carry(obs: np.ndarray, track_cols: np.ndarray, joint_cols: np.ndarray,
           factors: np.ndarray, track: np.ndarray) -> None:
    """Fill ``track`` (n, 9) float64 with the rig observation of the joint's ``obs``
    (n, 11): column ``track_cols[j]`` = ``obs[:, joint_cols[j]] * factors[j]``."""
    for i in range(obs.shape[0]):
        for j in range(track_cols.shape[0]):
            track[i, track_cols[j]] = np.float64(obs[i, joint_cols[j]]) * factors[j]


@njit(cache=True)
def _pismc_joint_step(obs: np.ndarray, track_cols: np.ndarray, joint_cols: np.ndarray,
                      factors: np.ndarray, track: np.ndarray, law_st: np.ndarray,
                      law_k: np.ndarray, law_out: np.ndarray, u_col: int,
                      drive_st: np.ndarray, drive_k: np.ndarray, out: np.ndarray) -> int:
    """One sample of ``pismc_joint`` for every joint: the carry, PISMC's own kernel, the
    drive (one compiled call); returns the number of joints with a non-finite command."""
    _carry(obs, track_cols, joint_cols, factors, track)
    _pismc_step(track, law_st, law_k, law_out)
    return drive_step(obs, law_st[:, u_col], drive_st, drive_k, out)


@njit(cache=True)
def _pid_joint_step(obs: np.ndarray, track_cols: np.ndarray, joint_cols: np.ndarray,
                    factors: np.ndarray, track: np.ndarray, law_st: np.ndarray,
                    law_k: np.ndarray, law_out: np.ndarray, u_col: int,
                    drive_st: np.ndarray, drive_k: np.ndarray, out: np.ndarray) -> int:
    """One sample of ``pid_joint`` (as :func:`_pismc_joint_step`, with PID's kernel)."""
    _carry(obs, track_cols, joint_cols, factors, track)
    _pid_step(track, law_st, law_k, law_out)
    return drive_step(obs, law_st[:, u_col], drive_st, drive_k, out)


#: law name -> the compiled sample of the law on the joint
_JOINT_KERNELS = {"pismc": _pismc_joint_step, "pid": _pid_joint_step}


@dataclass(frozen=True)
class JointCarryGains:
    """How the angle is carried to a length for the law."""

    pulley_radius_m: float = gain(
        SCALE_PULLEY_M, "m",
        doc="r of x = r theta: the pulley radius the law's lengths are taken at (the "
            "default joint's 20 mm)")


def _rig_spaces() -> tuple[gym.spaces.Box, gym.spaces.Box]:
    return (gym.spaces.Box(-OBS_BOUNDS, OBS_BOUNDS, dtype=np.float32),
            gym.spaces.Box(-1.0, 1.0, (1,), dtype=np.float32))


def _check_joint_spaces(owner: str, observation_space: Any,
                        action_space: Any) -> None:
    if not isinstance(action_space, gym.spaces.Box) or action_space.shape != (2,):
        raise ValueError(f"{owner} needs PAM-Joint-v0's action space, a Box of shape (2,) "
                         f"(the two valves), got {action_space!r}; pass one joint's space "
                         "(a vector env's single_action_space); on PAM-Track-v0 use the "
                         "rig's controller (e.g. 'pismc', 'pid')")
    if not (np.all(action_space.low == -1.0) and np.all(action_space.high == 1.0)):
        raise ValueError(f"{owner} needs the action bounds [-1, 1] of PAM-Joint-v0, got "
                         f"[{action_space.low}, {action_space.high}]")
    if (not isinstance(observation_space, gym.spaces.Box)
            or observation_space.shape != (JOINT_OBS_SIZE,)):
        raise ValueError(f"{owner} needs the PAM-Joint-v0 observation, a Box of shape "
                         f"({JOINT_OBS_SIZE},) (pam_gym.joint_observation), got "
                         f"{observation_space!r}; for PAM-Track-v0 use the rig's "
                         "controller (e.g. 'pismc', 'pid')")


def _float_obs(obs: Any, owner: str) -> np.ndarray:
    arr = obs if isinstance(obs, np.ndarray) else np.asarray(obs)
    if arr.dtype != np.float32 and arr.dtype != np.float64:
        raise TypeError(f"{owner}: observations must be float32 (the env's dtype) or "
                        f"float64, got dtype {arr.dtype}; pass the env's observation "
                        "unchanged")
    return arr


class JointActs:
    """The entry points every joint controller shares, around the batch step a subclass
    provides: ``_act`` ((n, 11) float observations -> (n, 2) float32 actions) after its
    ``reset_batch(n, dt_s=..., observation_space=..., action_space=..., u_max_v=...)``,
    which sets ``n`` and ``dt_s``. :meth:`reset` is ``reset_batch(1, ...)``, :meth:`act`
    is ``act_batch(obs[None])[0]``; both check the observations' dtype and shape.
    """

    name: str
    n: int
    dt_s: float | None

    def reset(self, *, dt_s: float, observation_space: gym.spaces.Box,
              action_space: gym.spaces.Box, u_max_v: float = 2.5) -> None:
        """Clear all state for one joint: ``reset_batch(1, ...)``."""
        self.reset_batch(1, dt_s=dt_s, observation_space=observation_space,
                         action_space=action_space, u_max_v=u_max_v)

    def act_batch(self, obs: np.ndarray) -> NDArray[np.float32]:
        """The actions of all ``n`` joints: (n, 11) observations in, (n, 2) float32 out.

        :raises RuntimeError: before :meth:`reset_batch`. :raises TypeError: a non-float
            batch. :raises ValueError: another shape or row count.
        :raises NonFiniteCommandError: a joint's command is not finite (``actions``
            (n, 2), NaN at the failing joints).
        """
        if self.dt_s is None:
            raise RuntimeError(f"{self.name}: call reset_batch(n, dt_s=..., ...) before "
                               "act_batch()")
        arr = _float_obs(obs, self.name)
        if arr.ndim != 2 or arr.shape[1] != JOINT_OBS_SIZE or arr.shape[0] != self.n:
            raise ValueError(f"{self.name}: act_batch takes a batch of shape ({self.n}, "
                             f"{JOINT_OBS_SIZE}) (n = {self.n} from reset_batch), got "
                             f"shape {arr.shape}")
        return self._act(arr)

    def act(self, obs: np.ndarray) -> NDArray[np.float32]:
        """The action for one observation (float32, shape (2,)): ``act_batch(obs[None])[0]``.

        :raises RuntimeError: before :meth:`reset`, or after a ``reset_batch`` of n > 1.
        """
        if self.dt_s is None:
            raise RuntimeError(f"{self.name}: call reset(dt_s=..., ...) before act()")
        if self.n != 1:
            raise RuntimeError(f"{self.name} was reset for n = {self.n} joints: use "
                               "act_batch(obs) with one row per joint, or reset(...) for one")
        arr = _float_obs(obs, self.name)
        if arr.shape != (JOINT_OBS_SIZE,):
            raise ValueError(f"{self.name}: one observation of shape ({JOINT_OBS_SIZE},) "
                             f"expected, got {arr.shape}; for a batch use reset_batch(n, "
                             "...) and act_batch(obs)")
        return self._act(arr[None])[0]

    def _act(self, obs: np.ndarray) -> NDArray[np.float32]:
        raise NotImplementedError  # the subclass's batch step


class JointPositionController(JointActs):
    """A position law of the linear rig on the joint through the differential drive
    (module docstring).

    :param law: ``"pismc"`` or ``"pid"`` (:data:`JOINT_LAWS`).
    :param name: the registry name (``pismc_joint``, ``pid_joint``).
    :param overrides: gains of the law, of the drive
        (:class:`~pam_gym.controllers.joint_drive.DriveGains`) and ``pulley_radius_m``.
    :raises ValueError: an unknown law or gain (listing the valid ones), or a bad value.
    """

    #: the drive's and the carry's gains; the law's are ``self.law.gains``
    DRIVE_FIELDS: ClassVar[tuple[str, ...]] = tuple(
        f.name for f in dataclasses.fields(DriveGains))
    CARRY_FIELDS: ClassVar[tuple[str, ...]] = tuple(
        f.name for f in dataclasses.fields(JointCarryGains))

    def __init__(self, law: str, name: str, **overrides: Any) -> None:
        if law not in JOINT_LAWS:
            raise ValueError(f"law {law!r} cannot drive the joint; valid laws: "
                             + ", ".join(JOINT_LAWS))
        law_cls = JOINT_LAWS[law]
        law_fields = {f.name for f in dataclasses.fields(law_cls.Gains)}
        mine = set(self.DRIVE_FIELDS) | set(self.CARRY_FIELDS)
        unknown = sorted(set(overrides) - law_fields - mine)
        if unknown:
            raise ValueError(
                f"unknown gain(s) {', '.join(unknown)} for {name}; valid gains: the law's "
                f"{', '.join(sorted(law_fields))}; the drive's {', '.join(self.DRIVE_FIELDS)}; "
                f"and {', '.join(self.CARRY_FIELDS)}")
        self.name = name
        #: the position law (its gains: ``self.law.gains``)
        self.law = law_cls(**{k: v for k, v in overrides.items() if k in law_fields})
        #: the pressure-sum loop's gains
        self.drive_gains: DriveGains = build_gains(
            DriveGains, {k: v for k, v in overrides.items() if k in self.DRIVE_FIELDS})
        #: the carry's pulley radius
        self.carry_gains: JointCarryGains = build_gains(
            JointCarryGains, {k: v for k, v in overrides.items() if k in self.CARRY_FIELDS})
        r = self.carry_gains.pulley_radius_m
        self._factors = np.array([JOINT_OBS_SCALES[j] * r / OBS_SCALES[t]
                                  for t, j in zip(_TRACK_COLS, _JOINT_COLS, strict=True)])
        self.dt_s: float | None = None
        self.u_max_v = 2.5
        self.n = 0
        self._st = np.zeros((0, DRIVE_COLUMNS + len(DRIVE_LAST)))
        self._k = np.zeros(5)
        self._track = np.zeros((0, OBS_SIZE))
        self._u_col = law_cls.COLUMNS + law_cls.LAST.index("u")
        self._kernel = _JOINT_KERNELS[law]
        self._law_out = np.zeros((0, 1), np.float32)
        self._stepped = False

    @property
    def gains(self) -> dict[str, Any]:
        """Every gain by name: the law's, the drive's and the carry's."""
        out = dataclasses.asdict(self.law.gains)
        out.update(dataclasses.asdict(self.drive_gains))
        out.update(dataclasses.asdict(self.carry_gains))
        return out

    def reset_batch(self, n: int, *, dt_s: float, observation_space: gym.spaces.Box,
                    action_space: gym.spaces.Box, u_max_v: float = 2.5) -> None:
        """Clear the state of ``n`` joints before their episodes.

        :param n: number of joints (rows of every later batch), >= 1.
        :param dt_s: control period, s. :param u_max_v: the valve voltage of action 1, V.
        :param observation_space: ONE joint's, Box (11,).
        :param action_space: ONE joint's, Box(-1, 1, (2,)).
        :raises ValueError: a bad count, period, voltage or space.
        """
        n = check_batch_size(n)
        dt_s = check_sample_time(dt_s)
        _check_joint_spaces(self.name, observation_space, action_space)
        obs_space, act_space = _rig_spaces()
        self.law.reset_batch(n, dt_s=dt_s, observation_space=obs_space,
                             action_space=act_space, u_max_v=u_max_v)
        self.dt_s = dt_s
        self.u_max_v = float(u_max_v)
        self.n = n
        self._st = np.zeros((n, DRIVE_COLUMNS + len(DRIVE_LAST)))
        self._k = drive_constants(self.drive_gains, dt_s, self.u_max_v)
        self._track = np.zeros((n, OBS_SIZE))
        self._law_out = np.zeros((n, 1), np.float32)
        self._stepped = False

    def _act(self, obs: np.ndarray) -> NDArray[np.float32]:
        out = np.empty((obs.shape[0], 2), np.float32)
        self._stepped = True
        self.law._stepped = True  # its LAST columns hold this sample's internals
        # a non-finite law command passes the law's clip and is caught by the drive
        if self._kernel(obs, _TRACK_COLS, _JOINT_COLS, self._factors, self._track,
                        self.law._st, self.law._k, self._law_out, self._u_col, self._st,
                        self._k, out):
            rigs = np.flatnonzero(np.isnan(out[:, 0]))
            i = int(rigs[0])
            raise NonFiniteCommandError(
                f"{self.name} computed a non-finite command (u = "
                f"{self.law._st[i, self._u_col]} V, u_c = "
                f"{self._st[i, DRIVE_COLUMNS + DRIVE_LAST.index('u_c')]} V) from "
                f"observation {obs[i]} (joint {i}; {rigs.size} of {out.shape[0]} failed)",
                rigs, out)
        return out

    @property
    def last(self) -> dict[str, NDArray[np.float64]]:
        """The latest internals of every joint: the law's (``e``, ``u`` ... in the carried
        lengths, m, and V) and the drive's (``p_sum``, ``p_sum_error`` Pa, ``u_c``, ``u1``,
        ``u2`` V), name -> array (n,); empty before the first sample after a reset."""
        if not self._stepped:
            return {}
        out = self.law.last
        out.update({k: self._st[:, DRIVE_COLUMNS + j].copy()
                    for j, k in enumerate(DRIVE_LAST)})
        return out

    def __repr__(self) -> str:
        return (f"JointPositionController(name={self.name!r}, law={self.law!r}, "
                f"drive={self.drive_gains}, carry={self.carry_gains})")


def pismc_joint(**overrides: Any) -> JointPositionController:
    """The paper's PISMC (eqs 18, 24, 25) on the joint's angle carried through r, through
    the differential drive: ``controllers.make("pismc_joint")``."""
    return JointPositionController("pismc", "pismc_joint", **overrides)


def pid_joint(**overrides: Any) -> JointPositionController:
    """The rig's PID on the joint's angle carried through r, through the differential
    drive: ``controllers.make("pid_joint")``."""
    return JointPositionController("pid", "pid_joint", **overrides)

