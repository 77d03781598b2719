"""The evaluation loop on ``PAM-Joint-v0``: the paper's five experiments on the joint.

The joint's side of :mod:`pam_gym.eval.runner`: a :class:`JointPlant` (the joint, the
co-contraction it starts at, and the joint its references are mapped with), a
:class:`JointTrace` (what one episode recorded from ``info``), and
:func:`run_joint_episode`, which builds ``gym.make("PAM-Joint-v0")`` for the experiment's
reference mapped onto the angle (theta_D = (x_D - x0) / r, docs/joint.md "References"),
resets it with the seed and a freshly reset controller and loops ``act(obs)`` ->
``env.step`` until the episode is truncated, through the loop the linear rig's runs use
(:func:`pam_gym.eval.runner.record_episode`). Controllers see only the observation.

Millimetres at the pulley. A trace's error in m is the cable at the pulley,
``r (theta - theta_D)``, with ``r`` the pulley of the joint the references are mapped
with (the plant's own, except in a study, where it is the study's nominal joint: a
drawn or swept pulley changes the plant, not the task). Its ``x = x0 + r theta`` is
muscle 1's contraction on that joint, so ``x_ref`` is the paper's x_D and Table 4's mm
compare directly; :func:`pam_gym.eval.suite.score` scores it with the rig's metrics
and adds the angle in degrees.

The co-contraction. :attr:`JointPlant.co_contraction_pa` is the sum of both gauge
pressures the env starts at rest with (its ``co_contraction_pa``) and, for a controller
built by name whose gains include the differential drive's set point
``sum_setpoint_pa`` (:mod:`pam_gym.controllers.joint_drive`), the set point it holds,
unless the run overrides that gain itself (:func:`joint_overrides`): the level the
pair is held at, as a sweep of ``co_contraction_pa`` varies it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd
from numpy.typing import NDArray

from pam_gym.eval.experiments import Experiment, get_experiment
from pam_gym.joint import CO_CONTRACTION_PA, JointParams, resolve_joint_params
from pam_gym.joint_lab import JointLabConfig, resolve_joint_fidelity
from pam_gym.joint_observation import JOINT_OBS_INDEX, JOINT_OBS_SCALES
from pam_gym.params import PAMParams
from pam_gym.registration import JOINT_ENV_ID

__all__ = ["JOINT_RECORD_KEYS", "JOINT_TRACE_FIELDS", "SET_POINT_GAIN", "JointPlant",
           "JointTrace", "joint_overrides", "make_joint_env", "resolve_joint_plant",
           "run_joint_episode", "run_joint_loop"]

#: What the joint's loop records per sample (``info`` keys; None: the measured angle of
#: the observation), in the row order of :func:`pam_gym.eval.runner.record_episode`.
JOINT_RECORD_KEYS: tuple[str | None, ...] = (
    "t", "theta", "theta_ref", "theta_dot", "voltage1", "voltage2", "pressure1",
    "pressure2", "spool_voltage1", "spool_voltage2", None)

#: The sampled arrays of a :class:`JointTrace`, in its field order.
JOINT_TRACE_FIELDS: tuple[str, ...] = (
    "t", "theta", "theta_ref", "theta_meas", "theta_dot", "voltage1", "voltage2",
    "pressure1", "pressure2", "spool_voltage1", "spool_voltage2")

#: The drive's gain that :attr:`JointPlant.co_contraction_pa` sets (module docs).
SET_POINT_GAIN = "sum_setpoint_pa"

_THETA_MEAS = JOINT_OBS_INDEX["theta_meas"]


@dataclass(frozen=True)
class JointPlant:
    """One joint to evaluate on: the plant, its co-contraction and the task's joint.

    :param joint: the plant (:class:`pam_gym.joint.JointParams`)
    :param co_contraction_pa: the sum of both gauge pressures, Pa: the env's start at
        rest and the drive's set point (module docs); default 200 kPa
    :param task: the joint the references are mapped with and the mm are taken at (its
        ``r`` and ``x0``); None: ``joint`` itself
    :raises ValueError: a joint or task that is not a JointParams, or a co-contraction
        that cannot hold the joint at rest over +-theta_max (the env's own check)
    """

    joint: JointParams = field(default_factory=JointParams)
    co_contraction_pa: float = CO_CONTRACTION_PA
    task: JointParams | None = None

    def __post_init__(self) -> None:
        for name in ("joint", "task"):
            value = getattr(self, name)
            if not (isinstance(value, JointParams) or (name == "task" and value is None)):
                raise ValueError(f"JointPlant {name} = {value!r} must be a "
                                 "pam_gym.joint.JointParams")
        from pam_gym.joint_observation import DEFAULT_REWARD_WEIGHTS
        from pam_gym.joint_settings import resolve_joint_settings
        from pam_gym.references import DEFAULT_MAX_REST_S

        resolve_joint_settings("lab", self.joint, 1000.0, False, DEFAULT_REWARD_WEIGHTS,
                               10.0, DEFAULT_MAX_REST_S, self.co_contraction_pa)
        object.__setattr__(self, "co_contraction_pa", float(self.co_contraction_pa))

    @property
    def reference_joint(self) -> JointParams:
        """The joint the references are mapped with: ``task``, or ``joint``."""
        return self.joint if self.task is None else self.task

    @property
    def muscle(self) -> PAMParams:
        """Both muscles' parameters (valve, supply: the air used)."""
        return self.joint.muscle

    def replace(self, **changes: Any) -> JointPlant:
        """A copy with some fields changed (validated)."""
        return dataclasses.replace(self, **changes)


def resolve_joint_plant(params: Any = None) -> JointPlant:
    """What a user passed as the joint's plant -> a :class:`JointPlant`.

    :param params: None (the default joint), a JointPlant, a JointParams, a muscle
        preset name or PAMParams (the default joint on those muscles), or a dict of
        JointParams field overrides (SI units) that may hold ``co_contraction_pa``
    :raises ValueError: anything else, or an impossible joint (the message says why)
    """
    if params is None:
        return JointPlant()
    if isinstance(params, JointPlant):
        return params
    if isinstance(params, JointParams):
        return JointPlant(params)
    if isinstance(params, (str, PAMParams)):
        return JointPlant(JointParams(muscle=params))
    if isinstance(params, Mapping):
        extra = dict(params)
        co = extra.pop("co_contraction_pa", CO_CONTRACTION_PA)
        return JointPlant(resolve_joint_params(extra), co)
    raise ValueError(f"joint params = {params!r} must be None, a JointPlant, a JointParams, "
                     "a muscle preset name, a PAMParams or a dict of JointParams fields")


@dataclass(frozen=True, eq=False)
class JointTrace:
    """The record of one episode on the joint: samples k = 0..n at t_k = k / control_hz.

    Sample 0 is the state after ``reset``, sample k >= 1 the state after step k, as
    :class:`pam_gym.eval.runner.Trace`. Angles are TRUE (``info``) but ``theta_meas``.

    :param controller: controller label. :param experiment: experiment id.
    :param seed: the ``env.reset`` seed. :param dt_s: control period, s.
    :param r_m: pulley radius the mm are taken at (the task's joint), m
    :param x0_m: both muscles' contraction at theta = 0 of the task's joint, m
    :param t: time, s. :param theta: true angle, rad. :param theta_ref: reference, rad.
    :param theta_meas: the angle the controller saw, rad. :param theta_dot: true rate, rad/s.
    :param voltage1, voltage2: applied valve commands, V (0 at reset).
    :param pressure1, pressure2: true absolute chamber pressures, Pa.
    :param spool_voltage1, spool_voltage2: the lagged spool openings, V.
    """

    controller: str
    experiment: str
    seed: int
    dt_s: float
    r_m: float
    x0_m: float
    t: NDArray[np.float64]
    theta: NDArray[np.float64]
    theta_ref: NDArray[np.float64]
    theta_meas: NDArray[np.float64]
    theta_dot: NDArray[np.float64]
    voltage1: NDArray[np.float64]
    voltage2: NDArray[np.float64]
    pressure1: NDArray[np.float64]
    pressure2: NDArray[np.float64]
    spool_voltage1: NDArray[np.float64]
    spool_voltage2: NDArray[np.float64]

    @property
    def error_rad(self) -> NDArray[np.float64]:
        """Tracking error theta - theta_D, rad."""
        return self.theta - self.theta_ref

    @property
    def error(self) -> NDArray[np.float64]:
        """Tracking error as cable at the pulley, r (theta - theta_D), m."""
        return self.r_m * self.error_rad

    @property
    def x(self) -> NDArray[np.float64]:
        """Muscle 1's contraction on the task's joint, x0 + r theta, m."""
        return self.x0_m + self.r_m * self.theta

    @property
    def x_ref(self) -> NDArray[np.float64]:
        """The reference as muscle 1's contraction, x0 + r theta_D, m (the paper's x_D)."""
        return self.x0_m + self.r_m * self.theta_ref

    @property
    def x_dot(self) -> NDArray[np.float64]:
        """The cable's rate at the pulley, r theta', m/s."""
        return self.r_m * self.theta_dot

    @property
    def duration_s(self) -> float:
        """Simulated time, s."""
        return float(self.t[-1] - self.t[0])

    def to_frame(self) -> pd.DataFrame:
        """The trace as a DataFrame, one column per field of :data:`JOINT_TRACE_FIELDS`
        (s, rad, rad/s, V, Pa)."""
        return pd.DataFrame({k: getattr(self, k) for k in JOINT_TRACE_FIELDS})


def make_joint_env(experiment: str | Experiment, fidelity: str | JointLabConfig = "lab",
                   params: Any = None, control_hz: float = 1000.0) -> gym.Env:
    """``gym.make("PAM-Joint-v0")`` for an experiment mapped onto the joint (checker off).

    The reference is the experiment's mapped with the plant's :attr:`JointPlant.
    reference_joint` (for a plant without ``task``, exactly what ``reference=<id>``
    gives); the env's ``params`` is the plant's joint and its ``co_contraction_pa`` the
    plant's.

    :param fidelity: ``"lab"``, ``"ideal"`` or a JointLabConfig
    :param params: anything :func:`resolve_joint_plant` takes
    """
    from pam_gym.joint_references import paper_joint_reference
    from pam_gym.registration import register_envs

    register_envs()
    exp = get_experiment(experiment)
    plant = resolve_joint_plant(params)
    reference = paper_joint_reference(exp.reference_id, plant.reference_joint)
    return gym.make(JOINT_ENV_ID, disable_env_checker=True, reference=reference,
                    fidelity=resolve_joint_fidelity(fidelity), params=plant.joint,
                    control_hz=control_hz, co_contraction_pa=plant.co_contraction_pa)


def _set_point_taker(name: str) -> bool:
    """Whether the registered controller ``name`` has the drive's set point gain."""
    if name not in _TAKES_SET_POINT:
        from pam_gym import controllers

        gains = getattr(controllers.make(name), "gains", None)
        _TAKES_SET_POINT[name] = isinstance(gains, Mapping) and SET_POINT_GAIN in gains
    return _TAKES_SET_POINT[name]


_TAKES_SET_POINT: dict[str, bool] = {}


def joint_overrides(spec: Any, overrides: Mapping[str, Any] | None,
                         plant: JointPlant) -> dict[str, Any] | None:
    """The overrides a controller spec is made with on ``plant`` (module docs): a name
    whose controller has ``sum_setpoint_pa`` holds the plant's co-contraction, unless
    ``overrides`` sets it; anything else gets ``overrides`` unchanged."""
    out = dict(overrides or {})
    if isinstance(spec, str) and SET_POINT_GAIN not in out and _set_point_taker(spec):
        out[SET_POINT_GAIN] = plant.co_contraction_pa
    return out or None


def run_joint_loop(env: gym.Env, ctrl: Any, label: str, experiment: str | Experiment,
                   seed: int, plant: JointPlant) -> JointTrace:
    """The loop (:func:`pam_gym.eval.runner.record_episode`) on a joint env built by
    :func:`make_joint_env` for ``plant``: its :class:`JointTrace`.

    :raises EpisodeTerminatedError: the joint left its range. :raises RuntimeError: the
        env ran past the reference's length.
    """
    from pam_gym.eval.runner import record_episode

    exp = get_experiment(experiment)
    base = env.unwrapped
    b = record_episode(env, ctrl, exp, int(seed), JOINT_RECORD_KEYS, _THETA_MEAS,
                       float(base.joint.muscle.u_max))
    rows = dict(zip(JOINT_RECORD_KEYS, b, strict=True))
    task = plant.reference_joint
    return JointTrace(label, exp.id, int(seed), 1.0 / float(base.control_hz), float(task.r),
                      float(task.x0), rows["t"], rows["theta"], rows["theta_ref"],
                      rows[None] * JOINT_OBS_SCALES[_THETA_MEAS], rows["theta_dot"],
                      rows["voltage1"], rows["voltage2"], rows["pressure1"],
                      rows["pressure2"], rows["spool_voltage1"], rows["spool_voltage2"])


def run_joint_episode(controller: Any, experiment: str | Experiment, seed: int = 0, *,
                      fidelity: str | JointLabConfig = "lab", params: Any = None,
                      control_hz: float = 1000.0,
                      controller_overrides: Mapping[str, Any] | None = None) -> JointTrace:
    """Run one controller through one experiment on the joint; its :class:`JointTrace`.

    :param controller: a registered name of a joint controller (``pismc_joint``, ...),
        a ``(label, factory)`` pair or an instance (reset before use)
    :param experiment: experiment id. :param seed: ``env.reset(seed=seed)``.
    :param fidelity: ``"lab"``, ``"ideal"`` or a JointLabConfig
    :param params: the plant (anything :func:`resolve_joint_plant` takes)
    :param control_hz: control rate, Hz
    :param controller_overrides: keyword overrides for ``controllers.make``
    :raises Exception: whatever the controller or the env raises, and
        :class:`pam_gym.eval.runner.EpisodeTerminatedError` if the joint leaves its range
    """
    from pam_gym.eval.runner import controller_label, make_controller

    plant = resolve_joint_plant(params)
    env = make_joint_env(experiment, fidelity, plant, control_hz)
    try:
        ctrl = make_controller(controller, joint_overrides(controller, controller_overrides,
                                                           plant))
        return run_joint_loop(env, ctrl, controller_label(controller), experiment, seed,
                              plant)
    finally:
        env.close()


def pulley_mm_to_deg(value_mm: float, r_m: float) -> float:
    """An error of ``value_mm`` of cable at a pulley of radius ``r_m`` as an angle, deg."""
    return math.degrees(value_mm * 1e-3 / r_m)
