"""The evaluation loop: any controller, any experiment, one code path.

:func:`run_episode` builds ``PAM-Track-v0`` for the experiment's reference, resets it
with the seed, resets the controller with the control period and loops ``act(obs)`` ->
``env.step`` until the episode is truncated, recording the TRUE state from ``info``
(controllers see only the observation) into preallocated arrays: a :class:`Trace`.
:mod:`pam_gym.eval.suite` runs it for every controller x experiment x seed and scores it.

Seed ``s`` means ``env.reset(seed=s)`` and a freshly reset controller, so the same seed
reproduces a trace bit for bit.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import pandas as pd
from numpy.typing import NDArray

from pam_gym.eval.experiments import Experiment, get_experiment
from pam_gym.lab import LabConfig
from pam_gym.observation import OBS_SCALES, OBS_X_MEAS
from pam_gym.params import PAMParams
from pam_gym.references import make_reference
from pam_gym.registration import ENV_ID

__all__ = ["ENV_ID", "EpisodeTerminatedError", "Trace", "make_env", "run_episode"]


class EpisodeTerminatedError(RuntimeError):
    """The env terminated the episode early: the plant left its physical range."""


# --- one episode ----------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Trace:
    """The record of one episode: samples k = 0..n at t_k = k / control_hz.

    Sample 0 is the state after ``reset``; sample k >= 1 the state after step k.
    ``voltage[k]`` is the command held over (t_{k-1}, t_k] (``voltage[0]`` is the
    env's value after reset, 0 V).

    :param controller: controller label
    :param experiment: experiment id
    :param seed: the seed passed to ``env.reset``
    :param dt_s: control period, s
    :param t: time, s
    :param x: TRUE contraction, m (``info["x"]``)
    :param x_ref: reference x_D, m
    :param x_meas: contraction the controller saw, m (observation field ``x_meas``)
    :param voltage: applied valve command, V
    :param pressure: TRUE absolute chamber pressure, Pa
    :param x_dot: TRUE contraction rate, m/s
    """

    controller: str
    experiment: str
    seed: int
    dt_s: float
    t: NDArray[np.float64]
    x: NDArray[np.float64]
    x_ref: NDArray[np.float64]
    x_meas: NDArray[np.float64]
    voltage: NDArray[np.float64]
    pressure: NDArray[np.float64]
    x_dot: NDArray[np.float64]

    @property
    def error(self) -> NDArray[np.float64]:
        """Tracking error x - x_D (true contraction minus reference), m."""
        return self.x - self.x_ref

    @property
    def duration_s(self) -> float:
        """Simulated time, s."""
        return float(self.t[-1] - self.t[0])

    def to_frame(self) -> pd.DataFrame:
        """The trace as a DataFrame in the units of the fields (s, m, V, Pa, m/s)."""
        return pd.DataFrame(
            {k: getattr(self, k) for k in ("t", "x", "x_ref", "x_meas", "voltage",
                                           "pressure", "x_dot")}
        )


def make_env(
    experiment: str | Experiment,
    fidelity: str | LabConfig = "lab",
    params: str | Mapping[str, float] | PAMParams | None = None,
    control_hz: float = 1000.0,
) -> gym.Env:
    """``gym.make("PAM-Track-v0")`` for an experiment's reference (env checker off).

    :param experiment: experiment id or :class:`~pam_gym.eval.experiments.Experiment`
    :param fidelity: ``"lab"``, ``"ideal"`` or a :class:`pam_gym.lab.LabConfig`
    :param params: plant parameters: preset name, overrides dict or PAMParams (None:
        ``reconstructed``)
    :param control_hz: control rate, Hz
    """
    from pam_gym.registration import register_envs

    register_envs()  # idempotent; ``import pam_gym`` does it too
    exp = get_experiment(experiment)
    kwargs: dict[str, Any] = {"reference": exp.reference_id, "fidelity": fidelity,
                              "control_hz": control_hz}
    if params is not None:
        kwargs["params"] = params
    return gym.make(ENV_ID, disable_env_checker=True, **kwargs)


def make_controller(spec: Any, overrides: Mapping[str, Any] | None = None) -> Any:
    """A fresh controller from a registered name (``controllers.make(name,
    **overrides)``) or a ``(label, factory)`` pair; an instance is returned as is."""
    if isinstance(spec, str):
        from pam_gym import controllers

        return controllers.make(spec, **dict(overrides or {}))
    if isinstance(spec, tuple):
        return spec[1]()
    return spec


def controller_label(spec: Any) -> str:
    """The label of a controller spec in tables: its name, the pair's label, or the
    instance's ``name`` attribute (else its class name)."""
    if isinstance(spec, str):
        return spec
    if isinstance(spec, tuple):
        return str(spec[0])
    return str(getattr(spec, "name", type(spec).__name__))


def run_episode(
    controller: Any,
    experiment: str | Experiment,
    seed: int = 0,
    *,
    fidelity: str | LabConfig = "lab",
    params: str | Mapping[str, float] | PAMParams | None = None,
    control_hz: float = 1000.0,
    controller_overrides: Mapping[str, Any] | None = None,
    env: gym.Env | None = None,
) -> Trace:
    """Run one controller through one experiment and return its :class:`Trace`.

    :param controller: a registered name (made with ``controllers.make(name,
        **controller_overrides)``), a ``(label, factory)`` pair, or a controller
        instance following :class:`pam_gym.controllers.base.Controller` (reset before use)
    :param experiment: experiment id (:data:`~pam_gym.eval.experiments.EXPERIMENT_IDS`)
    :param seed: seed for ``env.reset(seed=seed)``
    :param fidelity: ``"lab"`` (default), ``"ideal"`` or a LabConfig
    :param params: plant parameters (None: ``reconstructed``)
    :param control_hz: control rate, Hz
    :param controller_overrides: keyword overrides for ``controllers.make``
    :param env: an env from :func:`make_env` for this experiment to reuse (not closed);
        by default one is built and closed
    :raises Exception: whatever the controller or the env raises, and
        :class:`EpisodeTerminatedError` if the env terminates the episode early (the plant
        left its physical range)
    """
    exp = get_experiment(experiment)
    own_env = env is None
    if own_env:
        env = make_env(exp, fidelity, params, control_hz)
    try:
        ctrl = make_controller(controller, controller_overrides)
        return run_loop(env, ctrl, controller_label(controller), exp, int(seed))
    finally:
        if own_env:
            env.close()


def run_loop(env: gym.Env, ctrl: Any, label: str, experiment: str | Experiment,
             seed: int) -> Trace:
    """The loop itself: ``env.reset(seed)``, ``ctrl.reset(...)``, then ``act`` -> ``step``
    until truncation, recording ``info`` into preallocated arrays.

    :param env: a ``PAM-Track-v0`` env built for the experiment's reference
    :param ctrl: a controller following :class:`pam_gym.controllers.base.Controller`
    :param label: the controller's label in the trace
    :raises EpisodeTerminatedError: the env terminated early.
    :raises RuntimeError: the env ran past the reference's length
    """
    exp = get_experiment(experiment)
    base = env.unwrapped
    control_hz = float(base.control_hz)
    dt_s = 1.0 / control_hz
    n = round(make_reference(exp.reference_id).duration_s * control_hz)  # steps
    buf = np.empty((7, n + 1))  # rows: t, x, x_ref, voltage, pressure, x_dot, x_meas
    obs, info = env.reset(seed=seed)
    ctrl.reset(dt_s=dt_s, observation_space=env.observation_space,
               action_space=env.action_space, u_max_v=float(base.params.u_max))
    act, step = ctrl.act, env.step
    k, truncated = 0, False
    while True:
        if k > n:
            raise RuntimeError(
                f"{exp.id}: the env ran past {n} steps ({exp.duration_s} s at "
                f"{control_hz:g} Hz) without truncating"
            )
        buf[0, k] = info["t"]
        buf[1, k] = info["x"]
        buf[2, k] = info["x_ref"]
        buf[3, k] = info["voltage"]
        buf[4, k] = info["pressure"]
        buf[5, k] = info["x_dot"]
        buf[6, k] = obs[OBS_X_MEAS]
        k += 1
        if truncated:
            break
        obs, _, terminated, truncated, info = step(act(obs))
        if terminated:
            raise EpisodeTerminatedError(
                f"the env terminated the episode at t = {info['t']:.3f} s "
                "(the plant left its physical range)"
            )
    b = buf[:, :k].copy()
    return Trace(label, exp.id, seed, dt_s, b[0], b[1], b[2], b[6] * OBS_SCALES[OBS_X_MEAS],
                 b[3], b[4], b[5])
