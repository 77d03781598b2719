"""The evaluation loop: any controller, any experiment, one code path.

:func:`run_episode` builds ``PAM-Track-v0`` for the experiment's reference, resets it
with the seed, resets the controller with the control period and loops ``act(obs)`` ->
``env.step`` until the episode is truncated, recording the TRUE state from ``info``
(controllers see only the observation) into preallocated arrays: a :class:`Trace`.

:func:`run_episodes` runs one controller on one experiment for many seeds and plants at
once: all rigs in one native vector env, stepped by one compiled loop for a controller
with a compiled step (the built-in classical ones) or with one ``act_batch`` per control
step (:mod:`pam_gym.eval.batched`), each rig's Trace bit for bit the one
:func:`run_episode` gives it. :mod:`pam_gym.eval.suite` and the robustness studies run
through that engine.

Seed ``s`` means ``env.reset(seed=s)`` and a freshly reset controller, so the same seed
reproduces a trace bit for bit.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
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

__all__ = ["ENV_ID", "TRACE_FIELDS", "EpisodeTerminatedError", "Trace", "make_env",
           "run_episode", "run_episodes"]


#: The sampled arrays of a :class:`Trace`, in its field order.
TRACE_FIELDS: tuple[str, ...] = ("t", "x", "x_ref", "x_meas", "voltage", "pressure", "x_dot",
                                 "spool_voltage")


class EpisodeTerminatedError(RuntimeError):
    """The env terminated the episode early: the plant left its physical range."""


# --- one episode ----------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Trace:
    """The record of one episode: samples k = 0..n at t_k = k / control_hz.

    Sample 0 is the state after ``reset``; sample k >= 1 the state after step k.
    ``voltage[k]`` is the command held over (t_{k-1}, t_k] (``voltage[0]`` is the
    env's value after reset, 0 V); ``spool_voltage[k]`` is where the valve's spool has
    got to at t_k, following the commands with the valve's first-order lag (equal to
    ``voltage[k]`` for a valve without lag).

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
    :param spool_voltage: TRUE spool opening, as the command that would hold it, V
        (``info["spool_voltage"]``)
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
    spool_voltage: NDArray[np.float64]

    @property
    def error(self) -> NDArray[np.float64]:
        """Tracking error x - x_D (true contraction minus reference), m."""
        return self.x - self.x_ref

    @property
    def duration_s(self) -> float:
        """Simulated time, s."""
        return float(self.t[-1] - self.t[0])

    def to_frame(self) -> pd.DataFrame:
        """The trace as a DataFrame, one column per field of :data:`TRACE_FIELDS`, in
        the units of the fields (s, m, V, Pa, m/s)."""
        return pd.DataFrame(
            {k: getattr(self, k) for k in TRACE_FIELDS}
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
    :param params: plant parameters (None: ``reconstructed``), or a
        :class:`pam_gym.eval.joint_runner.JointPlant`: the episode runs on PAM-Joint-v0
        (:func:`pam_gym.eval.joint_runner.run_joint_episode`, ``fidelity`` a joint's)
        and returns a :class:`~pam_gym.eval.joint_runner.JointTrace`
    :param control_hz: control rate, Hz
    :param controller_overrides: keyword overrides for ``controllers.make``
    :param env: an env from :func:`make_env` for this experiment to reuse (not closed);
        by default one is built and closed
    :raises Exception: whatever the controller or the env raises, and
        :class:`EpisodeTerminatedError` if the env terminates the episode early (the plant
        left its physical range)
    """
    from pam_gym.eval.joint_runner import JointPlant, run_joint_episode

    if isinstance(params, JointPlant):
        if env is not None:
            raise ValueError("run_episode(env=...) reuses a PAM-Track-v0 env; a JointPlant "
                             "runs in an env of its own (pass env=None)")
        return run_joint_episode(controller, experiment, seed, fidelity=fidelity,
                                 params=params, control_hz=control_hz,
                                 controller_overrides=controller_overrides)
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


def terminated_message(t_s: float) -> str:
    """What :class:`EpisodeTerminatedError` says for an episode terminated at ``t_s`` s."""
    return (f"the env terminated the episode at t = {t_s:.3f} s (the plant left its "
            "physical range)")


def overrun_message(experiment: Experiment, n_steps: int, control_hz: float) -> str:
    """What the ``RuntimeError`` says when the env did not truncate after ``n_steps``."""
    return (f"{experiment.id}: the env ran past {n_steps} steps ({experiment.duration_s} s "
            f"at {control_hz:g} Hz) without truncating")


def record_episode(env: gym.Env, ctrl: Any, experiment: str | Experiment, seed: int,
                   keys: Sequence[str | None], obs_column: int, u_max_v: float
                   ) -> NDArray[np.float64]:
    """The loop of every env: ``env.reset(seed)``, ``ctrl.reset(...)``, then ``act`` ->
    ``step`` until truncation, recording ``info`` into preallocated arrays.

    :param env: an env built for the experiment's reference (PAM-Track-v0 or
        PAM-Joint-v0)
    :param ctrl: a controller following :class:`pam_gym.controllers.base.Controller`
    :param keys: what each row records per sample: an ``info`` key, or None for the
        observation's column ``obs_column`` (as the controller saw it, scaled)
    :param u_max_v: the valve voltage of action 1, V (for ``ctrl.reset``)
    :return: the samples, (len(keys), n + 1) for n steps
    :raises EpisodeTerminatedError: the env terminated early.
    :raises RuntimeError: the env ran past the reference's length
    """
    exp = get_experiment(experiment)
    base = env.unwrapped
    control_hz = float(base.control_hz)
    dt_s = 1.0 / control_hz
    n = round(make_reference(exp.reference_id).duration_s * control_hz)  # steps
    buf = np.empty((len(keys), n + 1))
    info_rows = [(r, key) for r, key in enumerate(keys) if key is not None]
    obs_rows = [r for r, key in enumerate(keys) if key is None]
    obs, info = env.reset(seed=seed)
    ctrl.reset(dt_s=dt_s, observation_space=env.observation_space,
               action_space=env.action_space, u_max_v=u_max_v)
    act, step = ctrl.act, env.step
    k, truncated = 0, False
    while True:
        if k > n:
            raise RuntimeError(overrun_message(exp, n, control_hz))
        for r, key in info_rows:
            buf[r, k] = info[key]
        for r in obs_rows:
            buf[r, k] = obs[obs_column]
        k += 1
        if truncated:
            break
        obs, _, terminated, truncated, info = step(act(obs))
        if terminated:
            raise EpisodeTerminatedError(terminated_message(info["t"]))
    return buf[:, :k].copy()


def run_loop(env: gym.Env, ctrl: Any, label: str, experiment: str | Experiment,
             seed: int) -> Trace:
    """:func:`record_episode` on a ``PAM-Track-v0`` env built for the experiment's
    reference: its :class:`Trace`.

    :param ctrl: a controller following :class:`pam_gym.controllers.base.Controller`
    :param label: the controller's label in the trace
    :raises EpisodeTerminatedError: the env terminated early.
    :raises RuntimeError: the env ran past the reference's length
    """
    from pam_gym.eval.rollout import RECORD_KEYS

    exp = get_experiment(experiment)
    base = env.unwrapped
    b = dict(zip(RECORD_KEYS, record_episode(env, ctrl, exp, seed, RECORD_KEYS, OBS_X_MEAS,
                                             float(base.params.u_max)), strict=True))
    return Trace(label, exp.id, seed, 1.0 / float(base.control_hz), b["t"], b["x"],
                 b["x_ref"], b[None] * OBS_SCALES[OBS_X_MEAS], b["voltage"], b["pressure"],
                 b["x_dot"], b["spool_voltage"])


def _per_rig(name: str, value: Any, one: Any) -> list[Any] | None:
    """``value`` as a list (one entry per rig) when it is a sequence, else None."""
    if isinstance(value, (list, tuple)) or (name == "seeds" and isinstance(value, np.ndarray)):
        if isinstance(value, np.ndarray) and value.ndim != 1:
            raise ValueError(f"{name} has shape {value.shape}; pass one value or a 1-D "
                             "sequence with one per rig")
        values = list(value)
        if not values:
            raise ValueError(f"{name} is empty; pass at least one {one}")
        return values
    return None


def run_episodes(
    controller: Any,
    experiment: str | Experiment,
    seeds: int | Sequence[int] = 0,
    *,
    plants: str | Mapping[str, float] | PAMParams | Sequence[Any] | None = None,
    fidelity: str | LabConfig | Sequence[str | LabConfig] = "lab",
    control_hz: float = 1000.0,
    controller_overrides: Mapping[str, Any] | None = None,
    batch_size: int | None = None,
    errors: str = "raise",
) -> list[Trace]:
    """Run one controller through one experiment on many rigs at once; one Trace per rig.

    ``seeds``, ``plants`` and ``fidelity`` are each one value for every rig or a
    sequence with one value per rig (the sequences must have the same length, which is
    the number of rigs; all single values: one rig). Rig i is bit for bit
    ``run_episode(controller, experiment, seeds[i], params=plants[i],
    fidelity=fidelity[i], ...)``, and its failure is the exception that call raises.
    A batched controller (:func:`pam_gym.controllers.base.is_batched`) steps up to
    ``batch_size`` rigs per native vector env, in one compiled loop if it offers a
    compiled step (:mod:`pam_gym.eval.rollout`), else with one ``act_batch`` per control
    step (:mod:`pam_gym.eval.batched`: how failures are isolated); any other controller
    runs the rigs one after the other through :func:`run_episode`. ::

        traces = run_episodes("pismc", "step", seeds=range(8))        # 8 noise seeds
        traces = run_episodes("smc", "poly7", seeds=[0, 0], plants=[p1, p2])

    :param controller: a registered name (one instance per batch, made with
        ``controllers.make(name, **controller_overrides)``), a ``(label, factory)`` pair
        (``factory()`` per batch), or an instance (reset before each batch)
    :param experiment: experiment id (:data:`~pam_gym.eval.experiments.EXPERIMENT_IDS`)
    :param seeds: ``env.reset`` seed(s): integers in [0, 2**63); a ``range`` or 1-D
        array counts as a sequence
    :param plants: plant parameters (preset name, overrides dict, PAMParams; None:
        ``reconstructed``), or a list or tuple of them
    :param fidelity: ``"lab"``, ``"ideal"`` or a LabConfig, or a list or tuple of them
    :param control_hz: control rate of every rig, Hz
    :param controller_overrides: keyword overrides for ``controllers.make``
    :param batch_size: rigs per vector env (None:
        :data:`pam_gym.eval.batched.DEFAULT_BATCH_SIZE`, 256); the traces do not depend
        on it
    :param errors: ``"raise"``: raise the first failing rig's exception (in rig order)
        once every rig has run; ``"return"``: that rig's entry of the list is the
        exception instead of a Trace
    :raises ValueError: bad arguments (before anything runs): an unknown experiment,
        preset or fidelity, an impossible plant, sequences of different lengths, a bad
        seed, control rate, ``batch_size`` or ``errors``
    :raises TypeError: a seed that is not an integer
    """
    from pam_gym.eval.batched import DEFAULT_BATCH_SIZE, Job, Rig, check_batch_size, run_jobs
    from pam_gym.inputs import check_seed
    from pam_gym.lab import resolve_fidelity
    from pam_gym.params import resolve_params
    from pam_gym.settings import MAX_CONTROL_HZ

    if errors not in ("raise", "return"):
        raise ValueError(f"errors = {errors!r} must be 'raise' or 'return'")
    size = check_batch_size(DEFAULT_BATCH_SIZE if batch_size is None else batch_size)
    exp = get_experiment(experiment)
    if isinstance(control_hz, bool) or not isinstance(control_hz, (int, float)) or not (
            0.0 < control_hz <= MAX_CONTROL_HZ):
        raise ValueError(f"control_hz = {control_hz!r} must be a number in (0, "
                         f"{MAX_CONTROL_HZ:g}] Hz, e.g. 1000.0")
    if isinstance(seeds, range):
        seeds = list(seeds)
    given = {"seeds": _per_rig("seeds", seeds, "seed"),
             "plants": _per_rig("plants", plants, "plant"),
             "fidelity": _per_rig("fidelity", fidelity, "fidelity")}
    lengths = {name: len(v) for name, v in given.items() if v is not None}
    if len(set(lengths.values())) > 1:
        raise ValueError("seeds, plants and fidelity give different numbers of rigs ("
                         + ", ".join(f"{k}: {v}" for k, v in lengths.items())
                         + "); pass sequences of one length, or single values")
    n = next(iter(lengths.values()), 1)

    def each(name: str, single: Any, resolve: Any) -> list[Any]:
        values = given[name]
        if values is None:
            return [resolve(single)] * n
        made: dict[int, Any] = {}
        out = []
        for i, v in enumerate(values):
            if id(v) not in made:
                try:
                    made[id(v)] = resolve(v)
                except (TypeError, ValueError) as err:
                    raise type(err)(f"{name}[{i}]: {err}") from None
            out.append(made[id(v)])
        return out

    seed_list = each("seeds", seeds, lambda s: check_seed(s, "seed"))
    if any(s is None for s in seed_list):
        raise TypeError("a seed is None; pass integers in [0, 2**63) (run_episodes "
                        "reproduces each rig from its seed)")
    rigs = tuple(Rig(exp, int(s), p, lab) for s, p, lab in zip(
        seed_list, each("plants", plants, resolve_params),
        each("fidelity", fidelity, resolve_fidelity), strict=True))
    job = Job(controller, rigs, controller_overrides)
    outcomes = run_jobs([job], control_hz=control_hz, batch_size=size)[0]
    if errors == "raise":
        for outcome in outcomes:
            if isinstance(outcome, Exception):
                raise outcome
    return outcomes  # type: ignore[return-value]  (Traces, or exceptions on request)
