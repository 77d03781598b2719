"""The compiled kernel of PAM-Joint-v0: a step is advance_joint bit for bit, the batch
is the scalar step bit for bit on every path, and the slots, report and layout hold."""

from __future__ import annotations

import numpy as np
import pytest

from pam_gym import joint_dynamics, joint_kernel
from pam_gym.joint import JointParams
from pam_gym.joint_dynamics import advance_joint
from pam_gym.joint_lab import JointLabConfig
from pam_gym.joint_observation import (
    JOINT_OBS_FIELDS,
    JOINT_OBS_SIZE,
    REWARD_ANGLE_SCALE_RAD,
    decode_joint,
    fill_joint_observation,
    joint_reward,
)
from pam_gym.joint_randomization import JointRandomization
from pam_gym.joint_references import random_joint_reference
from pam_gym.joint_settings import rest_state
from pam_gym.observation import OBS_FIELDS


def _random_joints(n: int, rng: np.random.Generator):
    """n configured envs with random joints, states, references and noise."""
    dist = JointRandomization()
    base = JointParams()
    lab = JointLabConfig.lab()
    sims = np.zeros((n, joint_kernel.N_SIM))
    params = np.zeros((n, base.muscle.as_array().size))
    joints = np.zeros((n, base.as_array().size))
    refs = [random_joint_reference(rng, base, 2.0) for _ in range(n)]
    nb = max(r.breaks.size for r in refs)
    nk = max(r.coefs.shape[0] for r in refs)
    ns = max(1, max(r.sines.shape[0] for r in refs))
    breaks, coefs, sines = np.zeros((n, nb)), np.zeros((n, nk, 8)), np.zeros((n, ns, 3))
    sizes = np.zeros((n, 3), dtype=np.int64)
    for e in range(n):
        joint, elab = dist.sample(rng, base, lab) if e % 3 else (base, lab)
        if e % 4 == 1:
            elab = JointLabConfig.ideal()  # no spool lag: the spool is the command
        params[e] = joint.muscle.as_array()
        joints[e] = joint.as_array()
        ref = refs[e]
        joint_kernel.configure(sims[e], params[e], joints[e], elab, 1000.0 * (1 + e % 2),
                               (0.01, 0.05), 1000, rest_state(joint, ref(0.0)[0], 200e3))
        r = ref
        breaks[e, : r.breaks.size] = r.breaks
        coefs[e, : r.coefs.shape[0]] = r.coefs
        sines[e, : r.sines.shape[0]] = r.sines
        sizes[e] = (r.breaks.size, r.coefs.shape[0], r.sines.shape[0])
    noise = rng.standard_normal((n, joint_kernel.NOISE_BLOCK, 3))
    obs = np.zeros((n, JOINT_OBS_SIZE), np.float32)
    done = np.ones(n, dtype=bool)
    out = np.zeros((len(joint_kernel.REPORT_SLOTS), n))
    flags = (np.zeros(n, bool), np.zeros(n, bool), np.zeros(n, np.int64))
    joint_kernel.step_batch(sims, params, joints, breaks, coefs, sines, sizes, noise, obs,
                            np.zeros((n, 2)), done, out, *flags)  # every env resets
    for e in range(n):  # leave rest: random states within the range
        sims[e, joint_kernel.THETA] = rng.uniform(-0.6, 0.6)
        sims[e, joint_kernel.OMEGA] = rng.uniform(-2.0, 2.0)
        sims[e, joint_kernel.P1] = rng.uniform(1.2e5, 4e5)
        sims[e, joint_kernel.P2] = rng.uniform(1.2e5, 4e5)
        sims[e, joint_kernel.U_SPOOL1] = rng.uniform(-2.5, 2.5)
        sims[e, joint_kernel.U_SPOOL2] = rng.uniform(-2.5, 2.5)
    return sims, params, joints, breaks, coefs, sines, sizes, noise


def test_a_kernel_step_is_advance_joint_bit_for_bit_with_the_clipped_commands():
    rng = np.random.default_rng(0)
    sims, params, joints, breaks, coefs, sines, sizes, noise = _random_joints(12, rng)
    assert len(set(sims[:, joint_kernel.SPOOL_HALF])) >= 2  # with and without spool lag
    obs = np.zeros(JOINT_OBS_SIZE, np.float32)
    for e in range(sims.shape[0]):
        a1, a2 = rng.uniform(-1.5, 1.5, 2)
        sim = sims[e].copy()
        expected = sim[joint_kernel.THETA:joint_kernel.U_SPOOL2 + 1].copy()
        u_max = JointParams().muscle.u_max
        assert advance_joint(expected, float(np.clip(a1, -1, 1)) * u_max,
                             float(np.clip(a2, -1, 1)) * u_max, sim[joint_kernel.H],
                             int(sim[joint_kernel.N_SUB]), sim[joint_kernel.SPOOL_HALF],
                             params[e], joints[e])
        nb, nk, ns = sizes[e]
        joint_kernel.step_one(sim, params[e], joints[e], breaks[e][:nb], coefs[e][:nk],
                              sines[e][:ns], noise[e], obs, a1, a2)
        np.testing.assert_array_equal(sim[joint_kernel.THETA:joint_kernel.U_SPOOL2 + 1],
                                      expected)


@pytest.mark.parametrize("threads", [1, 2])
def test_a_batch_step_is_each_envs_scalar_step_bit_for_bit_on_any_thread_count(threads):
    rng = np.random.default_rng(1)
    n = 9
    sims, params, joints, breaks, coefs, sines, sizes, noise = _random_joints(n, rng)
    actions = rng.uniform(-1.2, 1.2, (n, 2))
    actions[3] = (np.nan, 0.0)  # refused without touching its env
    expected = sims.copy()
    expected_obs = np.zeros((n, JOINT_OBS_SIZE), np.float32)
    expected_status = np.zeros(n, np.int64)
    for e in range(n):
        nb, nk, ns = sizes[e]
        expected_status[e] = joint_kernel.step_one(
            expected[e], params[e], joints[e], breaks[e][:nb], coefs[e][:nk], sines[e][:ns],
            noise[e], expected_obs[e], actions[e, 0], actions[e, 1])
    assert expected_status[3] == joint_kernel.BAD_ACTION
    obs = np.zeros((n, JOINT_OBS_SIZE), np.float32)
    out = np.zeros((len(joint_kernel.REPORT_SLOTS), n))
    term, trunc, status = np.zeros(n, bool), np.zeros(n, bool), np.zeros(n, np.int64)
    got = sims.copy()
    flagged, _ = joint_kernel.step_batch(got, params, joints, breaks, coefs, sines, sizes,
                                         noise, obs, actions, np.zeros(n, bool), out, term,
                                         trunc, status, threads=threads)
    np.testing.assert_array_equal(got, expected)
    np.testing.assert_array_equal(obs[expected_status == 0], expected_obs[expected_status == 0])
    np.testing.assert_array_equal(status, expected_status)
    assert flagged == 1
    np.testing.assert_array_equal(got[3], sims[3])  # the refused env is untouched
    for r, slot in enumerate(joint_kernel.REPORT_SLOTS):
        np.testing.assert_array_equal(out[r], got[:, slot])


def test_leaving_the_contraction_range_terminates():
    rng = np.random.default_rng(2)
    sims, params, joints, breaks, coefs, sines, sizes, noise = _random_joints(1, rng)
    sim = sims[0]
    sim[joint_kernel.THETA] = 0.9  # x2 = x0 - r theta < 0 for r >= 17.7 mm
    sim[joint_kernel.OMEGA] = 0.0
    assert not joint_dynamics.in_range(0.9, joints[0])
    obs = np.zeros(JOINT_OBS_SIZE, np.float32)
    nb, nk, ns = sizes[0]
    status = joint_kernel.step_one(sim, params[0], joints[0], breaks[0][:nb], coefs[0][:nk],
                                   sines[0][:ns], noise[0], obs, 0.0, 0.0)
    assert status & joint_kernel.TERMINATED


def test_the_sim_slots_are_distinct_and_the_state_of_advance_joint_is_contiguous():
    names = ("TIME THETA OMEGA P1 P2 U_SPOOL1 U_SPOOL2 THETA_REF VOLTAGE1 VOLTAGE2 REWARD DT H "
             "N_SUB SPOOL_HALF SUBSTEPS ANG_STD ANG_Q PR_STD PR_Q W_U W_DU N_STEPS STEP NOISE_I "
             "THETA_MEAS_PREV ACTION1_PREV ACTION2_PREV PRE_THETA PRE_OMEGA PRE_P1 PRE_P2 PRE_U1 "
             "PRE_U2 RATE SEGMENT REST_THETA REST_P1 REST_P2").split()
    slots = [getattr(joint_kernel, k) for k in names]
    assert sorted(slots) == list(range(joint_kernel.N_SIM))  # every slot named once
    offset = joint_kernel.THETA
    for name in ("THETA", "OMEGA", "P1", "P2", "U_SPOOL1", "U_SPOOL2"):
        assert getattr(joint_kernel, name) == offset + getattr(joint_dynamics, name)


def test_read_report_and_the_batch_report_follow_info_slots():
    sim = np.arange(joint_kernel.N_SIM, dtype=float) + 0.5
    reward, info = joint_kernel.read_report(sim)
    assert list(info) == list(joint_kernel.INFO_KEYS)
    assert info == {k: sim[s] for k, s in joint_kernel.INFO_SLOTS.items()}
    assert reward == sim[joint_kernel.REWARD]
    out = sim[list(joint_kernel.REPORT_SLOTS)].reshape(-1, 1)
    rewards, batch = joint_kernel.read_batch_report(out)
    assert rewards[0] == reward and {k: v[0] for k, v in batch.items()} == info


def test_observation_scales_are_pam_track_v0s_through_the_20_mm_pulley():
    track = {f[0]: f for f in OBS_FIELDS}
    pairs = {"theta_meas": "x_meas", "theta_ref": "x_ref", "omega_ref": "v_ref",
             "alpha_ref": "a_ref", "jerk_ref": "j_ref", "error_meas": "error_meas",
             "omega_meas": "v_meas"}
    joint = {f[0]: f for f in JOINT_OBS_FIELDS}
    for name, track_name in pairs.items():
        assert joint[name][1] == pytest.approx(track[track_name][1] / 20e-3, rel=1e-15)
        assert joint[name][3] == track[track_name][3]
    assert joint["p1_meas"][1:] == joint["p2_meas"][1:] == track["p_meas"][1:]
    assert REWARD_ANGLE_SCALE_RAD == pytest.approx(0.05)


def test_the_observation_decodes_back_to_si_units():
    obs = np.zeros(JOINT_OBS_SIZE, np.float32)
    values = (0.3, 150e3, 90e3, 0.25, 1.5, -3.0, 40.0, 2.0, 0.5, -0.25)
    fill_joint_observation(obs, *values)
    m = decode_joint(obs)
    assert m.theta_meas == pytest.approx(0.3, rel=1e-6)
    assert m.p1_meas == pytest.approx(150e3, rel=1e-6)
    assert m.p2_meas == pytest.approx(90e3, rel=1e-6)
    assert m.error_meas == pytest.approx(0.05, rel=1e-5)
    assert (m.u1_prev, m.u2_prev) == (0.5, -0.25)
    with pytest.raises(ValueError, match="11 fields"):
        decode_joint(np.zeros(9))


def test_the_reward_is_the_angle_error_in_0_05_rad_and_both_valves_effort():
    r = joint_reward(0.1, 0.0, 0.5, -1.0, 0.0, 0.0, 0.01, 0.05)
    assert r == pytest.approx(-2.0 - 0.01 * 1.25 - 0.05 * 1.25)


def test_lockstep_integration_is_advance_joint_bit_for_bit_for_every_env_of_a_block():
    rng = np.random.default_rng(3)
    n = 11
    sims, params, joints, *_ = _random_joints(n, rng)
    for e in range(n):
        sim = sims[e]
        sim[joint_kernel.VOLTAGE1], sim[joint_kernel.VOLTAGE2] = rng.uniform(-2.5, 2.5, 2)
        sim[joint_kernel.SUBSTEPS] = 0.0 if e % 5 == 2 else sim[joint_kernel.N_SUB] * (1 + e % 3)
    assert len(set(sims[:, joint_kernel.SUBSTEPS])) >= 3  # the lanes of a block differ
    expected = sims.copy()
    for e in range(n):
        sim = expected[e]
        if sim[joint_kernel.SUBSTEPS] > 0:
            advance_joint(sim[joint_kernel.THETA:joint_kernel.U_SPOOL2 + 1],
                          sim[joint_kernel.VOLTAGE1], sim[joint_kernel.VOLTAGE2],
                          sim[joint_kernel.H], int(sim[joint_kernel.SUBSTEPS]),
                          sim[joint_kernel.SPOOL_HALF], params[e], joints[e])
    got = sims.copy()
    w = np.empty((joint_kernel._N_SCRATCH, joint_kernel.LANES))
    for e0 in range(0, n, joint_kernel.LANES):
        joint_kernel._integrate(got, params, joints, e0, min(e0 + joint_kernel.LANES, n), w)
    np.testing.assert_array_equal(got, expected)  # envs with SUBSTEPS = 0 untouched too
