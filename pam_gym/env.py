"""``PAM-Track-v0``: track a reference with a pneumatic artificial muscle.

The class docstring of :class:`PAMTrackEnv` is the environment's manual. The physics is
that of :mod:`pam_gym.dynamics`; one step is one call of the compiled kernel
:func:`pam_gym.kernel.step_one`, which the native vector env
(:class:`pam_gym.vector_env.PAMTrackVectorEnv`) shares.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from gymnasium.error import ResetNeeded

from pam_gym.dynamics import substeps_for
from pam_gym.errors import SimulationError
from pam_gym.kernel import (
    BAD_ACTION,
    N_SIM,
    NOISE_BLOCK,
    NOISE_EXHAUSTED,
    NOISE_I,
    NONFINITE,
    PRE_P,
    PRE_U,
    PRE_V,
    PRE_X,
    STEP,
    TIME,
    VOLTAGE,
    X_MAX_M,
    X_MIN_M,
    X_REF,
    P,
    V,
    X,
    configure,
    reset_one,
    step_one,
)
from pam_gym.lab import LabConfig, resolve_fidelity
from pam_gym.observation import DEFAULT_REWARD_WEIGHTS, OBS_BOUNDS, OBS_SIZE
from pam_gym.params import PAMParams, resolve_params
from pam_gym.randomization import DomainRandomization, resolve_randomization
from pam_gym.references import REFERENCE_IDS, Reference, make_reference, random_reference
from pam_gym.render import RENDER_FPS, TraceBuffer, TrackRenderer

__all__ = [
    "PAMTrackEnv",
    "MAX_CONTROL_HZ",
    "INFO_KEYS",
    "TrackSettings",
    "Episode",
    "resolve_settings",
    "resolve_reference_spec",
    "draw_episode",
]

#: Highest control rate accepted, Hz (the paper's loop runs at 1 kHz).
MAX_CONTROL_HZ = 10_000.0
#: Keys of ``info`` at reset and at every step (SI units, see the class docstring).
INFO_KEYS: tuple[str, ...] = ("t", "x", "x_dot", "pressure", "x_ref", "voltage")
#: Length of the tracking trace drawn by ``render``, s.
TRACE_S = 2.0


# --- settings shared by the scalar and the vector env ---------------------------------
@dataclass(frozen=True)
class TrackSettings:
    """The validated constructor arguments of a ``PAM-Track-v0`` env (scalar or vector).

    :param params: nominal plant. :param lab: nominal lab elements.
    :param control_hz: control rate, Hz. :param reward_weights: (w_u, w_du).
    :param random_duration_s: length of random references, s.
    :param randomization: per-episode domain randomisation, or None.
    """

    params: PAMParams
    lab: LabConfig
    control_hz: float
    reward_weights: tuple[float, float]
    random_duration_s: float
    randomization: DomainRandomization | None


@dataclass(frozen=True)
class Episode:
    """What one reset drew: the reference, the plant and the lab of the episode.

    :param reference: the reference trajectory. :param params: the plant.
    :param lab: the lab elements. :param n_steps: episode length, steps.
    :param has_noise: whether the sensors are noisy (the noise block is drawn).
    """

    reference: Reference
    params: PAMParams
    lab: LabConfig
    n_steps: int
    has_noise: bool


def _finite_number(name: str, value: Any, hint: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} = {value!r} must be a number; {hint}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} = {value} must be finite; {hint}")
    return value


def resolve_settings(
    fidelity: str | LabConfig,
    params: PAMParams | str | Mapping[str, float] | None,
    control_hz: float,
    randomize: bool | DomainRandomization,
    reward_weights: tuple[float, float],
    random_duration_s: float,
) -> TrackSettings:
    """Validate the env's constructor arguments (see :class:`PAMTrackEnv`).

    :raises ValueError: naming the bad value, the constraint and the fix.
    """
    plant = resolve_params(params)
    lab = resolve_fidelity(fidelity)
    hz = _finite_number("control_hz", control_hz, "pass the control rate in Hz, e.g. 1000.0")
    if not 0.0 < hz <= MAX_CONTROL_HZ:
        raise ValueError(
            f"control_hz = {hz:g} must lie in (0, {MAX_CONTROL_HZ:g}] Hz; the paper's rig "
            "runs at 1000.0"
        )
    substeps_for(1.0 / hz, plant.as_array())  # refuses a plant no sub-step count can hold
    try:
        w_u, w_du = reward_weights
    except (TypeError, ValueError):
        raise ValueError(
            f"reward_weights = {reward_weights!r} must be a pair (w_u, w_du), e.g. "
            f"{DEFAULT_REWARD_WEIGHTS}"
        ) from None
    weights = []
    for name, w in (("w_u", w_u), ("w_du", w_du)):
        w = _finite_number(f"reward weight {name}", w, "pass a number >= 0")
        if w < 0.0:
            raise ValueError(f"reward weight {name} = {w:g} must be >= 0 (it is a penalty)")
        weights.append(w)
    duration = _finite_number(
        "random_duration_s", random_duration_s, "pass the random references' length in s"
    )
    if round(duration * hz) < 1:
        raise ValueError(
            f"random_duration_s = {duration:g} s is shorter than one control period at "
            f"{hz:g} Hz; pass at least {1.0 / hz:g} s (default 10.0)"
        )
    return TrackSettings(plant, lab, hz, (weights[0], weights[1]), duration,
                         resolve_randomization(randomize, plant))


def resolve_reference_spec(reference: Any, control_hz: float) -> str | Reference:
    """``"random"`` stays a string; a paper id or a Reference becomes a checked Reference.

    :param reference: an id of ``REFERENCE_IDS`` or a :class:`Reference`.
    :param control_hz: control rate, Hz (the reference must last at least one period).
    :raises ValueError: unknown id, wrong type, too short, or starting outside the
        physical range [X_MIN_M, X_MAX_M].
    """
    if isinstance(reference, str) and reference == "random":
        return "random"
    try:
        ref = make_reference(reference)
    except TypeError as err:
        raise ValueError(str(err)) from None
    if round(ref.duration_s * control_hz) < 1:
        raise ValueError(
            f"reference {ref.name!r} lasts {ref.duration_s:g} s, shorter than one control "
            f"period at {control_hz:g} Hz; make it longer or raise control_hz"
        )
    x0 = ref(0.0)[0]
    if not X_MIN_M <= x0 <= X_MAX_M:
        raise ValueError(
            f"reference {ref.name!r} starts at x_D(0) = {x0 * 1e3:.4g} mm, outside the "
            f"physical range [{X_MIN_M * 1e3:g}, {X_MAX_M * 1e3:g}] mm; start it inside"
        )
    return ref


def fill_noise(rng: np.random.Generator, noise: np.ndarray, has_noise: bool) -> None:
    """Refill a noise block in place: standard normals from ``rng``, or zeros if noise-free.

    :param rng: the env's generator. :param noise: (NOISE_BLOCK, 2) float64 block.
    :param has_noise: False for noise-free sensors (no draw is made).
    """
    if has_noise:
        rng.standard_normal(out=noise)
    else:
        noise.fill(0.0)


def draw_episode(
    settings: TrackSettings,
    reference_spec: str | Reference,
    rng: np.random.Generator,
    noise: np.ndarray,
) -> Episode:
    """Draw a new episode from ``rng`` in the fixed order both envs share.

    Order: (1) plant and lab, if randomised (:meth:`DomainRandomization.sample`);
    (2) the reference, if ``"random"`` (:func:`random_reference`); (3) the noise block
    (NOISE_BLOCK x 2 standard normals, written into ``noise``), if the sensors are noisy.

    :param settings: the env's settings. :param reference_spec: ``"random"`` or a Reference.
    :param rng: the env's generator. :param noise: the env's noise block, written.
    """
    if settings.randomization is not None:
        params, lab = settings.randomization.sample(rng, settings.params, settings.lab)
    else:
        params, lab = settings.params, settings.lab
    if isinstance(reference_spec, Reference):
        reference = reference_spec
    else:
        reference = random_reference(rng, settings.random_duration_s)
    has_noise = lab.position_noise_m > 0.0 or lab.pressure_noise_pa > 0.0
    fill_noise(rng, noise, has_noise)
    n_steps = round(reference.duration_s * settings.control_hz)
    return Episode(reference, params, lab, n_steps, has_noise)


def check_reset_options(options: Mapping[str, Any] | None) -> Any:
    """The ``reference`` reset option, or None; any other key is refused.

    :raises ValueError: unknown option keys.
    """
    if not options:
        return None
    unknown = sorted(set(options) - {"reference"})
    if unknown:
        raise ValueError(
            f"unknown reset option(s) {', '.join(map(repr, unknown))}; the only option is "
            "'reference' (an id of " + ", ".join(REFERENCE_IDS) + " or a Reference)"
        )
    return options.get("reference")


def simulation_error(sim: np.ndarray, where: str = "") -> SimulationError:
    """A :class:`SimulationError` describing the failed step of one env's ``sim`` vector."""
    s = sim.tolist()  # Python floats: their repr is plain "nan", "1.25"
    return SimulationError(
        f"the plant's integration became non-finite{where} at step {int(s[STEP]) + 1} "
        f"(t = {s[TIME]:.6g} s): from state x = {s[PRE_X]!r} m, v = {s[PRE_V]!r} m/s, "
        f"P = {s[PRE_P]!r} Pa, u_spool = {s[PRE_U]!r} V with command "
        f"u = {s[VOLTAGE]!r} V it reached x = {s[X]!r} m, v = {s[V]!r} m/s, "
        f"P = {s[P]!r} Pa. Reset the env; if the plant was overridden, check its "
        "parameters (a very light or very soft plant needs a higher control_hz)"
    )


class PAMTrackEnv(gym.Env[np.ndarray, np.ndarray]):
    """
    ## Description

    A McKibben pneumatic artificial muscle (PAM) lifts a payload; one proportional valve
    fills it from a supply or vents it to atmosphere. The task is the paper's ("Robust
    control law for pneumatic artificial muscles"): make the contraction ``x`` follow a
    reference ``x_D(t)`` (a sine, 7th-order point-to-point moves, a step, or a random
    trajectory) with the valve command as the only input. The plant is the corrected
    model of MODEL.md section 1 (eqs 1-16: McKibben geometry and force, isothermal
    chamber, orifice flow); by default ("lab" fidelity) it sits in a model of the
    paper's rig: 1 kHz loop, 109 Hz valve spool lag, quantised and noisy position and
    pressure sensors. Units are SI internally; the observation is scaled to order one.

    ## Action Space

    An ``ndarray`` of shape ``(1,)``, float32, in [-1, 1], mapped linearly onto the valve
    command ``u = a * u_max`` (u_max = 2.5 V): ``u > 0`` fills from the supply, ``u < 0``
    vents (eq 13). Finite actions outside [-1, 1] are clipped; NaN or inf raise
    ``ValueError``. The command is held over the control period (zero-order hold).

    | Num | Action        | Min  | Max | Unit            |
    |-----|---------------|------|-----|-----------------|
    | 0   | valve command | -1.0 | 1.0 | u_max = 2.5 V   |

    ## Observation Space

    An ``ndarray`` of shape ``(9,)``, float32: what the rig measures and what the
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
      measurements, no valve lag) or a ``pam_gym.lab.LabConfig``.
    - ``params``: None (preset ``reconstructed``), a preset name, a dict of overrides
      (``{"M": 0.9}``, SI units) or a ``PAMParams``.
    - ``control_hz``: control rate, Hz, in (0, 10000] (default 1000). The action is held
      over ``substeps_for(1 / control_hz, p)`` RK4 sub-steps of at most 0.5 ms
      (shorter for a stiffer plant: ``pam_gym.dynamics.max_stable_substep``).
    - ``randomize``: False (default), True (the default ranges of
      ``pam_gym.randomization``: payload, stiffness, supply pressure, discharge
      coefficient, temperature, sensor noise) or a ``DomainRandomization``; drawn at
      each reset from ``np_random``.
    - ``render_mode``: None, ``"rgb_array"`` (a uint8 (400, 720, 3) frame: the muscle to
      scale coloured by pressure, and x and x_D over the last 2 s) or ``"human"`` (the
      same in a matplotlib window, redrawn at most ``render_fps`` = 50 times per
      simulated second). ``RecordVideo`` stores one frame per step and plays them at
      50 fps: at 1 kHz a video runs 20x slower than the rig.
    - ``reward_weights``: (w_u, w_du) of the reward, each >= 0.
    - ``random_duration_s``: length of random references, s (default 10).

    Reset options: ``reset(options={"reference": id_or_Reference})`` switches the
    reference; the new one is kept for later resets.

    ``info`` (for scoring only; a controller must not read it), at reset and every step:
    ``t`` (s), ``x`` (true contraction, m), ``x_dot`` (m/s), ``pressure`` (true absolute
    chamber pressure, Pa), ``x_ref`` (m), ``voltage`` (the command applied over the last
    period after clipping, V; 0 at reset).

    Attributes of the current episode: ``reference`` (the ``Reference``), ``params``
    (the ``PAMParams``) and ``lab`` (the ``LabConfig``).

    ## Version History

    * v0: Initial release.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": RENDER_FPS}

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
    ) -> None:
        self._settings = resolve_settings(
            fidelity, params, control_hz, randomize, reward_weights, random_duration_s
        )
        self._ref_spec = resolve_reference_spec(reference, self._settings.control_hz)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode = {render_mode!r} is not supported; pass None, 'rgb_array' "
                "or 'human'"
            )
        self.render_mode = render_mode
        self.action_space = spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.observation_space = spaces.Box(-OBS_BOUNDS, OBS_BOUNDS, (OBS_SIZE,), np.float32)

        #: The current episode's reference, plant and lab (set at reset).
        self.reference: Reference | None = None
        self.params: PAMParams = self._settings.params
        self.lab: LabConfig = self._settings.lab

        self._sim = np.zeros(N_SIM)
        self._p = self.params.as_array().copy()
        self._breaks = np.zeros(2)
        self._coefs = np.zeros((1, 8))
        self._sines = np.zeros((0, 3))
        self._noise = np.zeros((NOISE_BLOCK, 2))
        self._obs = np.zeros(OBS_SIZE, np.float32)
        self._has_noise = False
        # True whenever the next step must first leave the fast path: before the first
        # reset, after an error, and when the noise block needs a refill.
        self._slow_next = True
        self._needs_reset = True
        self._trace: TraceBuffer | None = None
        self._renderer: TrackRenderer | None = None
        self._last_frame_t = -math.inf
        if render_mode is not None:
            self._trace = TraceBuffer(max(1, round(TRACE_S * self._settings.control_hz)))

    # --- public properties ------------------------------------------------------------
    @property
    def control_hz(self) -> float:
        """Control rate, Hz."""
        return self._settings.control_hz

    @property
    def dt(self) -> float:
        """Control period, s."""
        return 1.0 / self._settings.control_hz

    @property
    def randomization(self) -> DomainRandomization | None:
        """The domain randomisation drawn at each reset, or None."""
        return self._settings.randomization

    # --- the Gymnasium API ------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode (see Starting State); ``options={"reference": ...}`` switches it.

        :param seed: seeds ``np_random``; the same seed gives the same episode bit for bit.
        :param options: ``{"reference": id or Reference}`` or None.
        """
        super().reset(seed=seed)
        new_ref = check_reset_options(options)
        if new_ref is not None:
            self._ref_spec = resolve_reference_spec(new_ref, self._settings.control_hz)
        episode = draw_episode(self._settings, self._ref_spec, self.np_random, self._noise)
        self._start(episode)
        t, x, x_dot, pressure, _, x_ref, voltage, _ = self._sim[:8].tolist()
        info = {"t": t, "x": x, "x_dot": x_dot, "pressure": pressure, "x_ref": x_ref,
                "voltage": voltage}
        return self._obs.copy(), info

    def step(
        self, action: np.ndarray
    ) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Apply ``action`` over one control period; see the class docstring.

        :param action: shape (1,), in [-1, 1] (clipped); NaN/inf raise ValueError.
        :raises SimulationError: the integration became non-finite.
        """
        try:
            a = float(action.item())
        except (AttributeError, ValueError):
            a = _action_value(action)
        if self._slow_next:
            self._prepare_step()
        status = step_one(self._sim, self._p, self._breaks, self._coefs, self._sines,
                          self._noise, self._obs, a)
        if status > 3:
            self._handle_status(status, a)
        t, x, x_dot, pressure, _, x_ref, voltage, rew = self._sim[:8].tolist()
        if self._trace is not None:
            self._trace.push(t, x, x_ref)
            if self.render_mode == "human" and t - self._last_frame_t >= 1.0 / RENDER_FPS:
                self.render()
        return (
            self._obs.copy(),
            rew,
            (status & 1) != 0,
            (status & 2) != 0,
            {"t": t, "x": x, "x_dot": x_dot, "pressure": pressure, "x_ref": x_ref,
             "voltage": voltage},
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
        t, x, _, pressure, _, x_ref, voltage, _ = self._sim[:8].tolist()
        self._last_frame_t = t
        return self._renderer.draw(t, x, x_ref, pressure, voltage, self._trace.samples())

    def close(self) -> None:
        """Release the renderer's figure."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # --- internals --------------------------------------------------------------------
    def _start(self, episode: Episode) -> None:
        self.reference = episode.reference
        self.params = episode.params
        self.lab = episode.lab
        self._has_noise = episode.has_noise
        s = self._settings
        self._p[:] = episode.params.as_array()
        configure(self._sim, self._p, episode.lab, s.control_hz, s.reward_weights,
                  episode.n_steps)
        ref = episode.reference
        self._breaks = np.array(ref.breaks)  # private writable copies (one numba type)
        self._coefs = np.array(ref.coefs)
        self._sines = np.array(ref.sines)
        reset_one(self._sim, self._p, self._breaks, self._coefs, self._sines, self._noise,
                  self._obs)
        self._needs_reset = False
        self._slow_next = False
        if self._trace is not None:
            self._trace.clear()
            self._trace.push(0.0, float(self._sim[X]), float(self._sim[X_REF]))
            self._last_frame_t = -math.inf
            if self._renderer is not None:
                self._renderer.set_params(episode.params)
            if self.render_mode == "human":
                self.render()

    def _prepare_step(self) -> None:
        if self._needs_reset:
            raise ResetNeeded(
                "call reset() before step(): the env has not been reset since it was made "
                "or since a SimulationError"
            )
        if self._sim[NOISE_I] >= NOISE_BLOCK:
            fill_noise(self.np_random, self._noise, self._has_noise)
            self._sim[NOISE_I] = 0.0
        self._slow_next = False

    def _handle_status(self, status: int, action: float) -> None:
        if status & BAD_ACTION:
            raise ValueError(
                f"action = {action!r} is not finite; pass a number in [-1, 1] "
                "(finite values outside are clipped)"
            )
        if status & NONFINITE:
            self._needs_reset = True
            self._slow_next = True
            raise simulation_error(self._sim)
        if status & NOISE_EXHAUSTED:
            self._slow_next = True  # refill right before the next step needs a row


def _action_value(action: Any) -> float:
    """Slow path of ``step``: any array-like of one number -> float."""
    arr = np.asarray(action, dtype=np.float64)
    if arr.size != 1:
        raise ValueError(
            f"action = {action!r} has shape {arr.shape}; PAM-Track-v0 takes one number, "
            "shape (1,), in [-1, 1]"
        )
    return float(arr.reshape(-1)[0])
