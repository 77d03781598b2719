"""Batched evaluation (pam_gym.eval.batched, runner.run_episodes, and the suite and
studies on top): every rig's trace is bit for bit the scalar loop's, failures stay with
their rig, and the results do not depend on the batch size."""

from __future__ import annotations

import math
from dataclasses import dataclass

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest
from numba import njit

from pam_gym import controllers, kernel
from pam_gym.controllers.base import BaseBatchController, NonFiniteCommandError, gain
from pam_gym.controllers.pismc import _pismc_step
from pam_gym.errors import SimulationError
from pam_gym.eval import batched, rollout
from pam_gym.eval.experiments import get_experiment as get
from pam_gym.eval.rollout import has_compiled_step
from pam_gym.eval.runner import TRACE_FIELDS, EpisodeTerminatedError, run_episode, run_episodes
from pam_gym.extras import is_installed
from pam_gym.lab import LabConfig, resolve_fidelity
from pam_gym.observation import OBS_P_MEAS
from pam_gym.params import preset
from pam_gym.vector_env import PAMTrackVectorEnv

PLANTS = [preset(), preset().replace(M=0.9), preset().replace(k=8000.0)]
LABS = [LabConfig.lab(), LabConfig.ideal(), LabConfig.lab().replace(position_noise_m=1e-5)]


# --- the vector env: a plant and a rig per env ---------------------------------------------
def test_each_env_of_a_vector_env_can_have_its_own_plant_and_rig() -> None:
    venv = PAMTrackVectorEnv(3, reference="step", params=PLANTS, fidelity=LABS)
    obs, info = venv.reset(seed=[5, 6, 7])
    envs = [gym.make("PAM-Track-v0", reference="step", params=p, fidelity=lab,
                     disable_env_checker=True) for p, lab in zip(PLANTS, LABS, strict=True)]
    first = [env.reset(seed=s)[0] for env, s in zip(envs, [5, 6, 7], strict=True)]
    np.testing.assert_array_equal(obs, np.array(first))
    assert venv.plants == PLANTS and venv.labs == LABS
    rng = np.random.default_rng(0)
    for _ in range(600):  # through the first noise block refill (512 rows)
        a = rng.uniform(-1.0, 1.0, (3, 1)).astype(np.float32)
        obs, reward, _, _, info = venv.step(a)
        for i, env in enumerate(envs):
            o, r, _, _, inf = env.step(a[i])
            np.testing.assert_array_equal(o, obs[i])
            assert (r, inf["x"], inf["pressure"]) == (reward[i], info["x"][i],
                                                      info["pressure"][i])


def test_per_env_plants_of_the_wrong_count_or_an_impossible_one_are_refused() -> None:
    with pytest.raises(ValueError, match="params is a sequence of 1; pass one value for "
                       "all envs or a sequence of num_envs = 2"):
        PAMTrackVectorEnv(2, params=[preset()])
    with pytest.raises(ValueError, match="fidelity is a sequence of 3"):
        PAMTrackVectorEnv(2, fidelity=LABS)
    with pytest.raises(ValueError, match=r"env 1: parameter M = -1.0 must be finite and > 0"):
        PAMTrackVectorEnv(2, params=[preset(), {"M": -1.0}])


# --- run_episodes: bit for bit the scalar loop -----------------------------------------------

FIELDS = TRACE_FIELDS  # every sampled array, spool_voltage included
BUILT_IN = ["pismc", "pismc_unsquared", "smc", "pid", "ppo", "sac", "td3"]
# four rigs: seeds and plants mixed; the valve range differs for one (its own lane)
SEEDS = [0, 3, 3, 11]
RIG_PLANTS = [preset(), preset().replace(M=0.9), preset().replace(k=8000.0),
              preset().replace(u_max=2.0)]
RIG_LABS = [LabConfig.lab(), LabConfig.lab(), LabConfig.ideal(), "lab"]


def assert_same_trace(got, want) -> None:
    for f in FIELDS:
        np.testing.assert_array_equal(getattr(got, f), getattr(want, f), err_msg=f)
    assert (got.controller, got.experiment, got.seed, got.dt_s) == (
        want.controller, want.experiment, want.seed, want.dt_s)


def _scalar(ctrl, experiment, i, **kw):
    return run_episode(ctrl, experiment, SEEDS[i], params=RIG_PLANTS[i],
                       fidelity=RIG_LABS[i], **kw)


@pytest.mark.parametrize("name", BUILT_IN)
def test_every_built_in_controller_gives_each_rig_the_scalar_trace_bit_for_bit(name) -> None:
    policy = name in ("ppo", "sac", "td3")
    if policy and not is_installed("rl"):
        pytest.skip("the policy controllers need the rl extra")
    ctrl = controllers.make(name)
    assert controllers.is_batched(ctrl)
    spec = ctrl if policy else name  # a policy instance: its model is loaded once
    for experiment, rigs in (("step", [0, 1, 2, 3]), ("sine_1hz", [1, 3])):
        traces = run_episodes(spec, experiment, seeds=[SEEDS[i] for i in rigs],
                              plants=[RIG_PLANTS[i] for i in rigs],
                              fidelity=[RIG_LABS[i] for i in rigs], batch_size=2)
        assert len(traces) == len(rigs)
        for i, trace in zip(rigs, traces, strict=True):
            assert_same_trace(trace, _scalar(spec, experiment, i))


def test_the_batch_size_does_not_change_a_trace() -> None:
    one = run_episodes("pid", "step", seeds=[4, 5, 6], batch_size=1)
    three = run_episodes("pid", "step", seeds=range(4, 7))
    for a, b in zip(one, three, strict=True):
        assert_same_trace(a, b)


def test_single_values_broadcast_and_bad_arguments_are_refused_before_running() -> None:
    traces = run_episodes("pid", "step", seeds=[1, 2], plants={"M": 0.9}, fidelity="ideal")
    assert [t.seed for t in traces] == [1, 2]
    assert_same_trace(traces[1], run_episode("pid", "step", 2, params={"M": 0.9},
                                             fidelity="ideal"))
    with pytest.raises(ValueError, match="different numbers of rigs .*seeds: 2, plants: 3"):
        run_episodes("pid", "step", seeds=[1, 2], plants=RIG_PLANTS[:3])
    with pytest.raises(ValueError, match=r"plants\[1\]: .*M = -1.0 must be finite"):
        run_episodes("pid", "step", seeds=[1, 2], plants=[{}, {"M": -1.0}])
    with pytest.raises(TypeError, match=r"seeds\[0\]: seed = 1.5"):
        run_episodes("pid", "step", seeds=[1.5])
    with pytest.raises(ValueError, match="batch_size = 0 must be an integer >= 1"):
        run_episodes("pid", "step", batch_size=0)
    with pytest.raises(ValueError, match="errors = 'ignore' must be 'raise' or 'return'"):
        run_episodes("pid", "step", errors="ignore")
    with pytest.raises(ValueError, match="unknown experiment"):
        run_episodes("pid", "sine_2hz")
    with pytest.raises(ValueError, match=r"control_hz = 0 must be a number in \(0, 10000\]"):
        run_episodes("pid", "step", control_hz=0)


# --- failures stay with their rig ------------------------------------------------------------
class _Hold:
    """Protocol-only (not batched): a constant command."""

    name = "hold_test"

    def reset(self, **kw):
        pass

    def act(self, obs):
        return np.full(1, 0.3, np.float32)


class _BatchHold(_Hold):
    """Batched: a constant command; NaN (a NonFiniteCommandError) for a rig whose
    measured gauge pressure passes ``limit``; a RuntimeError at step ``boom``."""

    name = "batch_hold_test"

    def __init__(self, level=0.3, limit=np.inf, boom=None):
        self.level, self.limit, self.boom = level, limit, boom

    def reset_batch(self, n, **kw):
        self.n, self.k = n, 0

    def reset(self, **kw):
        self.reset_batch(1, **kw)

    def act_batch(self, obs):
        self.k += 1
        if self.k == self.boom:
            raise RuntimeError(f"controller bug at step {self.k}")
        out = np.full((self.n, 1), self.level, np.float32)
        bad = np.flatnonzero(obs[:, OBS_P_MEAS] > self.limit)
        if bad.size:
            out[bad] = np.nan
            raise NonFiniteCommandError(f"NaN for rig {bad[0]} of {self.n}", bad, out)
        return out

    def act(self, obs):
        return self.act_batch(obs[None])[0]


SOFT = preset().replace(k=2000.0, Ps=600e3)  # full fill drives it past 60 mm


def _outcomes(ctrl, plants, experiment="step", **kw):
    return run_episodes(ctrl, experiment, seeds=list(range(len(plants))), plants=plants,
                        fidelity="ideal", errors="return", **kw)


def _same_outcome(got, ctrl, seed, plant, experiment="step") -> None:
    try:
        want = run_episode(ctrl, experiment, seed, params=plant, fidelity="ideal")
    except Exception as err:  # noqa: BLE001
        assert type(got) is type(err) and str(got) == str(err)
    else:
        assert_same_trace(got, want)


def test_a_rig_driven_out_of_its_range_terminates_alone() -> None:
    full = ("full", lambda: _BatchHold(level=1.0))
    plants = [preset(), SOFT, preset().replace(M=0.9)]
    got = _outcomes(full, plants)
    assert isinstance(got[1], EpisodeTerminatedError)
    assert "left its physical range" in str(got[1])
    for i, plant in enumerate(plants):
        _same_outcome(got[i], full, i, plant)
    with pytest.raises(EpisodeTerminatedError, match="left its physical range"):
        run_episodes(full, "step", seeds=[0, 1], plants=plants[:2], fidelity="ideal")


def test_a_non_finite_command_fails_its_rig_and_the_others_go_on() -> None:
    ctrl = ("nan", lambda: _BatchHold(limit=1.2))  # p_meas: gauge pressure / 340 kPa
    plants = [preset(), preset().replace(Ps=600e3), preset().replace(Ps=300e3)]
    got = _outcomes(ctrl, plants)
    assert isinstance(got[1], NonFiniteCommandError)
    assert str(got[1]).startswith("NaN for rig 0 of 1")  # the message of the rig alone
    assert not isinstance(got[0], Exception) and not isinstance(got[2], Exception)
    for i, plant in enumerate(plants):
        _same_outcome(got[i], ctrl, i, plant)


def test_a_controller_that_raises_fails_its_own_rigs_only() -> None:
    boom = ("boom", lambda: _BatchHold(boom=50))
    jobs = [batched.Job(boom, tuple(batched.Rig(get(e), 0, preset(), LabConfig.ideal())
                                    for e in ("step", "sine_1hz"))),
            batched.Job("pid", (batched.Rig(get("step"), 1, preset(), LabConfig.ideal()),))]
    got = batched.run_jobs(jobs, batch_size=8)  # all three rigs share one vector env
    for outcome in got[0]:
        assert isinstance(outcome, RuntimeError)
        assert str(outcome) == "controller bug at step 50"
    assert_same_trace(got[1][0], run_episode("pid", "step", 1, fidelity="ideal"))


def test_a_simulation_error_in_the_python_loop_gives_every_rig_its_scalar_outcome(
        monkeypatch) -> None:
    calls = []
    original = PAMTrackVectorEnv.step

    def failing(self, actions):
        calls.append(1)
        if len(calls) == 100:
            raise SimulationError("the plant's integration became non-finite in env 1")
        return original(self, actions)

    monkeypatch.setattr(PAMTrackVectorEnv, "step", failing)
    hold = ("hold", _BatchHold)  # batched, no compiled step: the Python loop
    got = _outcomes(hold, [preset(), preset().replace(M=0.9)])
    monkeypatch.undo()
    assert len(calls) == 100  # the batch stopped there; the rigs ran alone
    for i, plant in enumerate([preset(), preset().replace(M=0.9)]):
        _same_outcome(got[i], hold, i, plant)


@pytest.mark.parametrize("ctrl, alone", [("pid", [1]), (("hold", _BatchHold), [0, 1])])
def test_a_non_finite_integration_gives_every_rig_its_scalar_outcome(
        monkeypatch, ctrl, alone) -> None:
    # env 1 of the batch starts with a NaN velocity: its first step is non-finite (a
    # SimulationError). The compiled loop takes that rig out alone, the Python loop
    # every rig of the batch; run alone, each gets the scalar outcome.
    original = PAMTrackVectorEnv.reset

    def corrupted(self, **kw):
        out = original(self, **kw)
        self._sims[1, kernel.V] = np.nan
        return out

    seeds_alone = []
    scalar = batched.run_episode

    def counted(*args, **kw):
        seeds_alone.append(args[2])
        return scalar(*args, **kw)

    monkeypatch.setattr(PAMTrackVectorEnv, "reset", corrupted)
    monkeypatch.setattr(batched, "run_episode", counted)
    plants = [preset(), preset().replace(M=0.9)]
    got = _outcomes(ctrl, plants)
    monkeypatch.undo()
    assert sorted(seeds_alone) == alone
    for i, plant in enumerate(plants):
        _same_outcome(got[i], ctrl, i, plant)


def test_a_controller_that_is_not_batched_runs_rig_by_rig() -> None:
    hold = ("hold", _Hold)
    got = _outcomes(hold, [preset(), SOFT])
    _same_outcome(got[0], hold, 0, preset())
    assert isinstance(got[1], EpisodeTerminatedError)
    instance = _Hold()  # one instance, reset for each rig
    for trace in run_episodes(instance, "step", seeds=[0, 1], fidelity="ideal"):
        assert trace.controller == "hold_test"


# --- the suite and the studies do not depend on the batch size ----------------------------
def test_the_suite_gives_the_scalar_frame_whatever_the_batch_size() -> None:
    from pam_gym.eval.suite import run_suite

    kw = {"experiments": ["step", "sine_1hz"], "seeds": 2, "progress": False,
          "on_failure": lambda msg: None}
    ctrls = ["pismc", "pid", ("hold", _Hold), ("boom", lambda: _BatchHold(boom=50))]
    one = run_suite(ctrls, batch_size=1, **kw)
    many = run_suite(ctrls, **kw)  # every batched rig in one vector env
    alone = run_suite(ctrls, batched=False, **kw)  # every run through run_episode
    pd.testing.assert_frame_equal(one.frame, many.frame, check_exact=True)
    pd.testing.assert_frame_equal(alone.frame, many.frame, check_exact=True)
    boom = many.frame[many.frame["controller"] == "boom"]
    assert (boom["error"] == "RuntimeError: controller bug at step 50").all()
    assert_same_trace(many.traces[("pid", "sine_1hz")], run_episode("pid", "sine_1hz", 0))


@pytest.fixture()
def boom_controller():
    controllers.register("boom_test", override=True)(lambda: _BatchHold(boom=50))
    yield
    controllers.unregister("boom_test")


def test_a_studys_cases_csv_is_the_same_with_batches_of_one_and_of_many(
        boom_controller, tmp_path) -> None:
    import csv

    from pam_gym.eval import robustness as rb
    from pam_gym.eval.robustness_report import write_outputs
    from pam_gym.eval.studies import monte_carlo

    def cases_csv(batch_size: int) -> list[dict[str, str]]:
        study = monte_carlo(["pid", "boom_test"], 3, experiments=["step"])
        result = rb.run_study(study, tmp_path / str(batch_size), workers=1,
                              batch_size=batch_size)
        write_outputs(result, plots=False)
        with open(tmp_path / str(batch_size) / "cases.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
        for row in rows:
            del row["wall_s"]  # the one column that varies between identical runs
        return rows

    one, many = cases_csv(1), cases_csv(8)
    assert one == many and len(one) == 8
    assert {r["status"] for r in one if r["controller"] == "boom_test"} == {"error"}
    assert {r["status"] for r in one if r["controller"] == "pid"} == {"ok"}


def test_ctrl_c_keeps_the_runs_of_the_batches_that_finished() -> None:
    from pam_gym.eval.suite import run_suite

    class _CtrlC(_BatchHold):
        def act_batch(self, obs):
            raise KeyboardInterrupt

    result = run_suite(["pid", ("ctrl_c", _CtrlC)], ["step"], seeds=2, batch_size=2,
                       progress=False)  # pid's two rigs are one batch, then Ctrl-C
    assert result.interrupted
    assert result.frame["controller"].tolist() == ["pid", "pid"]
    assert (result.frame["status"] == "ok").all()


# --- the compiled loop (pam_gym.eval.rollout) ------------------------------------------------
@njit
def _hold_kernel(obs, k, out):
    """A constant command k[0]; NaN for a rig whose measured gauge pressure (scaled)
    passes k[1]; a RuntimeError at the k[3]-th sample (k[2] counts them)."""
    k[2] += 1.0
    if k[2] == k[3]:
        raise RuntimeError("compiled controller bug")
    bad = 0
    for i in range(obs.shape[0]):
        if obs[i, OBS_P_MEAS] > k[1]:
            out[i, 0] = np.nan
            bad += 1
        else:
            out[i, 0] = k[0]
    return bad


@dataclass(frozen=True)
class _HoldGains:
    level: float = gain(0.3, "1", "nonnegative")
    limit: float = gain(math.inf, "1", "positive_or_inf")
    boom: float = gain(math.inf, "samples", "positive_or_inf")


class _CompiledHold(BaseBatchController):
    """_BatchHold with its law as a numba kernel offered by compiled_step (a third-party
    kernel: the compiled loop compiles it in this process)."""

    name = "compiled_hold_test"
    Gains = _HoldGains

    def _reset_state(self) -> None:
        g = self.gains
        self._k = np.array([g.level, g.limit, 0.0, g.boom])

    def compiled_step(self):
        return _hold_kernel, (self._k,)


@pytest.fixture()
def no_python_steps(monkeypatch):
    """The vector env's step must not be called: every batch runs in the compiled loop."""
    def refused(self, actions):
        raise AssertionError("the Python loop stepped a vector env")

    monkeypatch.setattr(PAMTrackVectorEnv, "step", refused)


@pytest.mark.parametrize("name", ["pismc", "pismc_unsquared", "smc", "pid"])
def test_the_classical_controllers_run_in_the_compiled_loop(name) -> None:
    assert has_compiled_step(controllers.make(name))


def test_the_compiled_loop_gives_mixed_experiments_in_one_batch_their_scalar_traces(
        no_python_steps) -> None:
    # three controllers, each on three experiments of different lengths (rigs stop at
    # their own length, through several noise-block refills) and five plants and labs,
    # one of them at fidelity "rig" (its own integrator and state in the same kernel)
    exps = ("step", "sine_1hz", "poly7")
    labs = [resolve_fidelity(lab) for lab in [*RIG_LABS, "rig"]]
    rigs = tuple(batched.Rig(get(e), [*SEEDS, 5][i], [*RIG_PLANTS, preset()][i], labs[i])
                 for e in exps for i in range(5))
    jobs = [batched.Job(name, rigs) for name in ("pismc", "smc", "pid")]
    got = batched.run_jobs(jobs, batch_size=64)  # one vector env
    for job, outcomes in zip(jobs, got, strict=True):
        for rig, trace in zip(rigs, outcomes, strict=True):
            assert_same_trace(trace, run_episode(job.controller, rig.experiment, rig.seed,
                                                 params=rig.params, fidelity=rig.lab))


def test_the_compiled_loop_does_not_depend_on_its_chunk_length(monkeypatch,
                                                               no_python_steps) -> None:
    want = run_episodes("smc", "sine_1hz", seeds=[0, 1], plants=RIG_PLANTS[:2])
    monkeypatch.setattr(rollout, "CHUNK_STEPS", 7)  # chunks end between noise refills
    got = run_episodes("smc", "sine_1hz", seeds=[0, 1], plants=RIG_PLANTS[:2])
    for a, b in zip(got, want, strict=True):
        assert_same_trace(a, b)


def test_a_kernel_that_is_not_built_in_runs_compiled_and_fails_per_rig(
        no_python_steps) -> None:
    ctrl = ("hold", _CompiledHold)
    assert has_compiled_step(_CompiledHold())
    plants = [preset(), preset().replace(M=0.9)]
    for i, got in enumerate(_outcomes(ctrl, plants)):
        _same_outcome(got, ctrl, i, plants[i])
    # a non-finite command fails its rig; the others go on
    nan = ("nan", lambda: _CompiledHold(limit=1.2))
    plants = [preset(), preset().replace(Ps=600e3), preset().replace(Ps=300e3)]
    got = _outcomes(nan, plants)
    assert isinstance(got[1], NonFiniteCommandError)
    assert not isinstance(got[0], Exception) and not isinstance(got[2], Exception)
    for i, plant in enumerate(plants):
        _same_outcome(got[i], nan, i, plant)
    # the plant driven out of its range terminates its rig alone
    full = ("full", lambda: _CompiledHold(level=1.0))
    plants = [preset(), SOFT, preset().replace(M=0.9)]
    got = _outcomes(full, plants)
    assert isinstance(got[1], EpisodeTerminatedError)
    for i, plant in enumerate(plants):
        _same_outcome(got[i], full, i, plant)


def test_a_compiled_kernel_that_raises_fails_its_own_rigs_only(no_python_steps) -> None:
    boom = ("boom", lambda: _CompiledHold(boom=50))
    jobs = [batched.Job(boom, tuple(batched.Rig(get(e), 0, preset(), LabConfig.ideal())
                                    for e in ("step", "sine_1hz"))),
            batched.Job("pid", (batched.Rig(get("step"), 1, preset(), LabConfig.ideal()),))]
    got = batched.run_jobs(jobs, batch_size=8)  # all three rigs share one vector env
    for outcome in got[0]:
        assert type(outcome) is RuntimeError and str(outcome) == "compiled controller bug"
    assert_same_trace(got[1][0], run_episode("pid", "step", 1, fidelity="ideal"))


def test_ctrl_c_in_the_compiled_loop_keeps_the_batches_that_finished(monkeypatch) -> None:
    from pam_gym.eval.suite import run_suite

    original = rollout.LaneRollout.advance

    def advance(self, steps=None):
        if self._run is rollout._CACHED[_pismc_step] and self.k > 1000:
            raise KeyboardInterrupt
        return original(self, steps)

    monkeypatch.setattr(rollout.LaneRollout, "advance", advance)
    monkeypatch.setattr(rollout, "CHUNK_STEPS", 500)
    # pid's two rigs are one batch, pismc's the next: Ctrl-C in its third chunk
    result = run_suite(["pid", "pismc"], ["step"], seeds=2, batch_size=2, progress=False)
    assert result.interrupted
    assert result.frame["controller"].tolist() == ["pid", "pid"]
    assert (result.frame["status"] == "ok").all()


@pytest.mark.parametrize("threads", [1, 2])
def test_the_progress_counts_every_rigs_simulated_time_once_in_the_callers_thread(
        monkeypatch, no_python_steps, threads) -> None:
    import threading

    monkeypatch.setattr(batched, "lane_threads", lambda n: min(n, threads))
    seconds, callers = [], set()

    def progress(s):
        seconds.append(s)
        callers.add(threading.current_thread())

    rigs = tuple(batched.Rig(get(e), 0, preset(), LabConfig.lab()) for e in ("step", "poly7"))
    got = batched.run_jobs([batched.Job("pid", rigs), batched.Job(("boom", lambda: _CompiledHold(
        boom=50)), rigs)], on_progress=progress)
    assert sum(seconds) == pytest.approx(2 * (get("step").duration_s
                                              + get("poly7").duration_s))
    assert len(seconds) > 4  # reported as the chunks go, not only at the end
    assert callers == {threading.current_thread()}
    for rig, trace in zip(rigs, got[0], strict=True):  # and the lanes' threads change nothing
        assert_same_trace(trace, run_episode("pid", rig.experiment, 0))
