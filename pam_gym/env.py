"""``PAM-Track-v0``: track a reference with a pneumatic artificial muscle.

The class docstring of :class:`PAMTrackEnv` is the environment's manual. The physics is
that of :mod:`pam_gym.dynamics`; one step is one call of the compiled kernel
:func:`pam_gym.kernel.step_one`, which the native vector env
(:class:`pam_gym.vector_env.PAMTrackVectorEnv`) shares. Reset, the slow path of a step
and the status handling are :class:`pam_gym.env_base.KernelEnv`'s, shared with
PAM-Joint-v0.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from pam_gym import kernel
from pam_gym.env_base import KernelEnv
from pam_gym.episode import Episode, draw_episode
from pam_gym.inputs import scalar_action
from pam_gym.kernel import (
    NEEDS_HANDLING,
    TERMINATED,
    TRUNCATED,
    X_REF,
    X,
    configure,
    read_report,
    reset_one,
    step_one,
)
from pam_gym.lab import LabConfig
from pam_gym.observation import DEFAULT_REWARD_WEIGHTS, observation_bounds
from pam_gym.params import PAMParams
from pam_gym.randomization import DomainRandomization
from pam_gym.references import DEFAULT_MAX_REST_S, Reference
from pam_gym.render import RENDER_FPS, TRACE_S, TrackRenderer
from pam_gym.settings import resolve_reference_spec, resolve_settings

__all__ = ["PAMTrackEnv"]

# Status bits after which step must leave the fast path: the kernel's, and the episode's
# end (the next step must be refused until reset).
_ACT_ON = NEEDS_HANDLING | TERMINATED | TRUNCATED


class PAMTrackEnv(KernelEnv):
    """
    ## Description

    A McKibben pneumatic artificial muscle (PAM) lifts a payload; one proportional valve
    fills it from a supply or vents it to atmosphere. The task is the paper's ("Robust
    control law for pneumatic artificial muscles"): make the contraction ``x`` follow a
    reference ``x_D(t)`` (a sine, 7th-order point-to-point moves, a step, or a random
    trajectory) with the valve command as the only input. The plant is the paper's
    model (eqs 1-16: McKibben geometry and force, isothermal chamber, orifice flow) with
    its misprints corrected, as the docs' model page (docs/model.md) lists them; by
    default ("lab" fidelity) it sits in a model of the paper's rig: 1 kHz loop, 109 Hz
    valve spool lag, quantised and noisy position and pressure sensors. Units are SI
    internally; the observation is scaled to order one.

    ## Action Space

    An ``ndarray`` of shape ``(1,)``, float32, in [-1, 1], mapped linearly onto the valve
    command ``u = a * u_max`` (u_max = 2.5 V): ``u > 0`` fills from the supply, ``u < 0``
    vents (eq 13). Finite actions outside [-1, 1] are clipped; NaN or inf raise
    ``ValueError``. The command is held over the control period (zero-order hold).

    ``step`` also takes the action as a plain number, a list or tuple of one number, an
    array of any real dtype (ints, float16/32/64) of shape (1,) or (), or anything with
    ``__array__`` (a torch tensor). It refuses, before anything changes:
    ``TypeError`` for what is not a real number (None, bools, strings, complex numbers,
    dicts, arrays of dtype bool, str, complex or object holding such values);
    ``ValueError`` for any other shape. ``pam_gym.inputs`` holds these checks.

    | Num | Action        | Min  | Max | Unit            |
    |-----|---------------|------|-----|-----------------|
    | 0   | valve command | -1.0 | 1.0 | u_max = 2.5 V   |

    ## Observation Space

    An ``ndarray`` of shape ``(9,)`` (``(10,)`` with ``error_integral=True``, its last
    row below), float32: what the rig measures and what the
    controller knows, each divided by a fixed scale and clipped to the bounds
    (``pam_gym.observation.decode`` turns it back into SI units). At step k it holds
    the sensors' readings at ``t_k = k / control_hz`` and the reference at ``t_k``, so an
    action chosen from it acts over the next period.

    | Num | Observation | Quantity                                          | Scale   | Min  | Max |
    |-----|-------------|---------------------------------------------------|---------|------|-----|
    | 0   | x_meas      | measured contraction (string potentiometer)       | 0.04 m  | -2   | 2   |
    | 1   | p_meas      | measured gauge pressure (transducer)              | 340 kPa | -2   | 2   |
    | 2   | x_ref       | reference contraction x_D(t_k)                    | 0.04 m  | -2   | 2   |
    | 3   | v_ref       | reference velocity dx_D/dt                        | 0.1 m/s | -5   | 5   |
    | 4   | a_ref       | reference acceleration                            | 1 m/s^2 | -20  | 20  |
    | 5   | j_ref       | reference jerk                                    | 5 m/s^3 | -200 | 200 |
    | 6   | error_meas  | x_meas - x_ref                                    | 1 mm    | -100 | 100 |
    | 7   | v_meas      | (x_meas - prev. x_meas) / period; 0 at reset      | 0.1 m/s | -100 | 100 |
    | 8   | u_prev      | the previous action (0 at reset)                  | 1       | -1   | 1   |
    | 9   | error_integral | option error_integral: sum of error x period | 0.1 mm s | -100 | 100 |

    Under ``fidelity="ideal"`` the measurements are the true state exactly.

    ## Rewards

    *r = -|x - x_D| / (1 mm) - w_u a<sup>2</sup> - w_du (a - a<sub>prev</sub>)<sup>2</sup>*

    with the TRUE contraction ``x`` and the reference at the new time ``t_{k+1}``, the
    clipped action ``a``, the previous action ``a_prev`` (0 on the first step) and
    ``reward_weights = (w_u, w_du) = (0.01, 0.05)`` by default. A perfect tracker with no
    effort earns 0; 1 mm of error costs 1 per step.

    ## Starting State

    At rest in static equilibrium at the reference's start: ``x = x_D(0)``, ``v = 0``,
    ``P = Patm + k x / A(x)`` (eq 4 at rest, clamped to [Patm, Ps]), valve spool at
    0 V. The first observation has ``v_meas = 0`` and ``u_prev = 0``. Randomness (sensor
    noise, random references, domain randomisation) comes only from ``np_random``:
    ``reset(seed=s)`` reproduces an episode bit for bit.

    ## Episode End

    - Truncation: after ``round(duration_s * control_hz)`` steps, the reference's length
      (``sine_0.5hz`` 10 s, ``sine_1hz`` 6 s, ``poly7`` 10.5 s, ``poly7_rest`` 25.5 s,
      ``step`` 6 s; random references ``random_duration_s``). The env needs no
      ``TimeLimit`` wrapper.
    - Termination: the true contraction leaves the physical range [-5 mm, 60 mm]
      (``pam_gym.kernel.X_MIN_M``, ``X_MAX_M``): the muscle would be stretched or
      contracted beyond its build. The nominal plant's workspace is 0 .. 37.8 mm, so this
      happens only to overridden or randomised plants driven hard.
    - A non-finite state raises ``pam_gym.errors.SimulationError`` (never NaN).
    - After the episode ended (terminated or truncated) or a ``SimulationError``, every
      ``step`` raises Gymnasium's ``ResetNeeded`` ("call reset() before step(): the
      episode ended at t = 6 s ...") until ``reset()``: time never runs past the
      reference's end.

    ## Arguments

    ```python
    import gymnasium as gym
    env = gym.make("PAM-Track-v0")                       # lab rig, random references, 1 kHz
    env = gym.make("PAM-Track-v0", reference="sine_1hz", fidelity="ideal")
    venv = gym.make_vec("PAM-Track-v0", num_envs=4096)   # native batched env
    ```

    - ``reference``: ``"random"`` (default: a new ``random_reference`` each reset), one of
      the paper's ``"sine_0.5hz"``, ``"sine_1hz"``, ``"poly7"``, ``"poly7_rest"``,
      ``"step"``, or a ``pam_gym.references.Reference``.
    - ``fidelity``: ``"lab"`` (default), ``"ideal"`` (the exact plant, exact
      measurements, no valve lag), ``"rig"`` (the lab plus braid hysteresis, guide
      friction, the valve-muscle line, heat transfer, valve non-idealities and I/O
      latency: ``pam_gym.rig``) or a ``pam_gym.lab.LabConfig`` (a ``pam_gym.RigConfig``
      is one). ``RigConfig.off()`` is ``"lab"`` bit for bit.
    - ``params``: None (preset ``reconstructed``), a preset name, a dict of overrides
      (``{"M": 0.9}``, SI units) or a ``PAMParams``.
    - ``control_hz``: control rate, Hz, in (0, 10000] (default 1000). The action is held
      over ``substeps_for(1 / control_hz, p)`` RK4 sub-steps of at most 0.5 ms
      (shorter for a stiffer plant: ``pam_gym.dynamics.max_stable_substep``).
    - ``randomize``: False (default), True (the default ranges of
      ``pam_gym.randomization``: payload, stiffness, supply pressure, discharge
      coefficient, temperature, sensor noise; at fidelity ``"rig"`` also the rig's
      elements, ``RigRandomization``) or a ``DomainRandomization``; drawn at each reset
      from ``np_random``.
    - ``render_mode``: None, ``"rgb_array"`` (a uint8 (400, 720, 3) frame: the muscle to
      scale coloured by pressure, and x and x_D over the last 2 s) or ``"human"`` (the
      same in a matplotlib window, redrawn at most ``render_fps`` = 50 times per
      simulated second). ``RecordVideo`` stores one frame per step and plays them at
      50 fps: at 1 kHz a video runs 20x slower than the rig.
    - ``reward_weights``: (w_u, w_du) of the reward, each >= 0.
    - ``random_duration_s``: length of random references, s (default 10).
    - ``error_integral``: False (default) or True: the observation gets a tenth field,
      the running sum of the measured error times the control period since the reset
      (scale 0.1 mm s, the sum clamped to +-10 mm s: ``pam_gym.observation``), the integral
      action that lets a policy hold a position over a long rest. Off, the observation is
      the nine fields above bit for bit.
    - ``random_max_rest_s``: longest rest of the random ``moves`` references, s (>= 0.2,
      default 3; ``pam_gym.references.random_reference``). 10 gives rests as long as the
      paper's ``poly7_rest``; with ``random_duration_s`` above 10 they fit in an episode.

    Reset options: ``reset(options={"reference": id_or_Reference})`` switches the
    reference; the new one is kept for later resets. ``options`` must be None or a dict
    (else ``TypeError``) whose only key is ``"reference"`` (else ``ValueError``). The
    seed of ``reset(seed=s)`` is an integer in [0, 2**63), a Python int or a numpy
    integer; a bool or a float is a ``TypeError``, a negative or larger seed a
    ``ValueError``. A refused ``reset`` changes nothing.

    ``info`` (for scoring only; a controller must not read it), at reset and every step:
    ``t`` (s), ``x`` (true contraction, m), ``x_dot`` (m/s), ``pressure`` (true absolute
    chamber pressure, Pa), ``x_ref`` (m), ``voltage`` (the command applied over the last
    period after clipping, V; 0 at reset), ``spool_voltage`` (the lagged spool opening at
    ``t`` as the command that holds it, V; ``voltage`` for an ideal valve; 0 at reset; at
    fidelity ``"rig"`` the opening the flow goes through, after the I/O latency and the
    line's delay and attenuation).

    Attributes of the current episode: ``reference`` (the ``Reference``), ``params``
    (the ``PAMParams``) and ``lab`` (the ``LabConfig``).

    ## Version History

    * v0: Initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": RENDER_FPS}
    _kernel = kernel
    _draw_episode = staticmethod(draw_episode)
    _trace_slots = (X, X_REF)
    _terminated_why = "terminated: x left the physical range"

    def __init__(
        self,
        reference: str | Reference = "random",
        fidelity: str | LabConfig = "lab",
        params: PAMParams | str | Mapping[str, float] | None = None,
        control_hz: float = 1000.0,
        randomize: bool | DomainRandomization = False,
        render_mode: str | None = None,
        reward_weights: tuple[float, float] = DEFAULT_REWARD_WEIGHTS,
        random_duration_s: float = 10.0,
        error_integral: bool = False,
        random_max_rest_s: float = DEFAULT_MAX_REST_S,
    ) -> None:
        self._settings = resolve_settings(
            fidelity, params, control_hz, randomize, reward_weights, random_duration_s,
            error_integral, random_max_rest_s,
        )
        self._ref_spec = resolve_reference_spec(reference, self._settings.control_hz)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode = {render_mode!r} is not supported; pass None, 'rgb_array' "
                "or 'human'"
            )
        self.render_mode = render_mode
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        bounds = observation_bounds(self._settings.error_integral)
        self.observation_space = spaces.Box(-bounds, bounds, bounds.shape, np.float32)

        #: The current episode's reference, plant and lab (set at reset).
        self.reference: Reference | None = None
        self.params: PAMParams = self._settings.params
        self.lab: LabConfig = self._settings.lab

        self._p = self.params.as_array().copy()
        self._init_state(bounds, 2, render_mode)
        self._renderer: TrackRenderer | None = None
        self._last_frame_t = -math.inf

    # --- the Gymnasium API (reset, close: pam_gym.env_base.KernelEnv) ----------------
    def step(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply ``action`` over one control period; see the class docstring.

        :param action: shape (1,) or a plain number, in [-1, 1] (clipped).
        :raises TypeError: the action is not a real number (see Action Space).
        :raises ValueError: NaN or inf, or a shape other than (1,) or ().
        :raises ResetNeeded: the env was not reset since it was made, since the episode
            ended or since a SimulationError.
        :raises SimulationError: the integration became non-finite.
        """
        # Fast path: a float array of shape (1,) (item() gives a Python float, ndim 1).
        try:
            a = action.item()
        except Exception:  # noqa: BLE001 - anything else takes the checked path
            a = scalar_action(action)
        else:
            if type(a) is not float or action.ndim != 1:
                a = scalar_action(action)
        if self._slow_next:
            self._prepare_step()
        status = step_one(self._sim, self._p, self._breaks, self._coefs, self._sines,
                          self._noise, self._obs, a)
        if status & _ACT_ON:
            self._handle_status(status, a)
        rew, info = read_report(self._sim)
        if self._trace is not None:
            t = info["t"]
            self._trace.push(t, info["x"], info["x_ref"])
            if self.render_mode == "human" and t - self._last_frame_t >= 1.0 / RENDER_FPS:
                self.render()
        return (
            self._obs.copy(),
            rew,
            (status & TERMINATED) != 0,
            (status & TRUNCATED) != 0,
            info,
        )

    def render(self) -> np.ndarray | None:
        """A frame of the rig (``rgb_array``: uint8 (400, 720, 3)); see ``render_mode``."""
        if self.render_mode is None:
            gym.logger.warn(
                "render() was called without a render_mode; pass render_mode='rgb_array' "
                "to gym.make('PAM-Track-v0', ...)"
            )
            return None
        if self._renderer is None:
            self._renderer = TrackRenderer(self.params, human=self.render_mode == "human",
                                           trace_s=TRACE_S)
        _, info = read_report(self._sim)
        self._last_frame_t = info["t"]
        return self._renderer.draw(info["t"], info["x"], info["x_ref"], info["pressure"],
                                   info["voltage"], self._trace.samples())

    # --- the plant's parts (the rest: pam_gym.env_base.KernelEnv) --------------------
    def _resolve_reference(self, ref: Any) -> str | Reference:
        return resolve_reference_spec(ref, self._settings.control_hz)

    def _start_plant(self, episode: Episode) -> None:
        self.params = episode.params
        s = self._settings
        self._p[:] = episode.params.as_array()
        configure(self._sim, self._p, episode.lab, s.control_hz, s.reward_weights,
                  episode.n_steps)

    def _reset_kernel(self) -> None:
        reset_one(self._sim, self._p, self._breaks, self._coefs, self._sines, self._noise,
                  self._obs)

    def _restart_render(self, episode: Episode) -> None:
        self._last_frame_t = -math.inf
        if self._renderer is not None:
            self._renderer.set_params(episode.params)
        if self.render_mode == "human":
            self.render()

    def _bad_action(self, action: float) -> str:
        return (f"action = {action!r} is not finite; pass a number in [-1, 1] "
                "(finite values outside are clipped)")
