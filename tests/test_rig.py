"""Fidelity ``rig`` (pam_gym.rig, pam_gym.rig_dynamics, the kernel's rig integrator): every
element off is ``lab`` bit for bit, the scalar and vector env agree bit for bit, the line's
delay is not capped up to the longest line, the I/O latency is whole samples, the
randomisation draws the documented ranges, and bad settings are refused by name."""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import pam_gym  # noqa: F401 - registers PAM-Track-v0
from pam_gym import kernel
from pam_gym.dynamics import derivative
from pam_gym.env import PAMTrackEnv
from pam_gym.lab import FIDELITIES, LabConfig, resolve_fidelity
from pam_gym.params import preset
from pam_gym.randomization import DomainRandomization, RigRandomization
from pam_gym.rig import (
    DELAY_RING_SLOTS,
    LINE_LENGTH_MAX_M,
    MAX_LINE_DELAY_S,
    RIG_MIN_SUBSTEP_S,
    RigConfig,
    line_delay_stages,
    rig_substeps,
)
from pam_gym.rig_dynamics import rig_derivative
from pam_gym.vector_env import PAMTrackVectorEnv

P = preset()
PA = P.as_array()
LAB_SLOTS = kernel.SUBSTEPS + 1  # the lab's slots: TIME .. SUBSTEPS


def _actions(n: int, seed: int = 0) -> np.ndarray:
    """A smooth random command sequence that fills and vents, in [-1, 1]."""
    rng = np.random.default_rng(seed)
    return np.clip(np.cumsum(rng.normal(0.0, 0.08, n)), -1.0, 1.0).reshape(-1, 1)


def _rollout(env, actions):
    obs, info = env.reset(seed=7)
    rows = [np.r_[obs, 0.0, list(info.values())]]
    for a in actions:
        obs, r, te, tr, info = env.step(a)
        rows.append(np.r_[obs, r, list(info.values())])
        if te or tr:
            break
    return np.array(rows)


# --- the tier and its config ------------------------------------------------------------
def test_fidelity_rig_is_every_element_on_at_its_defaults():
    assert "rig" in FIDELITIES
    env = gym.make("PAM-Track-v0", fidelity="rig")
    env.reset(seed=0)
    rig = env.unwrapped.lab
    assert rig == RigConfig() and isinstance(rig, LabConfig) and rig.any_on
    assert (rig.hysteresis, rig.friction, rig.line, rig.heat, rig.valve_nonideal) == (True,) * 5
    assert (rig.hysteresis_beta, rig.hysteresis_length_m) == (0.03, 1e-3)
    assert (rig.friction_force_n, rig.friction_presliding_m) == (1.0, 20e-6)
    assert (rig.line_length_m, rig.line_attenuation, rig.line_dead_volume_m3) == (0.5, 0.99, 8e-6)
    assert rig.heat_transfer_w_per_k == 0.2 and rig.io_latency_samples == 0
    assert (rig.valve_dead_band_v, rig.valve_offset_v, rig.valve_vent_gain,
            rig.valve_flow_exponent) == (0.05, 0.0, 1.0, 1.0)
    assert rig.valve_leak_supply_m2 == rig.valve_leak_exhaust_m2 == 0.0
    # the lab around it is the lab's
    lab = LabConfig.lab()
    assert all(getattr(rig, name) == getattr(lab, name) for name in vars(lab))
    assert env.unwrapped._sim[kernel.RIG_ON] == 1.0
    assert env.unwrapped._sim[kernel.N_SUB] == 10  # 10 sub-steps of 0.1 ms per 1 ms
    assert PAMTrackEnv().lab == LabConfig.lab()  # the default fidelity stays lab


def test_every_element_off_is_fidelity_lab_bit_for_bit_scalar_randomised_and_vector():
    actions = _actions(3000)
    for randomize in (False, True):
        lab = _rollout(PAMTrackEnv("sine_1hz", fidelity="lab", randomize=randomize), actions)
        off = _rollout(PAMTrackEnv("sine_1hz", fidelity=RigConfig.off(), randomize=randomize),
                       actions)
        assert np.array_equal(lab, off)
    kw = dict(num_envs=3, reference="random", random_duration_s=0.5, randomize=True)
    a = PAMTrackVectorEnv(fidelity="lab", **kw)
    b = PAMTrackVectorEnv(fidelity=RigConfig.off(), **kw)
    for env in (a, b):
        env.reset(seed=4)
    for act in actions[:1200]:
        ra, rb = a.step(np.tile(act, (3, 1))), b.step(np.tile(act, (3, 1)))
        assert np.array_equal(ra[0], rb[0]) and np.array_equal(ra[1], rb[1])
        assert all(np.array_equal(ra[4][k], rb[4][k]) for k in kernel.INFO_KEYS)


def test_the_rig_integrator_with_every_element_off_is_the_lab_integrator_bit_for_bit():
    """Forced onto the rig integrator (RIG_ON) at the lab's sub-steps, a rig with every
    element off takes exactly the lab integrator's operations: the rig's right-hand side
    reuses eq 16's functions and adds nothing for an element that is off."""
    lab = PAMTrackEnv("sine_1hz", fidelity="lab")
    forced = PAMTrackEnv("sine_1hz", fidelity=RigConfig.off())
    lab.reset(seed=2)
    forced.reset(seed=2)
    sim = forced._sim
    sim[kernel.RIG_ON] = 1.0
    sim[kernel.RIG_Q:kernel.RIG_Q + kernel.N_Q] = RigConfig.off().as_array(forced._p)
    sim[kernel.T_GAS] = P.T
    for a in _actions(2500, seed=3):
        o1, r1, *_ = lab.step(a)
        o2, r2, *_ = forced.step(a)
        assert np.array_equal(o1, o2) and r1 == r2
    assert np.array_equal(lab._sim[:LAB_SLOTS], sim[:LAB_SLOTS])


def test_the_rig_right_hand_side_with_every_element_off_is_eq_16_bit_for_bit():
    q = RigConfig.off().as_array(PA)
    rng = np.random.default_rng(1)
    for _ in range(200):
        x, v = rng.uniform(0.0, 0.035), rng.uniform(-0.1, 0.1)
        pr, u = rng.uniform(P.Patm, P.Ps), rng.uniform(-2.5, 2.5)
        rig = rig_derivative(x, v, pr, P.T, 0.0, 0.0, 0.0, 0.0, 0.0, u, PA, q)
        assert rig[:3] == derivative(x, v, pr, u, PA) and rig[3:] == (0.0,) * 6


@pytest.mark.parametrize("element", ["hysteresis", "friction", "line", "heat",
                                     "valve_nonideal", "io_latency_samples"])
def test_each_element_alone_changes_the_response(element):
    value = 1 if element == "io_latency_samples" else True
    alone = RigConfig.off().replace(**{element: value})
    assert alone.any_on
    actions = _actions(1500, seed=5)
    lab = _rollout(PAMTrackEnv("sine_1hz", fidelity="lab"), actions)
    rig = _rollout(PAMTrackEnv("sine_1hz", fidelity=alone), actions)
    x_col = 9 + 1 + 1  # each row: obs (9), reward, then info: t, x, ...
    assert np.abs(rig[1:, x_col] - lab[1:, x_col]).max() > 1e-6  # m


def test_scalar_and_vector_env_agree_bit_for_bit_at_rig_with_randomisation_and_mixed_rigs():
    fids = ["rig", "lab", RigConfig().replace(io_latency_samples=2, line_length_m=2.0), "rig",
            "ideal"]
    n = len(fids)
    venv = PAMTrackVectorEnv(num_envs=n, fidelity=fids, randomize=True, reference="random",
                             random_duration_s=0.3)
    scalars = [PAMTrackEnv(fidelity=f, randomize=True, reference="random",
                           random_duration_s=0.3) for f in fids]
    vobs, _ = venv.reset(seed=20)
    for i, env in enumerate(scalars):
        obs, _ = env.reset(seed=20 + i)
        assert np.array_equal(obs, vobs[i])
    done = [False] * n
    for a in _actions(700, seed=8):  # two autoresets per env
        vobs, vrew, vterm, vtrunc, vinfo = venv.step(np.tile(a, (n, 1)))
        for i, env in enumerate(scalars):
            if done[i]:
                obs, info = env.reset()
                rew = 0.0
                done[i] = False
            else:
                obs, rew, te, tr, info = env.step(a)
                done[i] = te or tr
            assert np.array_equal(obs, vobs[i]) and rew == vrew[i]
            assert all(info[k] == vinfo[k][i] for k in kernel.INFO_KEYS)
    assert venv.labs[0] != RigConfig() and isinstance(venv.labs[0], RigConfig)  # randomised


# --- the line's delay and the I/O latency -----------------------------------------------
def test_the_delay_ring_holds_the_longest_line_at_the_shortest_sub_step():
    assert line_delay_stages(MAX_LINE_DELAY_S, RIG_MIN_SUBSTEP_S) + 3 <= DELAY_RING_SLOTS
    assert MAX_LINE_DELAY_S == pytest.approx(2.0 / 343.0)
    for hz in (1000.0, 2000.0, 3000.0, 7000.0, 9999.0, 10000.0):
        n, h = rig_substeps(1.0 / hz, PA)
        assert h <= 1e-4 * (1 + 1e-12) and h >= RIG_MIN_SUBSTEP_S
    assert rig_substeps(1e-3, PA) == (10, 1e-3 / 10)


def _first_flow_ms(line_length_m: float) -> tuple[float, float]:
    """With only the line on (no dead volume, phi 1), no spool lag and exact sensors at
    10 kHz, a full fill command from rest: when the pressure first moves, ms."""
    rig = RigConfig.off().replace(line=True, line_length_m=line_length_m,
                                  line_attenuation=1.0, line_dead_volume_m3=0.0,
                                  valve_bandwidth_hz=math.inf, position_noise_m=0.0,
                                  position_quantum_m=0.0, pressure_noise_pa=0.0,
                                  pressure_quantum_pa=0.0)
    env = PAMTrackEnv("step", fidelity=rig, control_hz=10_000.0)
    _, info = env.reset(seed=0)
    p0 = info["pressure"]
    last_quiet = 0.0
    for _ in range(200):
        _, _, _, _, info = env.step(np.array([1.0], np.float32))
        if abs(info["pressure"] - p0) < 1.0:
            last_quiet = info["t"]
        elif info["pressure"] - p0 > 100.0:
            return last_quiet * 1e3, info["t"] * 1e3
    raise AssertionError("the pressure never rose")


@pytest.mark.parametrize("length_m", [0.5, 1.0, LINE_LENGTH_MAX_M])
def test_the_line_delays_the_flow_by_its_length_over_343_m_s_up_to_the_longest_line(length_m):
    """Not capped: a ring too small for 2 m would wrap and let the flow start early."""
    quiet_ms, moved_ms = _first_flow_ms(length_m)
    delay_ms = length_m / 343.0 * 1e3  # 1.46, 2.92, 5.83 ms
    # the delay is resolved to a sub-step (0.1 ms) and the pressure sampled every 0.1 ms
    assert delay_ms - 0.15 <= quiet_ms <= delay_ms + 0.1
    assert delay_ms - 0.05 <= moved_ms <= delay_ms + 0.25


def test_a_line_longer_than_the_ring_holds_is_refused():
    with pytest.raises(ValueError, match=r"line_length_m = 2\.5 .*\[0, 2\].*delay ring"):
        RigConfig(line_length_m=2.5)


def test_io_latency_delays_the_valve_command_by_whole_samples_bit_for_bit():
    actions = _actions(1200, seed=9)
    late = PAMTrackEnv("sine_1hz", fidelity=RigConfig().replace(io_latency_samples=2))
    now = PAMTrackEnv("sine_1hz", fidelity="rig")
    late.reset(seed=1)
    now.reset(seed=1)
    shifted = np.r_[np.zeros((2, 1)), actions[:-2]]
    for a, b in zip(actions, shifted, strict=True):
        _, _, _, _, i1 = late.step(a)
        _, _, _, _, i2 = now.step(b)
        assert (i1["x"], i1["pressure"], i1["spool_voltage"]) == (
            i2["x"], i2["pressure"], i2["spool_voltage"])
        assert i1["voltage"] == float(a[0]) * P.u_max  # what the controller sent


# --- randomisation ----------------------------------------------------------------------
def test_randomize_at_rig_draws_every_rig_range_after_the_lab_draws_and_repeats_with_the_seed():
    dr = DomainRandomization(rig=RigRandomization())
    lab_p, _ = DomainRandomization().sample(np.random.default_rng(3), P, LabConfig.lab())
    seen_latency = set()
    rng = np.random.default_rng(3)
    for i in range(300):
        p, rig = dr.sample(rng, P, RigConfig())
        if i == 0:
            assert p == lab_p  # the plant's draws come first, unchanged
        for name, (low, high) in RigRandomization().ranges().items():
            assert low <= getattr(rig, name) <= high, name
        seen_latency.add(rig.io_latency_samples)
        assert isinstance(rig.io_latency_samples, int)
    assert seen_latency == {0, 1, 2}
    one = dr.sample(np.random.default_rng(5), P, RigConfig())
    assert one == dr.sample(np.random.default_rng(5), P, RigConfig())
    env = PAMTrackEnv(fidelity="rig", randomize=True)
    assert env.randomization.rig == RigRandomization()
    env.reset(seed=1)
    first = env.lab
    env.reset(seed=1)
    assert env.lab == first
    env.reset()
    assert env.lab != first
    assert PAMTrackEnv(fidelity="lab", randomize=True).randomization.rig is None
    assert PAMTrackEnv(fidelity=RigConfig.off(), randomize=True).randomization.rig is None


def test_the_rig_ranges_are_section_six_and_bad_ones_are_refused():
    assert RigRandomization().ranges() == {
        "hysteresis_beta": (0.0, 0.06), "hysteresis_length_m": (0.3e-3, 1.5e-3),
        "friction_force_n": (0.0, 3.0), "line_length_m": (0.2, 2.0),
        "line_dead_volume_m3": (2e-6, 30e-6), "line_attenuation": (0.95, 1.0),
        "heat_transfer_w_per_k": (0.05, 1.0), "valve_dead_band_v": (0.0, 0.1),
        "valve_offset_v": (-0.03, 0.03), "valve_vent_gain": (0.85, 1.15),
        "valve_flow_exponent": (0.8, 1.3), "valve_leak_supply_m2": (0.0, 0.03e-6),
        "valve_leak_exhaust_m2": (0.0, 0.03e-6), "io_latency_samples": (0, 2),
    }
    with pytest.raises(ValueError, match="impossible rig at line_length_m = 3"):
        PAMTrackEnv(fidelity="rig",
                    randomize=DomainRandomization(rig=RigRandomization(line_length_m=(1, 3))))
    with pytest.raises(ValueError, match=r"impossible rig at valve_dead_band_v = 3: .*below"):
        PAMTrackEnv(fidelity="rig", randomize=DomainRandomization(
            rig=RigRandomization(valve_dead_band_v=(0.0, 3.0))))
    with pytest.raises(ValueError, match="whole samples"):
        RigRandomization(io_latency_samples=(0, 1.5))
    with pytest.raises(ValueError, match="fidelity is not a rig"):
        PAMTrackEnv(fidelity="lab", randomize=DomainRandomization(rig=RigRandomization()))


# --- validation -------------------------------------------------------------------------
@pytest.mark.parametrize("kwargs, match", [
    ({"hysteresis": 1}, r"hysteresis = 1 must be True or False"),
    ({"io_latency_samples": 3}, r"io_latency_samples = 3 must be an integer in \[0, 2\]"),
    ({"io_latency_samples": 1.0}, r"io_latency_samples = 1\.0 must be an integer"),
    ({"hysteresis_beta": 1.0}, r"hysteresis_beta = 1\.0 must be finite and in \[0, 1\)"),
    ({"hysteresis_length_m": 0.0}, r"hysteresis_length_m = 0\.0 .*\(0, inf\)"),
    ({"friction_force_n": -1.0}, r"friction_force_n = -1\.0 .*pass a Coulomb force"),
    ({"line_attenuation": 1.2}, r"line_attenuation = 1\.2 .*\(0, 1\]"),
    ({"heat_transfer_w_per_k": math.nan}, r"heat_transfer_w_per_k = nan"),
    ({"valve_flow_exponent": 0.0}, r"valve_flow_exponent = 0\.0"),
    ({"valve_leak_supply_m2": "0"}, r"valve_leak_supply_m2 = '0' must be a real number"),
    ({"position_noise_m": -1.0}, r"lab setting position_noise_m = -1\.0"),
])
def test_bad_rig_settings_are_refused_naming_the_value_the_range_and_the_fix(kwargs, match):
    with pytest.raises(ValueError, match=match):
        RigConfig(**kwargs)


def test_a_dead_band_or_offset_beyond_the_valve_range_is_refused_when_the_env_is_made():
    with pytest.raises(ValueError, match=r"valve_dead_band_v = 2\.5 V must be below .*2\.5 V"):
        gym.make("PAM-Track-v0", fidelity=RigConfig(valve_dead_band_v=2.5))
    with pytest.raises(ValueError, match=r"valve_offset_v = -3\.0 V"):
        gym.make("PAM-Track-v0", fidelity=RigConfig(valve_offset_v=-3.0))
    with pytest.raises(ValueError, match="'rig'"):
        resolve_fidelity("rigg")


# --- the elements' own figures ----------------------------------------------------------
@pytest.mark.parametrize("x_mm, tau_s", [(3.18, 0.39), (15.88, 0.83), (28.58, 1.61)])
def test_the_gas_relaxes_to_the_wall_with_the_documented_time_constant(x_mm, tau_s):
    """At rest with the valve closed, dT_g/dt = -(T_g - T_w) / tau with
    tau = P V / ((g - 1) hA T): 0.83 s mid-stroke at hA = 0.2 W/K (docs/model.md)."""
    from pam_gym.dynamics import equilibrium_pressure
    from pam_gym.muscle import volume

    q = RigConfig().replace(valve_nonideal=False).as_array(PA)  # a closed ideal valve
    x = x_mm * 1e-3
    pr = equilibrium_pressure(x, PA)
    d = rig_derivative(x, 0.0, pr, P.T + 0.01, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, PA, q)
    measured = 0.01 / -d[3]
    formula = pr * (volume(x, PA) + 8e-6) / ((P.gamma - 1.0) * 0.2 * P.T)
    assert measured == pytest.approx(formula, rel=1e-4)  # 0.01 K: linear to 3e-5
    assert measured == pytest.approx(tau_s, abs=0.005)


def test_the_valve_area_has_its_dead_band_offset_and_full_opening():
    from pam_gym.rig_dynamics import valve_area

    q = RigConfig(valve_offset_v=0.02, valve_flow_exponent=1.3).as_array(PA)
    assert valve_area(0.02 + 0.05, PA, q) == 0.0 and valve_area(0.02 - 0.05, PA, q) == 0.0
    assert valve_area(0.0, PA, q) == 0.0  # 0 V is inside the dead band around the offset
    full = valve_area(P.u_max + 0.02, PA, q)
    assert full == pytest.approx(P.Kav * P.u_max, rel=1e-12)
    assert valve_area(-P.u_max + 0.02, PA, q) == pytest.approx(-full, rel=1e-12)
    half = valve_area(0.02 + 0.05 + (P.u_max - 0.05) / 2, PA, q)
    assert half == pytest.approx(P.Kav * P.u_max * 0.5**1.3, rel=1e-12)


def test_the_four_slip_elements_hold_beta_times_the_muscle_force_at_l0_in_all():
    from pam_gym.muscle import force_area
    from pam_gym.rig_dynamics import hysteresis_bound

    q = RigConfig().as_array(PA)
    pg = 82e3
    total = 4.0 * hysteresis_bound(P.Patm + pg, PA, q)
    assert total == pytest.approx(0.03 * pg * force_area(0.0, PA), rel=1e-12)
    assert hysteresis_bound(P.Patm - 1.0, PA, q) == 0.0  # no breakaway force below atmosphere


def test_the_batched_harness_at_rig_gives_the_scalar_loops_traces_bit_for_bit():
    from pam_gym.eval.runner import run_episode, run_episodes

    for ctrl in ("pismc", "smc", "pid"):
        traces = run_episodes(ctrl, "step", seeds=[0, 1], fidelity="rig")
        for trace, seed in zip(traces, (0, 1), strict=True):
            one = run_episode(ctrl, "step", seed, fidelity="rig")
            for name in ("t", "x", "x_ref", "voltage", "pressure", "spool_voltage"):
                assert np.array_equal(getattr(one, name), getattr(trace, name)), (ctrl, name)


def test_info_spool_voltage_is_the_opening_the_flow_goes_through_after_the_line():
    """At fidelity rig, ``spool_voltage`` is phi times the spool one line delay earlier:
    with no spool lag and a full command from rest, 0 until the delay has passed, then
    phi u_max."""
    rig = RigConfig.off().replace(line=True, line_length_m=1.0, line_attenuation=0.9,
                                  valve_bandwidth_hz=math.inf)
    env = PAMTrackEnv("step", fidelity=rig, control_hz=10_000.0)
    env.reset(seed=0)
    seen = []
    for _ in range(40):
        _, _, _, _, info = env.step(np.array([1.0]))
        seen.append((round(info["t"] * 1e4), info["spool_voltage"]))
    delay_steps = round(1.0 / 343.0 / 1e-4)  # 29 sub-steps of 0.1 ms: 2.9 ms
    assert all(u == 0.0 for k, u in seen if k < delay_steps)
    assert all(u == pytest.approx(0.9 * P.u_max) for k, u in seen if k > delay_steps)
    assert env._sim[kernel.SPOOL_STATE] == P.u_max  # the spool itself is open
