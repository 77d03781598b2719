"""What ``pam-tune`` minimises: the training set and the cost of a controller on it.

The same objective for every controller, in mm (docs/tuning.md, "The objective").

**The training set** (:func:`training_set`): ``references`` random references of the
training family (:func:`pam_gym.references.random_reference`, ``duration_s`` each) times
``plants`` plants: the nominal plant of ``params`` in the ``fidelity`` rig, or with
``randomize`` that many plants and rigs drawn from the documented default ranges
(:class:`pam_gym.randomization.DomainRandomization`, with the rig tier's own ranges at
fidelity ``rig``, as ``PAM-Track-v0`` draws them with ``randomize=True``). Every draw is fixed by
``data_seed`` alone, so every trial of a study, and every controller tuned with the same
settings, sees the same references, plants and sensor noise:

- reference i: of kind :data:`KINDS` ``[i % 4]`` (sine, moves, steps, spline in turn, so
  every kind has its share), the first ``random_reference(default_rng([TUNE_TAG,
  data_seed, 0, i, k]), duration_s)`` for k = 0, 1, ... that is of that kind;
- plant j (with ``randomize``): ``DomainRandomization().sample(default_rng([TUNE_TAG,
  data_seed, 1, j]), params, lab)``;
- the sensor noise of rig (i, j): ``env.reset(seed=noise_seed(data_seed, i, j))``, a seed
  in [2^62, 2^63).

The five paper experiments are never among them: ``pam-eval`` scores only those five, and
the random family's draws are continuous, so no random reference is one of them; the
noise seeds lie above 2^62, far from ``pam-eval``'s seeds (0, 1, ... from ``--seed-start``)
and from a robustness study's 32-bit noise seeds.

**The cost of one rig** (:func:`rig_cost`), from the TRUE contraction ``x``, the
reference ``x_D`` and the error ``e = x - x_D`` at the control samples, over
``t >= WARMUP_S``:

- ``tracking_mm``: the largest ``|e|``, except in the :data:`POST_JUMP_S` after a jump of
  the reference (the ``steps`` kind jumps by up to 20 mm; no controller follows a jump
  at once), where only overshoot counts: ``max(0, e * sign(jump))``, the error beyond
  the new level in the jump's direction;
- ``ss_mm`` (steady state): the largest ``|e|`` over the second half of every rest or
  hold (a segment where ``x_D`` is constant) of at least :data:`MIN_REST_S`; 0 for a
  reference without one (the ``sine`` and ``spline`` kinds never rest; ``steps`` holds
  between its jumps, ``moves`` rests after half of its moves and may start with a hold);
- ``reversals_per_s``: valve reversals per second, sign changes of the command
  (:func:`pam_gym.eval.metrics.valve_reversals_per_s`, dead band 0.05 V), over the
  whole episode;
- ``cost_mm = tracking_mm + ss_mm + REVERSAL_WEIGHT_MM_S * reversals_per_s``.

A rig whose episode fails (the plant left its range, a non-finite command, a controller
that cannot be built with these gains, ...) costs :data:`FAILED_RIG_MM` = 200 mm, more
than any finished rig can: a finished episode keeps ``x`` in [-5, 60] mm (the env
terminates one that leaves it) and ``x_D`` in the [2, 34] mm workspace, so each error
term is at most 58 mm, and at most 1000 reversals per second at 1 kHz cost 1 mm (117 mm
in all). The objective of a trial is the mean cost over every rig of the training set
(:func:`score_outcomes`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from pam_gym.eval import metrics
from pam_gym.eval.experiments import Experiment
from pam_gym.lab import LabConfig, resolve_fidelity
from pam_gym.params import PAMParams, resolve_params
from pam_gym.references import Reference, random_reference

__all__ = [
    "FAILED_RIG_MM",
    "KINDS",
    "MIN_REST_S",
    "POST_JUMP_S",
    "REVERSAL_WEIGHT_MM_S",
    "TUNE_TAG",
    "WARMUP_S",
    "Case",
    "RigCost",
    "TrainingSet",
    "TrialCost",
    "jumps_and_rests",
    "noise_seed",
    "rig_cost",
    "score_outcomes",
    "trace_cost",
    "training_set",
]

TUNE_TAG = 0x70616D74
"""First word of every seed of the training set (ASCII ``pamt``): its draws share no
seed with anything else in the project."""
WARMUP_S = 0.5
"""Samples before this time are not scored, s (the start, as the paper's max-error
windows leave out their first 0.5 s)."""
POST_JUMP_S = 0.5
"""After a jump of the reference only overshoot counts for this long, s (the paper's
step settles "within 0.5 s")."""
MIN_REST_S = 0.4
"""Shortest rest or hold whose second half is a steady-state window, s."""
REVERSAL_WEIGHT_MM_S = 1e-3
"""mm of cost per valve reversal per second: 100 reversals per second cost 0.1 mm."""
FAILED_RIG_MM = 200.0
"""Cost of a rig whose episode failed, mm."""

KINDS: tuple[str, ...] = ("sine", "moves", "steps", "spline")
"""The kinds of :func:`pam_gym.references.random_reference`, in the order the training
set takes them."""

_JUMP_M = 1e-9  # a change of x_D across a break larger than this is a jump, m


def noise_seed(data_seed: int, reference: int, plant: int) -> int:
    """The ``env.reset`` seed of rig (reference, plant): in [2^62, 2^63) (module docs)."""
    word = np.random.SeedSequence([TUNE_TAG, int(data_seed), 2, int(reference), int(plant)]
                                  ).generate_state(1, np.uint64)[0]
    return int(word >> np.uint64(2)) | (1 << 62)


def jumps_and_rests(ref: Reference) -> tuple[tuple[tuple[float, float], ...],
                                             tuple[tuple[float, float], ...]]:
    """A reference's jumps ``((t, sign), ...)`` and steady-state windows ``((a, b), ...)``.

    A jump is a break where ``x_D`` changes by more than 1 nm (``sign`` +1 up, -1 down); a
    rest is a segment with a constant polynomial and no sine term, and its window is its
    second half, for rests of at least :data:`MIN_REST_S`. Times in s.
    """
    breaks, coefs = ref.breaks, ref.coefs
    jumps = []
    for k in range(1, coefs.shape[0]):
        tau = breaks[k] - breaks[k - 1]
        before = float(np.polyval(coefs[k - 1, ::-1], tau))
        after = float(coefs[k, 0])
        if abs(after - before) > _JUMP_M:
            jumps.append((float(breaks[k]), 1.0 if after > before else -1.0))
    rests = []
    if ref.sines.shape[0] == 0:
        for k in range(coefs.shape[0]):
            a, b = float(breaks[k]), float(breaks[k + 1])
            if not np.any(coefs[k, 1:]) and b - a >= MIN_REST_S:
                rests.append((0.5 * (a + b), b))
    return tuple(jumps), tuple(rests)


@dataclass(frozen=True)
class Case:
    """One rig of the training set: a reference on a plant in a rig, with its noise seed.

    :param experiment: the reference as an experiment for the harness (id ``train_I``,
        its :class:`~pam_gym.references.Reference` as ``reference_id``)
    :param params: the plant
    :param lab: the rig around it
    :param seed: the ``env.reset`` seed (sensor noise)
    :param jumps: the reference's jumps ``((t s, sign), ...)``
    :param rests: its steady-state windows ``((start s, end s), ...)``
    """

    experiment: Experiment
    params: PAMParams
    lab: LabConfig
    seed: int
    jumps: tuple[tuple[float, float], ...]
    rests: tuple[tuple[float, float], ...]


@dataclass(frozen=True)
class TrainingSet:
    """The rigs a study scores every trial on (:func:`training_set`); the settings that
    drew them are fields, so a study can record them and check a rerun against them.

    :param fidelity: the rig's name (``lab``, ``ideal``, ...)
    :param params: the plant preset
    :param randomize: plants drawn from the default ranges (else the nominal plant)
    :param references: number of random references
    :param duration_s: length of each, s
    :param plants: number of plants (1 without ``randomize``)
    :param data_seed: the seed of every draw
    :param cases: the rigs, reference-major: rig (i, j) at ``i * plants + j``
    """

    fidelity: str
    params: str
    randomize: bool
    references: int
    duration_s: float
    plants: int
    data_seed: int
    cases: tuple[Case, ...]

    def settings(self) -> dict[str, object]:
        """The settings that drew the set, as JSON-ready values."""
        return {"fidelity": self.fidelity, "params": self.params,
                "randomize": self.randomize, "references": self.references,
                "duration_s": self.duration_s, "plants": self.plants,
                "data_seed": self.data_seed}

    @property
    def sim_s(self) -> float:
        """Simulated seconds per trial, all rigs together."""
        return sum(c.experiment.duration_s for c in self.cases)


def training_set(fidelity: str = "lab", params: str = "reconstructed",
                 randomize: bool = False, references: int = 16, duration_s: float = 6.0,
                 plants: int | None = None, data_seed: int = 0) -> TrainingSet:
    """Draw the training set (module docs): ``references x plants`` rigs.

    :param fidelity: a name of :data:`pam_gym.FIDELITIES`
    :param params: a plant preset (:data:`pam_gym.PRESET_NAMES`)
    :param randomize: draw ``plants`` plants and rigs from the default ranges
    :param references: random references, >= 1
    :param duration_s: length of each, s, >= 1 (the scoring skips the first 0.5 s)
    :param plants: plants with ``randomize`` (default 4); must be None or 1 without it
    :param data_seed: seed of every draw, an integer in [0, 2^63)
    :raises ValueError: a bad value, naming it and what is valid
    """
    from pam_gym.randomization import resolve_randomization

    lab = resolve_fidelity(fidelity)
    nominal = resolve_params(params)
    for name, value in (("references", references), ("data_seed", data_seed)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < (
                1 if name == "references" else 0):
            raise ValueError(f"{name} = {value!r} must be an integer >= "
                             f"{1 if name == 'references' else 0}")
    if not (isinstance(duration_s, (int, float)) and math.isfinite(duration_s)
            and duration_s >= 1.0):
        raise ValueError(f"duration_s = {duration_s!r} must be a number >= 1 s (the "
                         f"scoring skips the first {WARMUP_S} s)")
    if plants is None:
        plants = 4 if randomize else 1
    if isinstance(plants, bool) or not isinstance(plants, (int, np.integer)) or plants < 1:
        raise ValueError(f"plants = {plants!r} must be an integer >= 1")
    if not randomize and plants != 1:
        raise ValueError(f"plants = {plants} needs randomize=True (without it every rig is "
                         "the nominal plant)")
    dr = resolve_randomization(bool(randomize), nominal, lab)
    rigs: list[tuple[PAMParams, LabConfig]] = []
    for j in range(int(plants)):
        if dr is None:
            rigs.append((nominal, lab))
        else:
            rng = np.random.default_rng([TUNE_TAG, int(data_seed), 1, j])
            rigs.append(dr.sample(rng, nominal, lab))
    cases = []
    for i in range(int(references)):
        ref = _reference(int(data_seed), i, float(duration_s))
        exp = Experiment(f"train_{i}", ref, ref.name, 0, ref.duration_s,  # type: ignore[arg-type]
                         WARMUP_S)
        jumps, rests = jumps_and_rests(ref)
        for j, (p, rig_lab) in enumerate(rigs):
            cases.append(Case(exp, p, rig_lab, noise_seed(data_seed, i, j), jumps, rests))
    name = fidelity if isinstance(fidelity, str) else "custom"
    return TrainingSet(name, str(params), bool(randomize), int(references),
                       float(duration_s), int(plants), int(data_seed), tuple(cases))


def _reference(data_seed: int, i: int, duration_s: float) -> Reference:
    """Reference i of the training set: the first draw of its kind (module docs)."""
    kind = KINDS[i % len(KINDS)]
    for k in range(10_000):  # each draw is of the kind with probability 1/4
        ref = random_reference(np.random.default_rng([TUNE_TAG, data_seed, 0, i, k]),
                               duration_s)
        if ref.name == f"random_{kind}":
            return ref
    raise RuntimeError(f"no {kind} reference in 10000 draws")  # p = 0.75^10000


@dataclass(frozen=True)
class RigCost:
    """The cost of one rig (module docs), mm; ``failed`` rigs cost FAILED_RIG_MM and
    their parts are NaN."""

    tracking_mm: float
    ss_mm: float
    reversals_per_s: float
    cost_mm: float
    failed: bool = False


def trace_cost(t_s: NDArray[np.float64], x_m: NDArray[np.float64],
               x_ref_m: NDArray[np.float64], voltage_v: NDArray[np.float64],
               jumps: Sequence[tuple[float, float]],
               rests: Sequence[tuple[float, float]]) -> RigCost:
    """The cost of one finished episode from its samples (module docs).

    :param t_s: sample times, s (sample 0 after reset)
    :param x_m: TRUE contraction, m
    :param x_ref_m: reference, m
    :param voltage_v: command held over the period before each sample, V (``voltage[0]``
        is the value after reset and is not counted)
    :param jumps: ``((t s, sign), ...)`` of the reference's jumps
    :param rests: steady-state windows ``((start s, end s), ...)``
    """
    e = metrics.tracking_error_m(x_m, x_ref_m)
    t = np.asarray(t_s, dtype=np.float64)
    cost = np.abs(e)
    for t_jump, sign in jumps:
        after = metrics.window_mask(t, t_jump, t_jump + POST_JUMP_S)
        cost[after] = np.maximum(0.0, e[after] * sign)
    scored = metrics.window_mask(t, WARMUP_S)
    tracking = float(cost[scored].max()) * 1e3 if scored.any() else 0.0
    windows = [(max(a, WARMUP_S), b) for a, b in rests if b > WARMUP_S]
    ss = metrics.ss_error_mm(t, e, windows) if windows else 0.0
    ss = 0.0 if math.isnan(ss) else ss
    duration = float(t[-1] - t[0])
    rev = metrics.valve_reversals_per_s(np.asarray(voltage_v)[1:], duration)
    return RigCost(tracking, ss, rev, tracking + ss + REVERSAL_WEIGHT_MM_S * rev)


def rig_cost(outcome: object, case: Case) -> RigCost:
    """The cost of one rig's outcome: a :class:`~pam_gym.eval.runner.Trace`, or the
    exception its episode ended with (:data:`FAILED_RIG_MM`)."""
    if isinstance(outcome, BaseException) or outcome is None:
        return RigCost(math.nan, math.nan, math.nan, FAILED_RIG_MM, True)
    cost = trace_cost(outcome.t, outcome.x, outcome.x_ref, outcome.voltage,  # type: ignore[attr-defined]
                      case.jumps, case.rests)
    if not math.isfinite(cost.cost_mm):
        return RigCost(math.nan, math.nan, math.nan, FAILED_RIG_MM, True)
    return cost


@dataclass(frozen=True)
class TrialCost:
    """A trial's objective and its parts, means over the rigs, mm (reversals 1/s).

    :param objective_mm: mean cost, failed rigs at FAILED_RIG_MM
    :param tracking_mm: mean tracking error of the finished rigs (NaN: none finished)
    :param ss_mm: mean steady-state error of the finished rigs
    :param reversals_per_s: mean valve reversals per second of the finished rigs
    :param failed: number of failed rigs
    :param rigs: number of rigs
    """

    objective_mm: float
    tracking_mm: float
    ss_mm: float
    reversals_per_s: float
    failed: int
    rigs: int


def score_outcomes(outcomes: Sequence[object], cases: Sequence[Case]) -> TrialCost:
    """The objective of one trial: the mean rig cost over the training set."""
    costs = [rig_cost(o, c) for o, c in zip(outcomes, cases, strict=True)]
    ok = [c for c in costs if not c.failed]

    def mean(values: list[float]) -> float:
        return float(np.mean(values)) if values else math.nan

    return TrialCost(float(np.mean([c.cost_mm for c in costs])),
                     mean([c.tracking_mm for c in ok]), mean([c.ss_mm for c in ok]),
                     mean([c.reversals_per_s for c in ok]), len(costs) - len(ok), len(costs))
