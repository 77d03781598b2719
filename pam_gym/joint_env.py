"""``PAM-Joint-v0``: track an angle with an antagonistic pair of pneumatic muscles.

The class docstring of :class:`PAMJointEnv` is the environment's manual (docs/joint.md,
"The env"). The plant is :mod:`pam_gym.joint_dynamics`; one step is one call of the
compiled kernel :func:`pam_gym.joint_kernel.step_one`, which the native vector env
(:class:`pam_gym.joint_vector_env.PAMJointVectorEnv`) shares. Reset, the slow path of a
step and the status handling are :class:`pam_gym.env_base.KernelEnv`'s, shared with
PAM-Track-v0.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from pam_gym import joint_kernel
from pam_gym.env_base import KernelEnv
from pam_gym.joint import CO_CONTRACTION_PA, JointParams
from pam_gym.joint_inputs import joint_action
from pam_gym.joint_kernel import (
    NEEDS_HANDLING,
    NOISE_COLUMNS,
    TERMINATED,
    THETA,
    THETA_REF,
    TRUNCATED,
    configure,
    read_report,
    reset_one,
    step_one,
)
from pam_gym.joint_lab import JointLabConfig
from pam_gym.joint_observation import DEFAULT_REWARD_WEIGHTS, joint_observation_bounds
from pam_gym.joint_randomization import JointRandomization
from pam_gym.joint_render import JointRenderer
from pam_gym.joint_settings import (
    JointEpisode,
    draw_joint_episode,
    resolve_joint_reference_spec,
    resolve_joint_settings,
)
from pam_gym.params import PAMParams
from pam_gym.references import DEFAULT_MAX_REST_S, Reference
from pam_gym.render import RENDER_FPS, TRACE_S

__all__ = ["PAMJointEnv"]

_ACT_ON = NEEDS_HANDLING | TERMINATED | TRUNCATED


class PAMJointEnv(KernelEnv):
    """
    ## Description

    Two McKibben muscles of the linear rig's preset pull on a cable over a pulley of a
    revolute joint; a link with a point mass hangs from it in a vertical plane. Each
    muscle has its own proportional valve. The task is the paper's on the joint: make
    the angle theta follow a reference theta_D(t) with the two valve commands as the only
    inputs. The plant, its lab and every number are on docs/joint.md
    (:mod:`pam_gym.joint_dynamics`, :mod:`pam_gym.joint_lab`). Units are SI internally;
    the observation is scaled to order one.

    ## Action Space

    An ``ndarray`` of shape ``(2,)``, float32, in [-1, 1]: the commands of valve 1 and
    valve 2, ``u_i = a_i * u_max`` (the muscle preset's ``u_max``, 2.5 V). ``u_i > 0``
    fills muscle i from the supply, ``u_i < 0`` vents it (eq 13). Muscle 1 shortens as
    theta grows. Finite actions outside [-1, 1] are clipped; NaN or inf raise
    ``ValueError``; an action that is not real numbers is a ``TypeError``, another shape
    a ``ValueError`` (:mod:`pam_gym.joint_inputs`). The commands are held over the
    control period.

    ## Observation Space

    An ``ndarray`` of shape ``(11,)``, float32, the fields of
    :mod:`pam_gym.joint_observation` (measured angle, both measured gauge pressures,
    the reference angle and its three derivatives, the measured error, the measured
    rate, both previous actions), each divided by a fixed scale (PAM-Track-v0's, carried
    through the 20 mm pulley) and clipped to its bound. At step k it holds the readings
    at t_k = k / control_hz and the reference at t_k.

    ## Rewards

    ``r = -|theta - theta_D| / 0.05 rad - w_u (a1^2 + a2^2) - w_du ((a1 - a1_prev)^2 +
    (a2 - a2_prev)^2)`` with the TRUE angle: 1 mm of cable at the default pulley costs 1
    per step, as on the linear rig. ``reward_weights = (0.01, 0.05)`` by default.

    ## Starting State

    At rest at the reference's start theta_D(0) with both valves closed, the chambers at
    the gauge pressures that hold it there with a sum of ``co_contraction_pa``
    (:func:`pam_gym.joint.holding_pressures`). Randomness (sensor noise, random
    references, randomisation) comes only from ``np_random``: ``reset(seed=s)``
    reproduces an episode bit for bit.

    ## Episode End

    - Truncation: after ``round(duration_s * control_hz)`` steps, the reference's length.
    - Termination: a contraction leaves [0, workspace at supply]
      (:func:`pam_gym.joint_dynamics.in_range`; |theta| > 0.794 rad for the default
      joint).
    - A non-finite state raises ``pam_gym.errors.SimulationError``. After the end or an
      error every ``step`` raises ``ResetNeeded`` until ``reset()``.

    ## Arguments

    - ``reference``: ``"random"`` (default), one of the paper's five ids mapped onto the
      joint (theta_D = (x_D - x0) / r: ``"sine_0.5hz"``, ``"sine_1hz"``, ``"poly7"``,
      ``"poly7_rest"``, ``"step"``), or a ``pam_gym.references.Reference`` in rad
      (:mod:`pam_gym.joint_references`).
    - ``fidelity``: ``"lab"`` (default), ``"ideal"`` or a
      ``pam_gym.joint_lab.JointLabConfig``.
    - ``params``: None (the default joint), a ``pam_gym.joint.JointParams``, a dict of
      its field overrides (``{"m": 0.5}``, SI units), or a muscle preset name or
      ``PAMParams`` (the default joint on those muscles).
    - ``control_hz``: control rate, Hz, in (0, 10000] (default 1000).
    - ``randomize``: False (default), True (the ranges of
      :mod:`pam_gym.joint_randomization`) or a ``JointRandomization``; drawn every reset.
    - ``render_mode``: None or ``"rgb_array"`` (uint8 (400, 720, 3):
      :mod:`pam_gym.joint_render`).
    - ``reward_weights``: (w_u, w_du), each >= 0.
    - ``random_duration_s``: length of random references, s (default 10).
    - ``random_max_rest_s``: longest rest of random ``moves`` references, s (default 3).
    - ``co_contraction_pa``: the sum of both gauge pressures at reset, Pa (default
      200e3, :data:`pam_gym.joint.CO_CONTRACTION_PA`).

    Reset options: ``reset(options={"reference": id_or_Reference})`` switches the
    reference (kept for later resets). Seeds as PAM-Track-v0's: an integer in [0, 2**63).

    ``info`` (for scoring only; a controller must not read it), at reset and every
    step: ``t`` (s), ``theta`` (true angle, rad), ``theta_dot`` (rad/s), ``pressure1``,
    ``pressure2`` (true absolute pressures, Pa), ``theta_ref`` (rad), ``voltage1``,
    ``voltage2`` (the commands applied over the last period, V; 0 at reset),
    ``spool_voltage1``, ``spool_voltage2`` (the lagged spool openings at ``t``, V).

    Attributes of the current episode: ``reference``, ``joint`` (the ``JointParams``) and
    ``lab`` (the ``JointLabConfig``).

    ## Version History

    * v0: Initial release.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": RENDER_FPS}
    _kernel = joint_kernel
    _draw_episode = staticmethod(draw_joint_episode)
    _trace_slots = (THETA, THETA_REF)
    _terminated_why = "terminated: a contraction left [0, workspace at supply]"

    def __init__(
        self,
        reference: str | Reference = "random",
        fidelity: str | JointLabConfig = "lab",
        params: JointParams | Mapping[str, Any] | str | PAMParams | None = None,
        control_hz: float = 1000.0,
        randomize: bool | JointRandomization = False,
        render_mode: str | None = None,
        reward_weights: tuple[float, float] = DEFAULT_REWARD_WEIGHTS,
        random_duration_s: float = 10.0,
        random_max_rest_s: float = DEFAULT_MAX_REST_S,
        co_contraction_pa: float = CO_CONTRACTION_PA,
    ) -> None:
        self._settings = resolve_joint_settings(
            fidelity, params, control_hz, randomize, reward_weights, random_duration_s,
            random_max_rest_s, co_contraction_pa)
        self._ref_spec = resolve_joint_reference_spec(reference, self._settings)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode = {render_mode!r} is not supported; pass None or "
                             "'rgb_array'")
        self.render_mode = render_mode
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        bounds = joint_observation_bounds()
        self.observation_space = spaces.Box(-bounds, bounds, bounds.shape, np.float32)

        #: The current episode's reference, joint and lab (set at reset).
        self.reference: Reference | None = None
        self.joint: JointParams = self._settings.joint
        self.lab: JointLabConfig = self._settings.lab

        self._p = self.joint.muscle.as_array().copy()
        self._q = self.joint.as_array().copy()
        self._init_state(bounds, NOISE_COLUMNS, render_mode)
        self._renderer: JointRenderer | None = None

    def step(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply ``action`` over one control period; see the class docstring.

        :param action: shape (2,), in [-1, 1] (clipped).
        :raises TypeError: not real numbers. :raises ValueError: NaN or inf, another shape.
        :raises ResetNeeded: not reset since it was made, since the episode ended or
            since a SimulationError. :raises SimulationError: a non-finite state.
        """
        if type(action) is np.ndarray and action.shape == (2,) and action.dtype.kind == "f":
            a1, a2 = action.tolist()
        else:
            a1, a2 = joint_action(action)
        if self._slow_next:
            self._prepare_step()
        status = step_one(self._sim, self._p, self._q, self._breaks, self._coefs, self._sines,
                          self._noise, self._obs, a1, a2)
        if status & _ACT_ON:
            self._handle_status(status, (a1, a2))
        rew, info = read_report(self._sim)
        if self._trace is not None:
            self._trace.push(info["t"], info["theta"], info["theta_ref"])
        return (self._obs.copy(), rew, (status & TERMINATED) != 0,
                (status & TRUNCATED) != 0, info)

    def render(self) -> np.ndarray | None:
        """A frame of the joint (uint8 (400, 720, 3)); None without a render_mode."""
        if self.render_mode is None:
            gym.logger.warn("render() was called without a render_mode; pass "
                            "render_mode='rgb_array' to gym.make('PAM-Joint-v0', ...)")
            return None
        if self._renderer is None:
            self._renderer = JointRenderer(self.joint, trace_s=TRACE_S)
        _, info = read_report(self._sim)
        return self._renderer.draw(info["t"], info["theta"], info["theta_ref"],
                                   info["pressure1"], info["pressure2"], info["voltage1"],
                                   info["voltage2"], self._trace.samples())

    # --- the joint's parts (the rest: pam_gym.env_base.KernelEnv) --------------------
    def _resolve_reference(self, ref: Any) -> str | Reference:
        return resolve_joint_reference_spec(ref, self._settings)

    def _start_plant(self, episode: JointEpisode) -> None:
        self.joint = episode.joint
        s = self._settings
        self._p[:] = episode.joint.muscle.as_array()
        self._q[:] = episode.joint.as_array()
        configure(self._sim, self._p, self._q, episode.lab, s.control_hz, s.reward_weights,
                  episode.n_steps, episode.rest)

    def _reset_kernel(self) -> None:
        reset_one(self._sim, self._p, self._q, self._breaks, self._coefs, self._sines,
                  self._noise, self._obs)

    def _restart_render(self, episode: JointEpisode) -> None:
        if self._renderer is not None:
            self._renderer.set_joint(episode.joint)

    def _bad_action(self, action: tuple[float, float]) -> str:
        return (f"action = {list(action)!r} is not finite; pass two numbers in "
                "[-1, 1] (finite values outside are clipped)")
