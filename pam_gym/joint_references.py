"""The references of ``PAM-Joint-v0``: the linear rig's trajectories mapped onto the joint angle.

A joint reference is a :class:`pam_gym.references.Reference` whose values are in rad
(and rad/s, rad/s^2, rad/s^3), evaluated by the same compiled kernel. It is made from a
contraction reference x_D(t) (m) by one linear map, :func:`angle_reference`::

    theta_D(t) = (x_D(t) - c) * g       (c in m, g in rad/m)

applied to its polynomial coefficients and sine amplitudes, so that its derivatives are
exact.

- The paper's five experiments (:data:`pam_gym.references.PAPER_REFERENCE_IDS`, the same
  ids) map with c = x0 = 15.88 mm and g = 1 / r: muscle 1's contraction
  x1 = x0 + r theta follows the paper's trajectory, and theta_D spans +-12.7 mm / r =
  +-0.635 rad at the default pulley (:func:`paper_joint_reference`).
- A random reference is drawn by :func:`pam_gym.references.random_reference` (the same
  generator, the same draws) and its workspace [2, 34] mm is mapped onto
  [-theta_max, +theta_max]: c = 18 mm, g = theta_max / 16 mm
  (:func:`random_joint_reference`). Mapped with 1 / r instead, the rig's workspace would
  reach -0.69 .. +0.91 rad and leave the joint's range (x0 / r = 0.794 rad).

Both maps use the NOMINAL joint of the env (its ``r``, ``x0``, ``theta_max``), so a
randomised pulley changes the plant, not the task.
"""

from __future__ import annotations

import numpy as np

from pam_gym.joint import JointParams
from pam_gym.references import (
    DEFAULT_MAX_REST_S,
    PAPER_REFERENCE_IDS,
    WORKSPACE_MAX_M,
    WORKSPACE_MIN_M,
    Reference,
    make_reference,
    random_reference,
)

__all__ = [
    "JOINT_REFERENCE_IDS",
    "angle_reference",
    "paper_joint_reference",
    "random_joint_reference",
]

#: The ids a joint env takes: the paper's five (mapped) and ``"random"``.
JOINT_REFERENCE_IDS: tuple[str, ...] = (*PAPER_REFERENCE_IDS, "random")

_RANDOM_CENTRE_M = 0.5 * (WORKSPACE_MIN_M + WORKSPACE_MAX_M)
_RANDOM_HALF_M = 0.5 * (WORKSPACE_MAX_M - WORKSPACE_MIN_M)


def angle_reference(ref: Reference, offset_m: float, rad_per_m: float,
                    name: str | None = None) -> Reference:
    """The reference ``theta_D = (x_D - offset_m) * rad_per_m``, rad (module docs).

    :param ref: a contraction reference, m. :param offset_m: c, m.
    :param rad_per_m: g, rad/m. :param name: the new name (default: ``ref.name``).
    """
    coefs = np.array(ref.coefs) * rad_per_m
    coefs[:, 0] -= offset_m * rad_per_m
    sines = np.array(ref.sines)
    if sines.shape[0]:
        sines[:, 0] *= rad_per_m
    return Reference(ref.name if name is None else name, ref.breaks, coefs, sines)


def paper_joint_reference(ref_id: str, joint: JointParams) -> Reference:
    """One of the paper's five experiments on the joint: theta_D = (x_D - x0) / r, rad.

    :param ref_id: an id of :data:`pam_gym.references.PAPER_REFERENCE_IDS`.
    :param joint: the env's nominal joint.
    :raises ValueError: an unknown id (the message lists the valid ones).
    """
    if ref_id not in PAPER_REFERENCE_IDS:
        raise ValueError(f"unknown reference {ref_id!r}; valid ids: "
                         + ", ".join(JOINT_REFERENCE_IDS)
                         + " (or a pam_gym.references.Reference in rad)")
    return angle_reference(make_reference(ref_id), joint.x0, 1.0 / joint.r)


def random_joint_reference(rng: np.random.Generator, joint: JointParams,
                           duration_s: float = 10.0,
                           max_rest_s: float = DEFAULT_MAX_REST_S) -> Reference:
    """A random training reference on the joint, rad (module docs).

    :param rng: the only source of randomness (the draws of
        :func:`pam_gym.references.random_reference`).
    :param joint: the env's nominal joint (its theta_max).
    :param duration_s: length, s. :param max_rest_s: longest rest of the ``moves`` kind, s.
    """
    ref = random_reference(rng, duration_s, max_rest_s)
    return angle_reference(ref, _RANDOM_CENTRE_M, joint.theta_max / _RANDOM_HALF_M)
