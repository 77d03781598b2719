"""What one reset draws, in the one order the scalar and the vector env share.

:func:`draw_episode` takes everything random about an episode from the env's
``numpy.random.Generator``: the plant and the lab (domain randomisation), the reference
(if random) and the first block of sensor noise; :func:`fill_noise` refills that block
when the kernel has used it up. Because both envs call these functions with their own
Generator, env i of a vector env seeded ``s`` draws exactly what a scalar env seeded
``s + i`` draws.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pam_gym.lab import LabConfig
from pam_gym.params import PAMParams
from pam_gym.references import Reference, random_reference
from pam_gym.settings import TrackSettings

__all__ = ["Episode", "draw_episode", "fill_noise"]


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
        reference = random_reference(rng, settings.random_duration_s,
                                     settings.random_max_rest_s)
    has_noise = lab.position_noise_m > 0.0 or lab.pressure_noise_pa > 0.0
    fill_noise(rng, noise, has_noise)
    n_steps = round(reference.duration_s * settings.control_hz)
    return Episode(reference, params, lab, n_steps, has_noise)
