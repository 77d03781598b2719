"""RL on PAM-Joint-v0: a config keyed PAM-Joint-v0 trains on the joint (native and dummy
vec envs bit for bit), its run ships as ``ppo_joint`` / ``sac_joint`` and loads through
``controllers.make`` acting on both valves, and rig and joint never mix silently."""

from __future__ import annotations

import json
import math

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest

pytest.importorskip("stable_baselines3")

import pam_gym  # noqa: E402, F401
from pam_gym import controllers  # noqa: E402
from pam_gym.baselines.config import HYPERPARAMS_DIR, ConfigError, load_config  # noqa: E402
from pam_gym.baselines.families import FAMILIES, get_family  # noqa: E402
from pam_gym.baselines.files import shipped_seeds  # noqa: E402
from pam_gym.baselines.train import train  # noqa: E402

#: A PPO config on the joint that trains in seconds (short random references, so the
#: autoreset path runs too).
TINY_PPO = """\
PAM-Joint-v0:
  n_timesteps: 64
  policy: 'MlpPolicy'
  n_envs: 2
  env_kwargs:
    reference: random
    fidelity: lab
    control_hz: 100.0
    random_duration_s: 0.2
  normalize: true
  n_steps: 16
  batch_size: 16
  n_epochs: 1
  policy_kwargs: "dict(net_arch=dict(pi=[8], vf=[8]))"
"""


def _write(path, text):
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def tiny_joint_run(tmp_path_factory):
    """One tiny PPO run on the joint (native vec env), and its config file."""
    root = tmp_path_factory.mktemp("joint_rl")
    cfg = _write(root / "tiny_joint.yml", TINY_PPO)
    card = train("ppo", root / "run", config=cfg, seed=3, eval_freq=32, eval_episodes=2)
    return root / "run", cfg, card


def test_a_config_keyed_pam_joint_v0_trains_on_the_joint_and_records_it(tiny_joint_run):
    run, cfg, card = tiny_joint_run
    assert load_config("ppo", cfg).env_id == "PAM-Joint-v0"
    on_disk = json.loads((run / "model_card.json").read_text())
    assert on_disk["env_id"] == "PAM-Joint-v0" and on_disk["family"] == "ppo_joint"
    assert on_disk["status"] == "done" and on_disk["policy_hz"] == 100.0
    assert on_disk["held_out_env_seeds"] == [10000, 10001]
    marker = json.loads((run / "pam-train-run.json").read_text())
    assert marker["env_id"] == "PAM-Joint-v0"
    ev = pd.read_csv(run / "evaluations.csv")
    assert list(ev.columns) == ["timesteps", "wall_s", "mean_return", "mean_abs_error_mm",
                                "max_error_mm", "mean_abs_error_deg", "max_error_deg"]
    assert len(ev) >= 2
    # mm of cable at the 20 mm pulley: r * theta, the same error as the degrees
    mm_per_deg = 20.0 * math.pi / 180.0
    np.testing.assert_allclose(ev["mean_abs_error_mm"], ev["mean_abs_error_deg"] * mm_per_deg,
                               rtol=1e-4)
    np.testing.assert_allclose(card["held_out_final"]["max_error_mm"],
                               card["held_out_final"]["max_error_deg"] * mm_per_deg, rtol=1e-9)


def test_native_and_dummy_joint_vec_envs_give_the_same_numbers_over_autoresets():
    from stable_baselines3.common.vec_env import DummyVecEnv

    from pam_gym.baselines.vec_env import NativeJointVecEnv

    kw = dict(reference="random", fidelity="lab", control_hz=100.0, random_duration_s=0.3)
    native = NativeJointVecEnv(3, **kw)
    dummy = DummyVecEnv([lambda: gym.make("PAM-Joint-v0", disable_env_checker=True, **kw)] * 3)
    native.seed(7)
    dummy.seed(7)
    np.testing.assert_array_equal(native.reset(), dummy.reset())
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(100):
        a = rng.uniform(-1, 1, (3, 2)).astype(np.float32)
        o1, r1, d1, i1 = native.step(a)
        o2, r2, d2, i2 = dummy.step(a)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(d1, d2)
        for x, y in zip(i1, i2, strict=True):
            assert x.keys() == y.keys()
            for key, value in y.items():
                np.testing.assert_array_equal(x[key], value)
        ended += int(d1.sum())
    assert ended >= 6  # every env autoreset at least twice
    assert native.get_attr("joint")[0] == dummy.get_attr("joint")[0]


def test_the_same_seed_trains_the_same_weights_on_native_and_dummy_joint_envs(tmp_path):
    cfg = _write(tmp_path / "tiny.yml", TINY_PPO)
    runs = {}
    for vec in ("native", "dummy"):
        card = train("ppo", tmp_path / vec, config=cfg, seed=1, eval_freq=0, eval_episodes=1,
                     vec_env=vec)
        runs[vec] = card
    a = runs["native"].model.policy.state_dict()
    b = runs["dummy"].model.policy.state_dict()
    for key in a:
        assert np.array_equal(a[key].numpy(), b[key].numpy()), key
    assert runs["native"]["held_out_final"] == runs["dummy"]["held_out_final"]


@pytest.fixture()
def shipped_tiny(tiny_joint_run, tmp_path, monkeypatch):
    """The tiny run shipped as ppo_joint seed 3 into a policies folder of its own."""
    import pam_gym.baselines as baselines
    from pam_gym.baselines.ship import copy_run

    root = tmp_path / "policies"
    copy_run(tiny_joint_run[0], "best", root, seed_folder=True)
    monkeypatch.setattr(baselines, "POLICIES_DIR", root)
    return root


def test_a_shipped_joint_seed_loads_through_controllers_make_and_acts_on_both_valves(
        shipped_tiny):
    assert shipped_seeds("ppo_joint", shipped_tiny) == [3]
    card = json.loads((shipped_tiny / "ppo_joint" / "seed_3" / "model_card.json").read_text())
    assert card["family"] == "ppo_joint" and "mean_abs_error_deg" in card["held_out_best"]
    ctrl = controllers.make("ppo_joint")  # its lowest shipped seed
    env = gym.make("PAM-Joint-v0", reference="poly7")
    obs, _ = env.reset(seed=0)
    ctrl.reset(dt_s=env.unwrapped.dt, observation_space=env.observation_space,
               action_space=env.action_space)
    assert ctrl.decimation == 10
    for _ in range(50):
        a = ctrl.act(obs)
        assert a.shape == (2,) and a.dtype == np.float32
        assert np.all(np.abs(a) <= 1.0)
        obs, *_ = env.step(a)


def test_a_joint_batch_gives_each_joint_bit_for_bit_the_actions_it_gets_alone(shipped_tiny):
    envs = [gym.make("PAM-Joint-v0", reference=r) for r in ("poly7", "step", "sine_1hz")]
    alone = []
    for s, env in enumerate(envs):
        ctrl = controllers.make("ppo_joint")
        obs, _ = env.reset(seed=s)
        ctrl.reset(dt_s=1e-3, observation_space=env.observation_space,
                   action_space=env.action_space)
        rows = []
        for _ in range(40):
            a = ctrl.act(obs)
            rows.append((obs, a))
            obs, *_ = env.step(a)
        alone.append(rows)
    batch = controllers.make("ppo_joint")
    batch.reset_batch(3, dt_s=1e-3, observation_space=envs[0].observation_space,
                      action_space=envs[0].action_space)
    for k in range(40):
        acts = batch.act_batch(np.stack([alone[i][k][0] for i in range(3)]))
        assert acts.shape == (3, 2)
        for i in range(3):
            np.testing.assert_array_equal(acts[i], alone[i][k][1])


def test_joint_decimation_rebuilds_the_100hz_observation_at_ideal_fidelity(shipped_tiny):
    """A 1 kHz loop through the controller == the policy on a 100 Hz joint env."""
    ctrl = controllers.make("ppo_joint")
    fast = gym.make("PAM-Joint-v0", reference="sine_1hz", fidelity="ideal", control_hz=1000.0)
    slow = gym.make("PAM-Joint-v0", reference="sine_1hz", fidelity="ideal", control_hz=100.0)
    o_fast, _ = fast.reset(seed=0)
    o_slow, _ = slow.reset(seed=0)
    ctrl.reset(dt_s=1e-3, observation_space=fast.observation_space,
               action_space=fast.action_space)
    for _ in range(100):  # 1 s
        a = ctrl.act(o_fast)
        np.testing.assert_allclose(ctrl.policy_obs[0], o_slow, rtol=0, atol=1e-5)
        held = a.copy()
        for _ in range(9):
            o_fast, *_ = fast.step(a)
            a = ctrl.act(o_fast)
            np.testing.assert_array_equal(a, held)  # held for 10 ms
        o_fast, *_ = fast.step(a)
        o_slow, *_ = slow.step(held)


# --- rig and joint never mix ----------------------------------------------------------
def test_a_rig_family_is_refused_on_the_joint_and_a_joint_family_on_the_rig(shipped_tiny,
                                                                              tiny_joint_run):
    rig = gym.make("PAM-Track-v0")
    ctrl = controllers.make("ppo_joint")
    with pytest.raises(ValueError, match="'ppo_joint' is a PAM-Joint-v0 agent.*on "
                       "PAM-Track-v0 use 'ppo'"):
        ctrl.reset(dt_s=1e-3, observation_space=rig.observation_space,
                   action_space=rig.action_space)
    # the joint's model under a rig family's name: refused when built, naming the family
    with pytest.raises(ValueError, match="was trained on PAM-Joint-v0.*'ppo' is a "
                       "PAM-Track-v0 family.*controllers.make\\('ppo_joint'"):
        controllers.make("ppo", model_path=tiny_joint_run[0])


def test_a_rig_model_is_refused_by_a_joint_family_and_a_rig_agent_on_joint_spaces():
    from pam_gym.baselines.files import shipped_model_folder

    rig_model = shipped_model_folder("ppo")  # the shipped rig PPO
    with pytest.raises(ValueError, match="was trained on PAM-Track-v0.*'ppo_joint' is a "
                       "PAM-Joint-v0 family.*controllers.make\\('ppo'"):
        controllers.make("ppo_joint", model_path=rig_model)
    joint = gym.make("PAM-Joint-v0")
    ctrl = controllers.make("ppo")
    with pytest.raises(ValueError, match="'ppo' is a PAM-Track-v0 agent.*use 'ppo_joint' on "
                       "the joint"):
        ctrl.reset(dt_s=1e-3, observation_space=joint.observation_space,
                   action_space=joint.action_space)


def test_shipping_a_joint_run_into_a_rig_family_is_refused(tiny_joint_run, tmp_path):
    from pam_gym.baselines.ship import copy_run

    with pytest.raises(ValueError, match="family 'ppo' is PAM-Track-v0 agents; the run was "
                       "trained on PAM-Joint-v0.*ppo_joint"):
        copy_run(tiny_joint_run[0], "best", tmp_path / "policies", seed_folder=True,
                 family="ppo")
    assert not (tmp_path / "policies").exists()


@pytest.mark.parametrize(("line", "message"), [
    ("    error_integral: true\n", "error_integral is a PAM-Track-v0 option"),
    ("    fidelity: rig\n", "fidelity = 'rig'; PAM-Joint-v0 takes 'lab' or 'ideal'"),
    ("    payload_kg: 1.0\n", "payload_kg are not arguments of PAM-Joint-v0; valid: "),
])
def test_pam_track_v0_only_env_options_are_refused_for_the_joint(tmp_path, line, message):
    text = TINY_PPO.replace("    fidelity: lab\n", "")
    text = text.replace("    control_hz: 100.0\n", "    control_hz: 100.0\n" + line)
    cfg = _write(tmp_path / "bad.yml", text)
    with pytest.raises(ConfigError, match=message):
        load_config("ppo", cfg)


def test_the_residual_env_wrapper_is_refused_for_the_joint(tmp_path):
    text = TINY_PPO + ("  env_wrapper:\n    - pam_gym.baselines.residual.PISMCResidual:\n"
                       "        bound_v: 0.5\n")
    with pytest.raises(ConfigError, match="env_wrapper .* is a PAM-Track-v0 option"):
        load_config("ppo", _write(tmp_path / "res.yml", text))


def test_a_config_with_both_env_keys_or_a_joint_td3_is_refused(tmp_path):
    both = TINY_PPO + TINY_PPO.replace("PAM-Joint-v0", "PAM-Track-v0").replace(
        "    random_duration_s: 0.2\n", "")
    with pytest.raises(ConfigError, match="needs one top-level key.*it has both"):
        load_config("ppo", _write(tmp_path / "both.yml", both))
    with pytest.raises(ConfigError, match="no policy family is TD3 on PAM-Joint-v0; train it "
                       "with --algo ppo, sac"):
        train("td3", tmp_path / "td3", config=_write(tmp_path / "t.yml", TINY_PPO.replace(
            "  n_steps: 16\n  batch_size: 16\n  n_epochs: 1\n", "")))
    assert not (tmp_path / "td3").exists()


def test_the_joint_families_record_their_env_and_config():
    for name, algo in (("ppo_joint", "ppo"), ("sac_joint", "sac")):
        fam = get_family(name)
        assert fam.env_id == "PAM-Joint-v0" and fam.is_joint and fam.algo == algo
        assert load_config(algo, HYPERPARAMS_DIR / fam.config).env_id == "PAM-Joint-v0"
    assert all(f.env_id == "PAM-Track-v0" for f in FAMILIES.values() if not f.is_joint)


def test_pam_eval_scores_a_shipped_joint_agent_in_mm_and_degrees(shipped_tiny, tmp_path,
                                                                  capsys):
    from pam_gym.eval import cli

    out = tmp_path / "eval"
    assert cli.main(["--env", "PAM-Joint-v0", "--controller", "ppo", "pid", "--experiments",
                     "step", "--out", str(out), "--no-plots", "--no-progress"]) == 0
    frame = pd.read_csv(out / "results.csv")
    assert sorted(set(frame["controller"])) == ["pid_joint", "ppo_joint@3"]
    row = frame[frame["controller"] == "ppo_joint@3"].iloc[0]
    assert row["status"] == "ok"
    # the same steady-state error in mm of cable at the 20 mm pulley and in degrees
    assert row["ss_error_deg"] == pytest.approx(row["ss_error_mm"] * 180.0 / (20.0 * math.pi),
                                                rel=1e-9)
    assert "ppo_joint@3" in capsys.readouterr().out
