"""What a robustness study computes: a set of plants ("points"), each run by every
controller on every experiment.

Two kinds, two small classes on one base (:class:`Study`); a point is the only thing
they define differently (:meth:`Study.plant`):

- :class:`MonteCarloStudy` (build it with :func:`monte_carlo`): ``n`` plants drawn from
  :data:`STUDY_RANDOMIZATION` (a :class:`pam_gym.randomization.DomainRandomization`, the
  sampler ``randomize=True`` uses too). The SAME sample ``i`` is applied to every
  controller and experiment (a paired comparison), and each controller keeps its
  nominal tuning: the plant changes, the controller is not told (the SMC's model stays
  the nominal ``reconstructed`` plant). Every study also runs the nominal plant once
  (point :data:`pam_gym.eval.cases.NOMINAL_POINT` = -1), for reference; it is not part
  of the statistics.
- :class:`SweepStudy` (:func:`sweep`): one quantity of
  :data:`pam_gym.quantities.QUANTITIES` on a grid (``payload_kg=0.45:3.0:12`` = 12
  points from 0.45 to 3.0 kg), everything else nominal.

The Monte Carlo distribution (all uniform; nominal: the ``reconstructed`` plant in the
``lab`` rig; the robustness page of the documentation, ``docs/robustness.md``, discusses
the choices):

=========================  =============  ================  ==================================
quantity                   nominal        range             why
=========================  =============  ================  ==================================
``payload_kg``             0.45 kg        0.45 .. 1.35 kg   the rig's moving mass is the
                                                            lightest load; the same muscle
                                                            lifting up to 3x
``stiffness_n_per_mm``     9.5 N/mm       x0.8 .. x1.2      k is a fit of a DMSP-20 force map
                                                            scaled to this length, not a
                                                            measurement
``supply_kpa_gauge``       340 kPa        290 .. 390 kPa    a regulated shop supply drifts
                                                            +-50 kPa under load
``discharge_coefficient``  0.5898         x0.85 .. x1.15    a chosen value, not a
                                                            measurement; valve-to-valve
                                                            spread, wear
``temperature_k``          293.15 K       283 .. 308 K      10 .. 35 degC lab air
``position_noise_um``      3.5 um         x0.5 .. x2        calibrated indirectly (on the
                                                            paper's Table 4); wiring varies
``pressure_noise_pa``      300 Pa         x0.5 .. x2        "a few tenths of a kPa"
``damping_n_s_per_mm``     1.31 N s/mm    x0.5 .. x2        only its order of magnitude is
                                                            known
``friction_mm_s``          1.51 mm s      x0.5 .. x2        a chosen value, not a measurement
``valve_bandwidth_hz``     109 Hz         60 .. 150 Hz      109 Hz is the datasheet's
                                                            small-signal figure; full strokes
                                                            are slower, other valves faster
``position_quantum_um``    9.69 um        x0.5 .. x2        15- to 17-bit effective resolution
``pressure_quantum_pa``    47.7 Pa        x0.5 .. x2        the same
=========================  =============  ================  ==================================

"x" ranges are :class:`pam_gym.randomization.Relative`: factors on the nominal value. A
lab element that the nominal rig switches off (fidelity ``ideal``) stays off. A stiffer
plant (more damping or friction, less mass) takes more integration sub-steps and runs
slower.

Seeds. Sample ``i`` of a study with seed ``s`` draws its plant and lab from
``numpy.random.default_rng(numpy.random.SeedSequence([s, i]))``
(``DomainRandomization.sample``, the table's draw order) and seeds the env's sensor noise
with ``env.reset(seed=noise_seed)``, ``noise_seed`` the first 32-bit word of
``SeedSequence([s, i, 1]).generate_state(1)``. The nominal case and every sweep point use
``SeedSequence([s, 0, 2])`` for the noise: one noise realisation along a sweep, so the
curve shows the quantity, not the noise. :meth:`Study.plant` gives a point's plant, lab
and noise seed from the study's settings alone: sample ``i`` is the same plant whatever
``n``, so a 50-sample study grows into a 200-sample one (the fingerprint,
:meth:`Study.fingerprint`, leaves out ``n`` and the controllers and experiments).

Size. A study has at most :data:`MAX_POINTS` points. Its points are a ``range`` and its
cases a generator (:meth:`Study.cases`): a point's plant is made when its cases are
reached, so neither costs memory in proportion to the study's size.

Models. A controller that loads a trained model enters the fingerprint with the SHA-256
of each file it loads (:mod:`pam_gym.eval.model_digests`), so a model retrained at the
same path is a different study.

Training seeds. A policy family's shipped seed is a controller of its own, labelled
``ppo_rig@3`` (:func:`pam_gym.baselines.files.seed_label`): its cases build
``controllers.make("ppo_rig", model_path=<the seed's folder>)``
(:func:`pam_gym.eval.cases.registered_name`), and its model enters the fingerprint as
any other. :func:`expand_seeds` spells a family out into its shipped seeds, as
``pam-eval --controller ppo_rig`` does (the study CLI calls it); the report pools the
seeds of a family (:mod:`pam_gym.eval.robustness_report`).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from abc import ABC, abstractmethod
from collections.abc import Container, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from pam_gym.eval.cases import NOMINAL_POINT, Case, case_columns, registered_name
from pam_gym.eval.envs import env_of, quantities, resolve_lab
from pam_gym.eval.joint_runner import SET_POINT_GAIN, JointPlant
from pam_gym.eval.model_digests import model_digests
from pam_gym.eval.suite import validate
from pam_gym.joint_randomization import JointRandomization
from pam_gym.lab import LabConfig
from pam_gym.params import PAMParams
from pam_gym.quantities import QUANTITIES
from pam_gym.randomization import DomainRandomization, Relative
from pam_gym.registration import ENV_ID, JOINT_ENV_ID

__all__ = [
    "MAX_POINTS",
    "MonteCarloStudy",
    "STUDY_RANDOMIZATION",
    "Study",
    "SweepGrid",
    "SweepStudy",
    "expand_seeds",
    "monte_carlo",
    "parse_sweep",
    "sweep",
]

STUDY_RANDOMIZATION = DomainRandomization(
    payload_kg=(0.45, 1.35),
    stiffness_n_per_mm=Relative(0.8, 1.2),
    supply_kpa_gauge=(290.0, 390.0),
    discharge_coefficient=Relative(0.85, 1.15),
    temperature_k=(283.0, 308.0),
    position_noise_um=Relative(0.5, 2.0),
    pressure_noise_pa=Relative(0.5, 2.0),
    damping_n_s_per_mm=Relative(0.5, 2.0),
    friction_mm_s=Relative(0.5, 2.0),
    valve_bandwidth_hz=(60.0, 150.0),
    position_quantum_um=Relative(0.5, 2.0),
    pressure_quantum_pa=Relative(0.5, 2.0),
)
"""The Monte Carlo study's distribution (module table)."""

_FORMAT_VERSION = 2  # of study.json / cases.jsonl; part of the fingerprint

MAX_POINTS = 100_000
"""The most points a study may have (Monte Carlo samples, or sweep grid values): at
about 0.3 s per case and 5 experiments, 10^5 points are weeks of one core per
controller, and the cases' file ``cases.jsonl`` then holds about 0.5 GB per controller.
More is refused rather than started."""


def _numbers(fields: Mapping[str, Any]) -> dict[str, Any]:
    """A plant's fields as JSON numbers (a JointPlant's nested joint and muscles as
    objects of their own; no task: null)."""
    return {k: _numbers(v) if isinstance(v, Mapping) else None if v is None else float(v)
            for k, v in fields.items()}


def _noise_seed(*entropy: int) -> int:
    return int(np.random.SeedSequence(list(entropy)).generate_state(1)[0])


@dataclass(frozen=True, kw_only=True)
class Study(ABC):
    """What a study computes: its points (plants), controllers and experiments.

    :param controllers: controller names
    :param experiments: experiment ids
    :param seed: study seed
    :param params: nominal plant
    :param lab: nominal rig
    :param fidelity: label of the rig (``lab``, ``ideal`` or ``custom``)
    :param control_hz: control rate, Hz
    :param controller_overrides: controller name -> overrides for ``controllers.make``
    """

    kind: ClassVar[str]
    """The study's kind in ``study.json``."""

    controllers: tuple[str, ...]
    experiments: tuple[str, ...]
    seed: int
    params: PAMParams
    lab: LabConfig
    fidelity: str
    control_hz: float
    controller_overrides: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)

    models: Mapping[str, Mapping[str, Any]] = field(init=False, repr=False, compare=False)
    """Digests of the model files the controllers load
    (:func:`pam_gym.eval.model_digests.model_digests`), computed when the study is made."""

    def __post_init__(self) -> None:
        object.__setattr__(self, "models", model_digests(self.controllers,
                                                         self.controller_overrides))

    @property
    @abstractmethod
    def points(self) -> range:
        """Point indices in run order (a ``range``: no list of the points is held)."""

    @abstractmethod
    def plant(self, point: int) -> tuple[PAMParams, LabConfig, int]:
        """(plant, lab, noise seed) of a point (module docs, "Seeds")."""

    @property
    @abstractmethod
    def point_name(self) -> str:
        """What a point is: ``sample``, or the swept quantity's name."""

    @abstractmethod
    def point_label(self, point: int) -> str:
        """A point in a legend: ``#3`` (a sample), or the swept value (``0.9``)."""

    @property
    @abstractmethod
    def title(self) -> str:
        """The study's title in its report."""

    @abstractmethod
    def _definition(self) -> dict[str, Any]:
        """The settings that define the points (JSON-able)."""

    @abstractmethod
    def _what(self) -> str:
        """The first part of :meth:`describe`."""

    @property
    def env(self) -> str:
        """The env its cases run on: PAM-Joint-v0 for a study of a
        :class:`~pam_gym.eval.joint_runner.JointPlant`, else PAM-Track-v0."""
        return env_of(self.params)

    @property
    def case_columns(self) -> tuple[str, ...]:
        """The columns of its cases' rows (:func:`pam_gym.eval.cases.case_columns`)."""
        return case_columns(self.env)

    @property
    def n_cases(self) -> int:
        """How many cases the study has (points x experiments x controllers)."""
        return len(self.points) * len(self.experiments) * len(self.controllers)

    def has_case(self, key: tuple[str, str, int]) -> bool:
        """Whether ``(controller, experiment, point)`` is one of the study's cases (O(1))."""
        ctrl, exp, point = key
        return ctrl in self.controllers and exp in self.experiments and point in self.points

    def cases(self, skip: Container[tuple[str, str, int]] = ()) -> Iterator[Case]:
        """Every case, ordered point by point (a partial study holds whole, paired points).

        A generator: each point's plant is made when its cases are reached, so a study
        of many points costs memory for the cases in flight only.

        :param skip: keys ``(controller, experiment, point)`` to leave out (the finished
            ones); a point with every case left out is passed without making its plant
        """
        overrides = {c: tuple(sorted(dict(self.controller_overrides.get(c, {})).items()))
                     for c in self.controllers}
        for point in self.points:
            keys = [(c, e, point) for e in self.experiments for c in self.controllers
                    if (c, e, point) not in skip]
            if not keys:
                continue
            params, lab, noise = self.plant(point)
            for ctrl, exp, _ in keys:
                yield Case(ctrl, exp, point, params, lab, noise, self.control_hz,
                           overrides[ctrl])

    def case(self, key: tuple[str, str, int]) -> Case:
        """The case ``(controller, experiment, point)``, as :meth:`cases` makes it.

        :raises KeyError: not a case of this study
        """
        if not self.has_case(key):
            raise KeyError(key)
        ctrl, exp, point = key
        params, lab, noise = self.plant(point)
        ov = tuple(sorted(dict(self.controller_overrides.get(ctrl, {})).items()))
        return Case(ctrl, exp, point, params, lab, noise, self.control_hz, ov)

    def settings(self) -> dict[str, Any]:
        """What defines the cases (JSON-able); the fingerprint hashes it.

        ``models`` (only when a controller loads a model): the digests of
        :attr:`models`, so that a model replaced at the same path is a different study."""
        models = {"models": {c: dict(d) for c, d in sorted(self.models.items())}
                  } if self.models else {}
        joint = {"env": JOINT_ENV_ID} if self.env == JOINT_ENV_ID else {}
        return {
            "format": _FORMAT_VERSION,
            "kind": self.kind,
            "seed": self.seed,
            **joint,
            "params": _numbers(dataclasses.asdict(self.params)),
            "lab": {k: float(v) for k, v in dataclasses.asdict(self.lab).items()},
            "control_hz": float(self.control_hz),
            "controller_overrides": {c: {k: repr(v) for k, v in sorted(dict(o).items())}
                                     for c, o in sorted(self.controller_overrides.items())},
            **models,
            **self._definition(),
        }

    def fingerprint(self) -> str:
        """16 hex digits of the SHA-256 of :meth:`settings`."""
        text = json.dumps(self.settings(), sort_keys=True, allow_nan=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def describe(self) -> str:
        """One line: what the study is."""
        return (f"{self._what()}; {', '.join(self.controllers)} on "
                f"{', '.join(self.experiments)}; {self.fidelity} rig, seed {self.seed}")


@dataclass(frozen=True, kw_only=True)
class MonteCarloStudy(Study):
    """``n`` plants drawn from ``distribution``, plus the nominal one (module docs).

    :param n: number of samples
    :param distribution: what sample ``i`` draws from
    """

    kind: ClassVar[str] = "monte_carlo"
    n: int
    distribution: DomainRandomization | JointRandomization

    @property
    def points(self) -> range:
        """The nominal plant first (:data:`pam_gym.eval.cases.NOMINAL_POINT` = -1), then
        samples 0 .. n-1."""
        return range(NOMINAL_POINT, self.n)

    def plant(self, point: int) -> tuple[PAMParams, LabConfig, int]:
        if point == NOMINAL_POINT:
            return self.params, self.lab, _noise_seed(self.seed, 0, 2)
        if point < 0:
            raise ValueError(f"sample index {point} must be >= 0 (or {NOMINAL_POINT}: the "
                             "nominal plant)")
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, point]))
        if isinstance(self.params, JointPlant):  # the task stays the nominal joint's
            joint, lab = self.distribution.sample(rng, self.params.joint, self.lab)
            params = self.params.replace(joint=joint, task=self.params.reference_joint)
        else:
            params, lab = self.distribution.sample(rng, self.params, self.lab)
        return params, lab, _noise_seed(self.seed, point, 1)

    @property
    def point_name(self) -> str:
        return "sample"

    def point_label(self, point: int) -> str:
        return "nominal" if point == NOMINAL_POINT else f"#{point}"

    @property
    def title(self) -> str:
        return "Robustness study"

    def _definition(self) -> dict[str, Any]:
        def encode(r: Any) -> Any:
            if isinstance(r, Relative):
                return {"relative": [r.low, r.high]}
            return None if r is None else list(r)

        return {"distribution": {k: encode(r) for k, r in distribution_ranges(
            self.distribution).items()}}

    def _what(self) -> str:
        return f"Monte Carlo, {self.n} sampled plants + nominal"


def distribution_ranges(distribution: DomainRandomization | JointRandomization
                        ) -> dict[str, Any]:
    """A study's distribution as name -> range (None: not varied): a
    DomainRandomization's ``ranges()``, or a JointRandomization's four joint ranges and
    its muscles' that the joint has (``muscle.supply_kpa_gauge``, ...; not the payload,
    the spring or the position sensor)."""
    if isinstance(distribution, DomainRandomization):
        return distribution.ranges()
    out: dict[str, Any] = {f.name: getattr(distribution, f.name)
                           for f in dataclasses.fields(distribution) if f.name != "muscle"}
    if distribution.muscle is not None:  # what the joint has of the muscles' quantities
        out.update({f"muscle.{k}": r for k, r in distribution.muscle.ranges().items()
                    if k in quantities(JOINT_ENV_ID)})
    return out


@dataclass(frozen=True)
class SweepGrid:
    """A one-quantity grid: ``n`` points from ``low`` to ``high``, the values of
    ``numpy.linspace(low, high, n)`` (:meth:`value` computes one without the others).

    :param name: a key of :data:`pam_gym.quantities.QUANTITIES`
    :param low: first value, in the quantity's unit
    :param high: last value
    :param n: number of points (>= 2)
    """

    name: str
    low: float
    high: float
    n: int

    @property
    def values(self) -> list[float]:
        """The grid, in the quantity's unit (a list of ``n`` values: for a long grid,
        prefer :meth:`value`)."""
        return [self.value(i) for i in range(self.n)]

    def value(self, i: int) -> float:
        """Grid value ``i`` (0 .. n-1), bit for bit ``numpy.linspace``'s: ``low + i *
        step`` with ``step = (high - low) / (n - 1)``, and ``high`` itself last."""
        if not 0 <= i < self.n:
            raise IndexError(f"grid index {i} outside 0 .. {self.n - 1}")
        if i == self.n - 1:
            return float(self.high)
        delta = float(self.high) - float(self.low)
        step = delta / (self.n - 1)
        if step == 0.0:  # a subnormal delta, as numpy handles it
            return float(i) / (self.n - 1) * delta + float(self.low)
        return float(i) * step + float(self.low)

    def __str__(self) -> str:
        return f"{self.name}={self.low:g}:{self.high:g}:{self.n}"


@dataclass(frozen=True, kw_only=True)
class SweepStudy(Study):
    """One quantity on a grid, everything else nominal (module docs).

    :param grid: the quantity and its values
    """

    kind: ClassVar[str] = "sweep"
    grid: SweepGrid

    @property
    def points(self) -> range:
        """Grid indices 0 .. n-1."""
        return range(self.grid.n)

    def plant(self, point: int) -> tuple[PAMParams, LabConfig, int]:
        params, lab = quantities(self.env)[self.grid.name].apply(self.params, self.lab,
                                                                 self.grid.value(point))
        return params, lab, _noise_seed(self.seed, 0, 2)

    @property
    def point_name(self) -> str:
        return self.grid.name

    def point_label(self, point: int) -> str:
        return f"{self.grid.value(point):.4g}"

    @property
    def title(self) -> str:
        return f"Sweep of {self.grid.name}"

    def _definition(self) -> dict[str, Any]:
        g = self.grid
        return {"sweep": {"name": g.name, "low": float(g.low), "high": float(g.high),
                          "n": int(g.n)}}

    def _what(self) -> str:
        return f"sweep {self.grid}"


def parse_sweep(text: str, env: str = ENV_ID) -> SweepGrid:
    """``"NAME=LO:HI:N"`` -> :class:`SweepGrid`.

    :param env: whose quantities NAME is one of (:func:`pam_gym.eval.envs.quantities`:
        the rig's, or the joint's ``m``, ``r``, ``co_contraction_pa``, ...)
    :raises ValueError: malformed text, an unknown name (the valid ones are listed),
        N < 2 or above :data:`MAX_POINTS`, LO >= HI or non-finite bounds
    """
    example = ("e.g. payload_kg=0.45:3.0:12" if env == ENV_ID else "e.g. m=0.1:0.6:6")
    name, sep, grid = str(text).partition("=")
    parts = grid.split(":")
    if not sep or len(parts) != 3:
        raise ValueError(f"--sweep {text!r} must read NAME=LO:HI:N, {example}")
    name = name.strip()
    _check_name(name, env)
    try:
        low, high = float(parts[0]), float(parts[1])
        n = int(parts[2])
    except ValueError:
        raise ValueError(f"--sweep {text!r}: LO and HI must be numbers and N an integer, "
                         f"{example}") from None
    grid = SweepGrid(name, low, high, n)
    _check_grid(grid, text)
    return grid


def _check_name(name: str, env: str = ENV_ID) -> None:
    names = quantities(env)
    if name not in names:
        raise ValueError(f"unknown sweep quantity {name!r}" + ("" if env == ENV_ID else
                         f" on {env}") + f"; valid: {', '.join(names)}")


def _check_grid(g: SweepGrid, text: str) -> None:
    n, low, high = g.n, g.low, g.high
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
        raise ValueError(f"--sweep {text!r}: N = {n!r} must be an integer (the number of "
                         "points)")
    if n < 2:
        raise ValueError(f"--sweep {text!r}: N = {n} must be >= 2 (the number of points)")
    if n > MAX_POINTS:
        raise ValueError(f"--sweep {text!r}: N = {n} is above the cap of {MAX_POINTS} points "
                         f"(pam_gym.eval.studies.MAX_POINTS); sweep at most {MAX_POINTS}")
    if not (math.isfinite(low) and math.isfinite(high)):
        raise ValueError(f"--sweep {text!r}: LO and HI must be finite")
    if not low < high:
        raise ValueError(f"--sweep {text!r}: LO = {low:g} must be below HI = {high:g}")


def expand_seeds(names: Sequence[str], overrides: Mapping[str, Mapping[str, Any]]
                 | None = None) -> tuple[list[str], dict[str, dict[str, Any]]]:
    """The controller names with each policy family's shipped seeds spelled out, as
    pam-eval's ``--controller`` reads them.

    A family (:data:`pam_gym.baselines.families.FAMILIES`) that ships seed folders
    (:func:`pam_gym.baselines.files.shipped_seeds`) and has no ``model_path`` override
    becomes one label per seed, ``ppo_rig@0`` ... ``ppo_rig@4`` (each case loads its
    seed's shipped folder, :func:`seed_folder`); every other name (a classical
    controller, a family that ships one agent, a family given a ``model_path``, a seed
    label ``ppo@3``) stays as it is.

    :param names: controller names. :param overrides: name -> ``controllers.make``
        overrides (a family's other overrides go to each of its seeds).
    :return: ``(labels, overrides by label)``.
    """
    from pam_gym.baselines.families import FAMILIES
    from pam_gym.baselines.files import seed_label, shipped_seeds

    overrides = {k: dict(v) for k, v in (overrides or {}).items()}
    labels: list[str] = []
    out: dict[str, dict[str, Any]] = {}
    for name in names:
        seeds = (shipped_seeds(name) if name in FAMILIES
                 and "model_path" not in overrides.get(name, {}) else [])
        if not seeds:
            labels.append(name)
            if name in overrides:
                out[name] = overrides[name]
            continue
        for s in seeds:
            label = seed_label(name, s)
            labels.append(label)
            if overrides.get(name):
                out[label] = dict(overrides[name])
    return labels, out


def seed_folder(label: str) -> Any:
    """The shipped folder of a policy family's seed label: ``ppo_rig@3`` ->
    ``baselines/policies/ppo_rig/seed_3/`` (a ``pathlib.Path``).

    :raises ValueError: not a seed label, or a seed that is not shipped (the message
        lists the shipped ones).
    """
    from pam_gym.baselines.files import shipped_seed_folder

    fam = registered_name(label)
    if fam == label:
        raise ValueError(f"{label!r} is not a policy family's seed label (e.g. ppo_rig@3)")
    return shipped_seed_folder(fam, int(label.partition("@")[2]))


def _check_seeds(labels: Sequence[str], overrides: Mapping[str, Mapping[str, Any]]) -> None:
    """Every seed label (``ppo_rig@3``) names a shipped seed and has no ``model_path``.

    :raises ValueError: a seed that is not shipped (the message lists the shipped ones),
        or a seed label given a model (it loads its shipped folder; a ``model_path``
        applies to the family).
    """
    for label in labels:
        fam = registered_name(label)
        if fam == label:
            continue
        seed_folder(label)
        if "model_path" in overrides.get(label, {}):
            raise ValueError(f"{label!r} names a shipped seed, which loads its own "
                             f"folder; a model (--model) applies to the family {fam!r}")


def _common(controllers, experiments, fidelity, params, control_hz, seed,
            overrides, env=ENV_ID) -> dict[str, Any]:
    """The validated fields every study has, as :class:`Study` keywords."""
    ctrl_list = [controllers] if isinstance(controllers, str) else list(controllers)
    if any(not isinstance(c, str) for c in ctrl_list):
        raise ValueError("a study's controllers must be registered names (each case is "
                         "rebuilt by name in its worker); register a factory with "
                         "controllers.register")
    exp_list = [] if experiments is None else (
        [experiments] if isinstance(experiments, str) else list(experiments))
    for what, names in (("controller", ctrl_list), ("experiment", exp_list)):
        twice = [n for i, n in enumerate(names) if n in names[:i]]
        if twice:  # its cases would be counted twice, and the study never complete
            raise ValueError(f"{what} {twice[0]!r} given twice to the study; list each "
                             f"{what} once")
    names = list(dict.fromkeys(registered_name(c) for c in ctrl_list))
    _, exps, plant = validate(names, experiments, 1, fidelity, params, control_hz, env)
    ctrls = ctrl_list
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"study seed = {seed!r} must be an integer >= 0")
    unknown = sorted(set(overrides or {}) - set(ctrls))
    if unknown:
        raise ValueError(f"controller overrides for {', '.join(unknown)}, which the study "
                         f"does not run ({', '.join(ctrls)})")
    _check_seeds(ctrls, overrides or {})
    return {"controllers": tuple(ctrls), "experiments": tuple(e.id for e in exps),
            "seed": int(seed), "params": plant, "lab": resolve_lab(env, fidelity),
            "fidelity": fidelity if isinstance(fidelity, str) else "custom",
            "control_hz": float(control_hz),
            "controller_overrides": {k: dict(v) for k, v in (overrides or {}).items()}}


def monte_carlo(
    controllers: Sequence[str] | str,
    n: int,
    *,
    experiments: Sequence[str] | None = None,
    seed: int = 0,
    distribution: DomainRandomization | None = None,
    fidelity: str | LabConfig = "lab",
    params: str | Mapping[str, float] | PAMParams | None = None,
    control_hz: float = 1000.0,
    controller_overrides: Mapping[str, Mapping[str, Any]] | None = None,
    env: str = ENV_ID,
) -> MonteCarloStudy:
    """A Monte Carlo study of ``n`` sampled plants (module docs).

    :param controllers: registered controller names
    :param n: number of samples (>= 1)
    :param experiments: experiment ids; None: all five
    :param seed: study seed (>= 0)
    :param distribution: default :data:`STUDY_RANDOMIZATION`; lab elements the nominal
        rig switches off (0, or an infinite bandwidth) are not randomised
    :param fidelity: nominal rig: ``"lab"``, ``"ideal"`` or a LabConfig
    :param params: nominal plant (preset, overrides or PAMParams; None ``reconstructed``)
    :param control_hz: control rate, Hz
    :param controller_overrides: name -> keyword overrides for ``controllers.make``
    :param env: ``PAM-Track-v0`` (default) or ``PAM-Joint-v0``: on the joint the plants
        are drawn by :class:`pam_gym.joint_randomization.JointRandomization` (default:
        its documented ranges, those of ``randomize=True``) around the nominal
        JointPlant, and each case's references stay mapped with the nominal joint
    :raises ValueError: bad arguments, or a distribution that reaches an impossible plant
    """
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"the number of samples (--robustness) = {n!r} must be an "
                         "integer >= 1")
    if n > MAX_POINTS:
        raise ValueError(f"the number of samples (--robustness) = {n} is above the cap of "
                         f"{MAX_POINTS} (pam_gym.eval.studies.MAX_POINTS); draw at most "
                         f"{MAX_POINTS}")
    common = _common(controllers, experiments, fidelity, params, control_hz, seed,
                     controller_overrides, env)
    if env == JOINT_ENV_ID:
        jr = JointRandomization() if distribution is None else distribution
        if not isinstance(jr, JointRandomization):
            raise ValueError(f"distribution = {jr!r}: a study of {JOINT_ENV_ID} draws from a "
                             "pam_gym.joint_randomization.JointRandomization")
        plant = common["params"]
        jr.check(plant.joint, plant.co_contraction_pa)
        return MonteCarloStudy(n=int(n), distribution=jr, **common)
    lab = common["lab"]
    dist = STUDY_RANDOMIZATION if distribution is None else distribution
    off = [q.name for q in QUANTITIES.values()
           if q.target == "lab" and getattr(lab, q.field) in (0.0, math.inf)]
    dist = dist.replace(**dict.fromkeys(off))
    dist.check(common["params"])
    return MonteCarloStudy(n=int(n), distribution=dist, **common)


def sweep(
    controllers: Sequence[str] | str,
    grid: str | SweepGrid,
    *,
    experiments: Sequence[str] | None = None,
    seed: int = 0,
    fidelity: str | LabConfig = "lab",
    params: str | Mapping[str, float] | PAMParams | None = None,
    control_hz: float = 1000.0,
    controller_overrides: Mapping[str, Mapping[str, Any]] | None = None,
    env: str = ENV_ID,
) -> SweepStudy:
    """A one-quantity sweep, everything else nominal (module docs).

    :param grid: ``"NAME=LO:HI:N"`` or a :class:`SweepGrid`; NAME a key of
        :data:`pam_gym.quantities.QUANTITIES` (on the joint of
        :data:`pam_gym.eval.joint_quantities.JOINT_QUANTITIES`), LO and HI in its unit;
        at most :data:`MAX_POINTS` points
    :param env: ``PAM-Track-v0`` (default) or ``PAM-Joint-v0`` (every point keeps the
        nominal joint's task: :mod:`pam_gym.eval.joint_quantities`)
    :raises ValueError: bad arguments, or a grid end that is not a valid plant or rig.
        The ends decide for the whole grid: the plant's and the rig's limits are
        monotone in each quantity (each is a bound on one quantity, or, for the
        workspace, grows with the supply pressure and falls with the stiffness), so the
        values one quantity may take form an interval, as
        ``DomainRandomization.check`` relies on too.
    """
    g = parse_sweep(grid, env) if isinstance(grid, str) else grid
    _check_name(g.name, env)
    _check_grid(g, str(g))
    common = _common(controllers, experiments, fidelity, params, control_hz, seed,
                     controller_overrides, env)
    if g.name == "co_contraction_pa":
        fixed = [c for c, o in common["controller_overrides"].items() if SET_POINT_GAIN in o]
        if fixed:
            raise ValueError(f"--sweep {g}: the sweep sets each controller's "
                             f"{SET_POINT_GAIN}, which {fixed[0]!r} is given too; drop that "
                             "gain or sweep something else")
    for v in (g.low, g.high):
        try:
            quantities(env)[g.name].apply(common["params"], common["lab"], v)
        except ValueError as err:
            raise ValueError(f"--sweep {g}: {g.name} = {v:g} is not possible: "
                             f"{' '.join(str(err).split())}") from None
    return SweepStudy(grid=g, **common)
