"""The antagonistic joint's parameters and statics (PAM-Joint-v0; docs/joint.md).

Two muscles of one :class:`pam_gym.params.PAMParams` preset (``reconstructed`` by
default), without the linear rig's payload M and spring k, pull on a cable over a pulley
of radius ``r`` on a revolute joint: contractions x1 = x0 + r theta, x2 = x0 - r theta.
The link is a point mass ``m`` at ``l`` in a vertical plane (theta = 0 hanging down),
J = m l^2 + J_add. :class:`JointParams` holds these, validated once at construction; the
compiled physics reads :meth:`JointParams.as_array` (positions in
:mod:`pam_gym._joint_index`) and lives in :mod:`pam_gym.joint_dynamics`.

Statics: :func:`holding_pressures` gives the two gauge pressures that hold an angle at
rest for a given pressure sum (the co-contraction).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from pam_gym._joint_index import (
    GRAVITY,
    INERTIA,
    JOINT_DAMPING,
    LINK_LENGTH,
    LINK_MASS,
    N_JOINT,
    R_PULLEY,
    THETA_MAX,
    X_OFFSET,
    X_WORKSPACE,
)
from pam_gym.joint_dynamics import contractions, gravity_torque
from pam_gym.muscle import force_area
from pam_gym.params import PAMParams, _workspace_max, preset
from pam_gym.references import PAPER_AMPLITUDE_M, PAPER_OFFSET_M

__all__ = [
    "GRAVITY_M_S2",
    "CO_CONTRACTION_PA",
    "JointParams",
    "JOINT_FIELDS",
    "resolve_joint_params",
    "holding_pressures",
]

#: Standard gravity, m/s^2 (the link's weight m g).
GRAVITY_M_S2 = 9.80665

#: The default co-contraction: the sum of both muscles' GAUGE pressures, Pa, at which
#: PAM-Joint-v0 starts an episode at rest (:func:`holding_pressures`) and the holding
#: table of docs/joint.md is computed.
CO_CONTRACTION_PA = 200e3

_R_DEFAULT_M = 20e-3
#: The paper's references mapped onto the joint, theta_D = (x_D - x0) / r, reach
#: +-12.7 mm / r = +-0.635 rad.
_THETA_MAX_DEFAULT = PAPER_AMPLITUDE_M / _R_DEFAULT_M

# Grid of angles over [0, theta_max] on which the weight must be holdable.
_HOLD_CHECK_POINTS = 201


def _doc(text: str, default: Any) -> Any:
    return field(default=default, metadata={"doc": text})


@dataclass(frozen=True)
class JointParams:
    """The antagonistic joint (docs/joint.md): pulley, link, and the muscles' preset.

    Validated at construction: a value of the wrong type, non-finite or out of range, a
    contraction range x0 +- r theta_max outside [0, workspace at supply], or a weight
    the pair cannot hold at some angle within +-theta_max raises ``ValueError`` naming
    the value, the constraint and the fix.
    """

    r: float = _doc("pulley radius, m (x1,2 = x0 +- r theta)", _R_DEFAULT_M)
    m: float = _doc("point mass of the link, kg (J = m l^2 + J_add; weight m g l sin theta)",
                    0.3)
    l: float = _doc("distance of the link's mass from the joint axis, m", 0.15)  # noqa: E741
    b_j: float = _doc("viscous damping of the joint, N m s/rad", 0.01)
    J_add: float = _doc("inertia of pulley and link besides the point mass, kg m^2", 1e-4)
    x0: float = _doc("both muscles' contraction at theta = 0, m (the paper's offset)",
                     PAPER_OFFSET_M)
    theta_max: float = _doc(
        "angle range the joint must hold, rad: x0 +- r theta_max within the workspace "
        "(the paper's references mapped onto the joint reach +-12.7 mm / r)",
        _THETA_MAX_DEFAULT)
    muscle: PAMParams = field(
        default_factory=lambda: preset("reconstructed"),
        metadata={"doc": "both muscles' parameters (a PAMParams or a preset name); their "
                         "payload M and spring k are not used by the joint"})

    def __post_init__(self) -> None:
        if isinstance(self.muscle, str):
            object.__setattr__(self, "muscle", preset(self.muscle))
        _validate(self)

    @property
    def J(self) -> float:  # noqa: N802 (the paper's symbol)
        """Joint inertia J = m l^2 + J_add, kg m^2."""
        return self.m * self.l**2 + self.J_add

    @property
    def workspace_m(self) -> float:
        """Each muscle's workspace at supply pressure, m: the contraction its preset holds
        at supply against the linear rig's spring (37.8 mm for ``reconstructed``); the
        joint ends an episode when a contraction leaves [0, workspace_m]."""
        return _workspace_max(self.muscle)

    @property
    def contraction_range_m(self) -> tuple[float, float]:
        """Lowest and highest contraction over theta in [-theta_max, theta_max], m."""
        return self.x0 - self.r * self.theta_max, self.x0 + self.r * self.theta_max

    def as_array(self) -> np.ndarray:
        """Pack the joint for the compiled physics (positions of :mod:`pam_gym._joint_index`)."""
        q = np.empty(N_JOINT)
        q[R_PULLEY] = self.r
        q[LINK_MASS] = self.m
        q[LINK_LENGTH] = self.l
        q[JOINT_DAMPING] = self.b_j
        q[INERTIA] = self.J
        q[X_OFFSET] = self.x0
        q[X_WORKSPACE] = self.workspace_m
        q[GRAVITY] = GRAVITY_M_S2
        q[THETA_MAX] = self.theta_max
        q.setflags(write=False)
        return q

    def replace(self, **overrides: Any) -> JointParams:
        """A copy with some fields changed (validated); unknown names are refused."""
        return resolve_joint_params(self, overrides)

    def describe(self) -> dict[str, str]:
        """Field name -> documented meaning and unit."""
        return {f.name: f.metadata["doc"] for f in dataclasses.fields(self)}


#: The joint's own fields (the muscle's are :class:`pam_gym.params.PAMParams`'s).
JOINT_FIELDS: tuple[str, ...] = tuple(f.name for f in dataclasses.fields(JointParams))
_NUMBER_FIELDS = JOINT_FIELDS[:-1]
# Lower bound of each number and whether it is strict.
_BOUNDS = {"r": (0.0, True), "m": (0.0, False), "l": (0.0, True), "b_j": (0.0, False),
           "J_add": (0.0, True), "x0": (0.0, False), "theta_max": (0.0, True)}


def _validate(j: JointParams) -> None:
    doc = j.describe()
    for name in _NUMBER_FIELDS:
        value = getattr(j, name)
        if isinstance(value, bool) or not isinstance(value, (int, float, np.integer,
                                                              np.floating)):
            raise ValueError(f"joint parameter {name} = {value!r} must be a real number "
                             f"({doc[name]})")
        low, strict = _BOUNDS[name]
        if not math.isfinite(value) or value < low or (strict and value == low):
            relation = ">" if strict else ">="
            raise ValueError(f"joint parameter {name} = {value!r} must be finite and "
                             f"{relation} {low:g} ({doc[name]}); pass e.g. "
                             f"{name}={getattr(JointParams, name)!r}")
    if not isinstance(j.muscle, PAMParams):
        raise ValueError(f"joint parameter muscle = {j.muscle!r} must be a "
                         "pam_gym.PAMParams or a preset name, e.g. 'reconstructed'")
    lo, hi = j.contraction_range_m
    ws = j.workspace_m
    if lo < 0.0 or hi > ws:
        half = j.r * j.theta_max
        if 2.0 * half > ws:
            fix = (f"lower r or theta_max: r theta_max = {half * 1e3:.4g} mm must be at most "
                   f"half the workspace, {ws * 5e2:.4g} mm")
        else:
            fix = (f"move x0 into [{half * 1e3:.4g}, {(ws - half) * 1e3:.4g}] mm, or lower r "
                   "or theta_max")
        raise ValueError(
            f"the joint's contraction range x0 +- r theta_max = [{lo * 1e3:.4g}, "
            f"{hi * 1e3:.4g}] mm (x0 = {j.x0 * 1e3:.4g} mm, r = {j.r * 1e3:.4g} mm, "
            f"theta_max = {j.theta_max:.4g} rad) must lie within [0, {ws * 1e3:.4g}] mm, "
            f"each muscle's workspace at supply pressure; {fix}"
        )
    q = j.as_array()
    p = j.muscle.as_array()
    supply = j.muscle.Ps - j.muscle.Patm
    for theta in np.linspace(0.0, j.theta_max, _HOLD_CHECK_POINTS):
        # At +theta muscle 1 holds the weight alone at full supply (muscle 2 vented);
        # by symmetry that covers -theta.
        x1, _ = contractions(theta, q)
        most = j.r * supply * force_area(x1, p)
        weight = gravity_torque(theta, q)
        if weight > most:
            raise ValueError(
                f"the pair cannot hold the link at theta = {theta:.4g} rad: its weight "
                f"m g l sin(theta) = {weight:.4g} N m exceeds the most one muscle at "
                f"supply pressure pulls, r Pg A(x) = {most:.4g} N m; lower the link's mass "
                "m or length l, raise r or the supply, or lower theta_max"
            )


def resolve_joint_params(
    params: JointParams | Mapping[str, Any] | None = None,
    overrides: Mapping[str, Any] | None = None,
) -> JointParams:
    """Turn what a user passed into a validated :class:`JointParams`.

    :param params: a ``JointParams``, a mapping of field overrides on top of the
        defaults, or None (the defaults).
    :param overrides: further field overrides on top, SI units (``muscle``: a
        ``PAMParams`` or a preset name).
    :raises ValueError: an unknown field (the message lists the valid ones) or an
        impossible value.
    """
    if params is None:
        base, extra = JointParams(), {}
    elif isinstance(params, JointParams):
        base, extra = params, {}
    elif isinstance(params, Mapping):
        base, extra = JointParams(), dict(params)
    else:
        raise ValueError(f"joint params = {params!r} must be a pam_gym.joint.JointParams, a "
                         "dict of field overrides or None")
    extra.update(overrides or {})
    unknown = sorted(set(extra) - set(JOINT_FIELDS))
    if unknown:
        raise ValueError(f"unknown joint parameter(s) {', '.join(map(str, unknown))}; valid "
                         "names: " + ", ".join(JOINT_FIELDS))
    return dataclasses.replace(base, **extra) if extra else base


def holding_pressures(joint: JointParams, theta: float,
                      pressure_sum_pa: float) -> tuple[float, float]:
    """Gauge pressures (Pg1, Pg2), Pa, that hold ``theta`` at rest with Pg1 + Pg2 fixed.

    At rest the tensions are Pg_i A(x_i) (eqs 3, 4), and the joint holds when
    ``r (Pg1 A(x1) - Pg2 A(x2)) = m g l sin(theta)``; with ``Pg1 + Pg2 = S``::

        Pg1 = (m g l sin(theta) / r + S A(x2)) / (A(x1) + A(x2)),   Pg2 = S - Pg1

    :param joint: the joint. :param theta: joint angle, rad.
    :param pressure_sum_pa: co-contraction S, the sum of both GAUGE pressures, Pa.
    :raises ValueError: theta outside +-theta_max, or a pressure the valves cannot reach
        (below atmosphere or above supply).
    """
    if not (isinstance(theta, (int, float, np.floating)) and abs(theta) <= joint.theta_max):
        raise ValueError(f"theta = {theta!r} rad must lie within +-theta_max = "
                         f"+-{joint.theta_max:.4g} rad; pass an angle the joint can hold")
    q = joint.as_array()
    p = joint.muscle.as_array()
    x1, x2 = contractions(theta, q)
    a1, a2 = force_area(x1, p), force_area(x2, p)
    pg1 = (gravity_torque(theta, q) / joint.r + pressure_sum_pa * a2) / (a1 + a2)
    pg2 = pressure_sum_pa - pg1
    supply = joint.muscle.Ps - joint.muscle.Patm
    if not (0.0 <= pg1 <= supply and 0.0 <= pg2 <= supply):
        raise ValueError(
            f"holding theta = {theta:.4g} rad at a pressure sum of {pressure_sum_pa / 1e3:.4g} "
            f"kPa gauge needs Pg1 = {pg1 / 1e3:.4g} kPa and Pg2 = {pg2 / 1e3:.4g} kPa, "
            f"outside [0, {supply / 1e3:.4g}] kPa gauge (atmosphere to supply); choose a sum "
            "nearer the middle of [0, 2 x supply]"
        )
    return pg1, pg2
