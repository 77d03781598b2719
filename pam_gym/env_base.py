"""The scaffolding both scalar envs share: reset, the slow path of a step, status, close.

:class:`KernelEnv` is the part of :class:`pam_gym.env.PAMTrackEnv` (``PAM-Track-v0``) and
:class:`pam_gym.joint_env.PAMJointEnv` (``PAM-Joint-v0``) that does not depend on the
plant: the checked reset (seed, options, reference switch, the episode drawn from
``np_random`` by the same function as the vector env's), the start of an episode (the
reference's private copies, the trace), the slow path before a step (refuse until
reset, refill a used-up noise block) and what a step's status bits lead to (a
``ValueError`` for a non-finite action, a ``SimulationError``, the episode's end). The
fast path of ``step`` stays in each env: it is one compiled call with the plant's own
arguments. A subclass names its kernel module (:attr:`KernelEnv._kernel`) and provides
the plant's parts (:meth:`_resolve_reference`, :meth:`_start_plant`,
:meth:`_reset_kernel`, the texts of :meth:`_bad_action` and :attr:`_terminated_why`).
"""

from __future__ import annotations

from collections.abc import Callable
from types import ModuleType
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.error import ResetNeeded

from pam_gym.episode import fill_noise
from pam_gym.inputs import check_reset_options, check_seed
from pam_gym.render import TRACE_S, TraceBuffer

__all__ = ["KernelEnv"]


class KernelEnv(gym.Env[np.ndarray, np.ndarray]):
    """One env of a compiled kernel (module docs); not an env by itself.

    A subclass's ``__init__`` sets ``_settings`` and ``_ref_spec`` and calls
    :meth:`_init_state`; its ``step`` calls :meth:`_prepare_step`
    when ``_slow_next`` is set and :meth:`_handle_status` when the kernel's status has a
    bit to act on.
    """

    #: The compiled kernel module (slots ``TIME``, ``NOISE_I``, the trace's value and
    #: reference slots, ``NOISE_BLOCK``, the status bits, ``read_report``,
    #: ``simulation_error``).
    _kernel: ModuleType
    #: ``draw(settings, reference_spec, rng, noise) -> episode``, as the vector env's.
    _draw_episode: Callable[..., Any]
    #: The kernel's slots of the traced value and its reference.
    _trace_slots: tuple[int, int]
    #: Why a terminated episode ended, for ``ResetNeeded``'s message.
    _terminated_why: str

    # --- set-up ----------------------------------------------------------------------
    def _init_state(self, bounds: np.ndarray, noise_columns: int, render_mode: str | None
                    ) -> None:
        """The kernel's arrays, the flags and the trace of a new env (before any reset).

        :param bounds: observation bounds (obs size,). :param noise_columns: columns of
            the noise block. :param render_mode: a trace is kept when not None.
        """
        k = self._kernel
        self._sim = np.zeros(k.N_SIM)
        self._breaks = np.zeros(2)
        self._coefs = np.zeros((1, 8))
        self._sines = np.zeros((0, 3))
        self._noise = np.zeros((k.NOISE_BLOCK, noise_columns))
        self._obs = np.zeros(bounds.shape, np.float32)
        self._has_noise = False
        # True whenever the next step must first leave the fast path: before the first
        # reset, after an error, and when the noise block needs a refill.
        self._slow_next = True
        self._needs_reset = True
        self._reset_why = "the env has not been reset since it was made"
        self._trace: TraceBuffer | None = None
        self._renderer: Any = None
        if render_mode is not None:
            self._trace = TraceBuffer(max(1, round(TRACE_S * self._settings.control_hz)))

    # --- public properties -----------------------------------------------------------
    @property
    def control_hz(self) -> float:
        """Control rate, Hz."""
        return self._settings.control_hz

    @property
    def dt(self) -> float:
        """Control period, s."""
        return 1.0 / self._settings.control_hz

    @property
    def randomization(self) -> Any:
        """The randomisation drawn at each reset, or None."""
        return self._settings.randomization

    # --- the Gymnasium API -----------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Start an episode (see Starting State); ``options={"reference": ...}`` switches it.

        :param seed: seeds ``np_random``; the same seed gives the same episode bit for bit.
            An integer in [0, 2**63) (Python or numpy, not a bool) or None.
        :param options: ``{"reference": id or Reference}`` or None.
        :raises TypeError: a seed that is not an integer, options that are not a dict.
        :raises ValueError: a seed out of range, an unknown option or reference.
        """
        seed = check_seed(seed)  # every check before anything changes
        spec = self._ref_spec
        options = check_reset_options(options)
        if "reference" in options:
            spec = self._resolve_reference(options["reference"])
        super().reset(seed=seed)
        self._ref_spec = spec
        self._start(self._draw_episode(self._settings, spec, self.np_random, self._noise))
        return self._obs.copy(), self._kernel.read_report(self._sim)[1]

    def close(self) -> None:
        """Release the renderer's figure."""
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    # --- the plant's hooks -----------------------------------------------------------
    def _resolve_reference(self, ref: Any) -> Any:
        """The checked reference spec of ``ref`` under this env's settings."""
        raise NotImplementedError

    def _start_plant(self, episode: Any) -> None:
        """Take the episode's plant: its attribute, packed arrays and ``configure``."""
        raise NotImplementedError

    def _reset_kernel(self) -> None:
        """The kernel's ``reset_one`` on this env's arrays."""
        raise NotImplementedError

    def _restart_render(self, episode: Any) -> None:
        """Bring the renderer to the new episode (its trace already restarted)."""

    def _bad_action(self, action: Any) -> str:
        """The message of the ``ValueError`` for a non-finite ``action``."""
        raise NotImplementedError

    # --- internals -------------------------------------------------------------------
    def _start(self, episode: Any) -> None:
        self.reference = episode.reference
        self._start_plant(episode)
        self.lab = episode.lab
        self._has_noise = episode.has_noise
        ref = episode.reference
        self._breaks = np.array(ref.breaks)  # private writable copies (one numba type)
        self._coefs = np.array(ref.coefs)
        self._sines = np.array(ref.sines)
        self._reset_kernel()
        self._needs_reset = False
        self._slow_next = False
        if self._trace is not None:
            value, ref_slot = self._trace_slots
            self._trace.clear()
            self._trace.push(0.0, float(self._sim[value]), float(self._sim[ref_slot]))
            self._restart_render(episode)

    def _prepare_step(self) -> None:
        if self._needs_reset:
            raise ResetNeeded(f"call reset() before step(): {self._reset_why}")
        k = self._kernel
        if self._sim[k.NOISE_I] >= k.NOISE_BLOCK:
            fill_noise(self.np_random, self._noise, self._has_noise)
            self._sim[k.NOISE_I] = 0.0
        self._slow_next = False

    def _handle_status(self, status: int, action: Any) -> None:
        k = self._kernel
        if status & k.BAD_ACTION:
            raise ValueError(self._bad_action(action))
        if status & k.NONFINITE:
            self._needs_reset = True
            self._slow_next = True
            self._reset_why = "the last step raised a SimulationError"
            raise k.simulation_error(self._sim)
        if status & (k.TERMINATED | k.TRUNCATED):
            t = float(self._sim[k.TIME])
            self._reset_why = (
                f"the episode ended at t = {t:g} s (" + (
                    self._terminated_why if status & k.TERMINATED else
                    "truncated at the end of the reference"
                ) + ")"
            )
            self._needs_reset = True
            self._slow_next = True
        elif status & k.NOISE_EXHAUSTED:
            self._slow_next = True  # refill right before the next step needs a row
