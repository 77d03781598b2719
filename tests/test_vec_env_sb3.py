"""NativeVecEnv: the native vector env as an SB3 VecEnv, held to DummyVecEnv of scalar envs.

The claims of :mod:`pam_gym.baselines.vec_env` and of ``pam-train --n-envs/--vec-env/
--seeds`` (docs/rl.md): bit for bit the observations, rewards, dones and infos of
``DummyVecEnv`` over scalar ``PAM-Track-v0`` envs with the same seeds, across
terminations, truncations at different steps and fresh resets; SB3's wrappers and
callbacks on top; PPO and SAC training to the very same weights on either.
"""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import yaml

pytest.importorskip("stable_baselines3")

import torch  # noqa: E402
from stable_baselines3 import PPO, SAC  # noqa: E402
from stable_baselines3.common.env_util import make_vec_env  # noqa: E402
from stable_baselines3.common.vec_env import (  # noqa: E402
    DummyVecEnv,
    VecCheckNan,
    VecMonitor,
    VecNormalize,
)

import pam_gym  # noqa: E402, F401
from pam_gym.baselines.config import NATIVE_WRAPPER, ConfigError, default_config_path  # noqa: E402
from pam_gym.baselines.train import (  # noqa: E402
    MAX_SEEDS,
    RUN_MARKER,
    main,
    parse_seeds,
    train,
)
from pam_gym.baselines.vec_env import NativeVecEnv, make_native_vec_env  # noqa: E402
from pam_gym.references import random_reference  # noqa: E402

# A soft spring (k = 100 N/m) lets a muscle driven hard leave the physical range, so
# episodes terminate as well as truncate, at different steps in different envs.
SOFT = {"k": 100.0}
KW = {"control_hz": 100.0, "random_duration_s": 1.0, "params": SOFT}


def _dummy(n: int, **kwargs) -> DummyVecEnv:
    return DummyVecEnv([lambda: gym.make("PAM-Track-v0", disable_env_checker=True, **kwargs)
                        for _ in range(n)])


def _same_info(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key, va in a.items():
        vb = b[key]
        if isinstance(va, np.ndarray):
            assert va.dtype == vb.dtype and np.array_equal(va, vb), key
        else:
            assert type(va) is type(vb) and va == vb, (key, va, vb)


def _same_step(d, v) -> None:
    for k in range(3):  # obs, rewards, dones: dtype and every bit
        assert d[k].dtype == v[k].dtype and d[k].shape == v[k].shape
        assert np.array_equal(d[k], v[k])
    assert len(d[3]) == len(v[3])
    for a, b in zip(d[3], v[3], strict=True):
        _same_info(a, b)


def test_steps_match_dummy_vec_env_bit_for_bit_over_terminations_truncations_and_resets():
    n = 5
    dummy, native = _dummy(n, **KW), NativeVecEnv(n, **KW)
    rng = np.random.default_rng(0)
    counts = {"terminated": 0, "truncated": 0, "partial": 0}

    def run(steps: int) -> None:
        for _ in range(steps):
            a = rng.uniform(-0.1, 1.0, (n, 1)).astype(np.float32)
            d, v = dummy.step(a), native.step(a)
            _same_step(d, v)
            for i in np.flatnonzero(v[2]):
                cut = v[3][i]["TimeLimit.truncated"]
                counts["truncated" if cut else "terminated"] += 1
                assert v[3][i]["terminal_observation"].shape == (9,)
                _same_info(dummy.reset_infos[i], native.reset_infos[i])
            counts["partial"] += int(0 < v[2].sum() < n)

    for env in (dummy, native):
        env.seed(3)
    assert np.array_equal(dummy.reset(), native.reset())
    for a, b in zip(dummy.reset_infos, native.reset_infos, strict=True):
        _same_info(a, b)
    run(250)
    # References of different lengths per env, through SB3's per-env options.
    refs = [random_reference(np.random.default_rng(i), 0.2 + 0.05 * i) for i in range(n)]
    for env in (dummy, native):
        env.set_options([{"reference": r} for r in refs])
    assert np.array_equal(dummy.reset(), native.reset())  # no seed: the streams go on
    run(150)
    assert counts["terminated"] > 0 and counts["truncated"] > 0 and counts["partial"] > 0, counts
    kept = [r.duration_s for r in native.get_attr("reference")]  # for later episodes too
    assert kept == [r.duration_s for r in dummy.get_attr("reference")]
    assert kept == [r.duration_s for r in refs]


def test_episodes_longer_than_a_noise_block_match_dummy_vec_env_bit_for_bit():
    from pam_gym.kernel import NOISE_BLOCK

    kw = {"control_hz": 100.0, "random_duration_s": 6.0}  # 600 steps > NOISE_BLOCK
    dummy, native = _dummy(3, **kw), NativeVecEnv(3, **kw)
    for env in (dummy, native):
        env.seed(21)
    assert np.array_equal(dummy.reset(), native.reset())
    rng = np.random.default_rng(1)
    steps, ended = 0, False
    while not ended and steps < 700:
        a = rng.uniform(-1.0, 1.0, (3, 1)).astype(np.float32)
        d, v = dummy.step(a), native.step(a)
        _same_step(d, v)
        steps += 1
        ended = bool(v[2].any())
    assert steps == round(6.0 * 100) > NOISE_BLOCK and v[2].all()  # refilled mid-episode
    assert all(info["TimeLimit.truncated"] for info in v[3])
    for _ in range(20):  # and on into the next episodes
        a = rng.uniform(-1.0, 1.0, (3, 1)).astype(np.float32)
        _same_step(dummy.step(a), native.step(a))


def test_the_same_seed_gives_the_same_numbers_and_another_seed_others():
    def rollout(seed: int) -> list[np.ndarray]:
        env = NativeVecEnv(3, control_hz=100.0, random_duration_s=0.2)
        env.seed(seed)
        out = [env.reset()]
        for _ in range(50):
            obs, rew, _, _ = env.step(np.full((3, 1), 0.3, np.float32))
            out += [obs, rew]
        return out

    a, b, c = rollout(11), rollout(11), rollout(12)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[0], c[0])


def test_seeds_for_some_envs_only_are_refused_naming_the_fix():
    env = NativeVecEnv(3)
    env._seeds = [1, None, 3]
    with pytest.raises(ValueError, match=r"seed\(s\)"):
        env.reset()


def test_unknown_reset_options_are_refused():
    env = NativeVecEnv(2)
    env.set_options({"noise": 0.0})
    with pytest.raises(ValueError, match="unknown reset option"):
        env.reset()


def test_vec_monitor_vec_normalize_and_vec_check_nan_wrap_it():
    venv = VecCheckNan(VecNormalize(VecMonitor(NativeVecEnv(2, **KW))), raise_exception=True)
    venv.seed(0)
    venv.reset()
    returns = np.zeros(2)
    episodes = []
    for _ in range(80):
        _, _, dones, infos = venv.step(np.full((2, 1), 0.8, np.float32))
        raw = venv.venv.get_original_reward()
        returns += raw
        for i in np.flatnonzero(dones):
            episodes.append((infos[i]["episode"]["r"], returns[i]))
            returns[i] = 0.0
    assert episodes
    for logged, summed in episodes:
        assert logged == pytest.approx(summed, rel=1e-5)


def test_get_attr_gives_each_env_what_its_scalar_env_holds():
    dummy, native = _dummy(3, **KW), NativeVecEnv(3, **KW)
    for env in (dummy, native):
        env.seed(5)
        env.reset()
    for name in ("params", "lab"):
        assert dummy.get_attr(name) == native.get_attr(name)
    for rd, rn in zip(dummy.get_attr("reference"), native.get_attr("reference"), strict=True):
        assert np.array_equal(rd.coefs, rn.coefs) and rd.duration_s == rn.duration_s
    assert native.get_attr("observation_space", [1]) == dummy.get_attr("observation_space", [1])
    assert native.get_attr("render_mode") == [None] * 3
    assert native.env_is_wrapped(gym.Wrapper) == [False] * 3
    with pytest.raises(AttributeError):
        native.get_attr("no_such_attribute")


def test_set_attr_and_env_method_act_on_all_envs_or_refuse():
    native = NativeVecEnv(3)
    native.set_attr("custom_flag", 7)
    assert native.get_attr("custom_flag") == [7, 7, 7]
    with pytest.raises(ValueError, match="indices=None"):
        native.set_attr("custom_flag", 1, indices=[0])
    with pytest.raises(ValueError, match="set_options"):
        native.set_attr("reference", "step")
    with pytest.raises(ValueError, match="reset"):
        native.env_method("reset")
    drawn = NativeVecEnv(3, render_mode="rgb_array")
    drawn.reset()
    frames = drawn.env_method("render")  # called once; its result given for each env
    assert len(frames) == 3 and frames[0] is frames[1] is frames[2]
    assert len(frames[0]) == 3 and frames[0][0].shape == (400, 720, 3)
    drawn.close()
    with pytest.raises(IndexError):
        native.get_attr("params", indices=[3])


def test_render_tiles_the_frames_of_the_first_envs():
    native = NativeVecEnv(2, render_mode="rgb_array", control_hz=100.0)
    native.reset()
    native.step(np.zeros((2, 1), np.float32))
    frames = native.get_images()
    assert len(frames) == 2 and frames[0].shape == (400, 720, 3)
    tiled = native.render(mode="rgb_array")
    assert tiled.ndim == 3 and tiled.shape[2] == 3 and tiled.size >= 2 * frames[0].size
    native.close()


def _weights(model) -> np.ndarray:
    return torch.cat([p.detach().flatten() for p in model.policy.parameters()]).numpy()


def _factory(**kwargs):
    return gym.make("PAM-Track-v0", disable_env_checker=True, **kwargs)


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_an_agent_trains_to_the_same_weights_on_the_native_env_as_on_dummy_vec_env(algo):
    kw = {"control_hz": 100.0, "random_duration_s": 0.5}
    torch.set_num_threads(1)

    def run(native: bool):
        env = (make_native_vec_env(2, seed=0, env_kwargs=kw) if native else
               make_vec_env(_factory, n_envs=2, seed=0, env_kwargs=kw))
        env = VecNormalize(env, gamma=0.99)
        if algo == "ppo":
            model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=2, seed=0,
                        device="cpu", use_sde=True, sde_sample_freq=4)
        else:
            model = SAC("MlpPolicy", env, learning_starts=50, train_freq=8, gradient_steps=8,
                        batch_size=32, seed=0, device="cpu", use_sde=True)
        model.learn(300)
        return _weights(model), env.obs_rms.mean.copy(), model.num_timesteps

    (wd, md, nd), (wn, mn, nn_) = run(False), run(True)
    assert nd == nn_ >= 300
    assert np.array_equal(wd, wn) and np.array_equal(md, mn)


def test_checkpoints_and_eval_callback_run_on_it_and_a_checkpoint_reloads(tmp_path):
    from stable_baselines3.common.callbacks import CheckpointCallback, EvalCallback

    kw = {"control_hz": 100.0, "random_duration_s": 0.5}
    env = VecNormalize(make_native_vec_env(4, seed=0, env_kwargs=kw))
    eval_env = VecNormalize(make_native_vec_env(2, seed=100, env_kwargs=kw), training=False,
                            norm_reward=False)
    model = PPO("MlpPolicy", env, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    ckpt = CheckpointCallback(save_freq=32, save_path=str(tmp_path), name_prefix="m",
                              save_vecnormalize=True)
    evaluate = EvalCallback(eval_env, n_eval_episodes=2, eval_freq=32, log_path=str(tmp_path),
                            best_model_save_path=str(tmp_path), warn=True)
    model.learn(256, callback=[ckpt, evaluate])
    zips = sorted(tmp_path.glob("m_*_steps.zip"))
    assert zips and (tmp_path / "best_model.zip").is_file()
    assert np.load(tmp_path / "evaluations.npz")["results"].shape[1] == 2
    model.save(tmp_path / "final.zip")
    env.save(str(tmp_path / "final.pkl"))
    obs = np.random.default_rng(0).uniform(-1, 1, (4, 9)).astype(np.float32)
    for zip_path, pkl in [(tmp_path / "final.zip", tmp_path / "final.pkl"),
                          *[(z, z.with_name(z.name.replace("m_", "m_vecnormalize_")
                                            .replace(".zip", ".pkl"))) for z in zips]]:
        stats = VecNormalize.load(str(pkl), make_native_vec_env(4, seed=1, env_kwargs=kw))
        loaded = PPO.load(zip_path, env=stats, device="cpu")
        action = loaded.predict(stats.normalize_obs(obs), deterministic=True)[0]
        assert action.shape == (4, 1)
        if zip_path.name == "final.zip":
            expected = model.predict(env.normalize_obs(obs), deterministic=True)[0]
            assert np.array_equal(action, expected)
    loaded.learn(128, reset_num_timesteps=False)  # training goes on from a checkpoint
    assert loaded.num_timesteps > steps_of(zips[-1])


def steps_of(path: Path) -> int:
    """Env steps of an SB3 checkpoint ``<prefix>_<n>_steps.zip``."""
    return int(path.stem.split("_")[-2])


# --- pam-train --------------------------------------------------------------------------
def _tiny_ppo(folder: Path, **extra) -> Path:
    doc = yaml.safe_load(default_config_path("ppo").read_text())
    doc["PAM-Track-v0"].update({"n_envs": 2, "n_steps": 64, "batch_size": 64, "n_epochs": 1,
                                **extra})
    doc["PAM-Track-v0"]["env_kwargs"]["random_duration_s"] = 1.0
    path = folder / "ppo_tiny.yml"
    path.write_text(yaml.safe_dump(doc))
    return path


def test_pam_train_native_and_dummy_train_the_same_model(tmp_path):
    from pam_gym.baselines.policy import _load_model

    cfg = _tiny_ppo(tmp_path)
    cards = {}
    for kind in ("native", "dummy"):
        cards[kind] = train("ppo", tmp_path / kind, timesteps=256, config=cfg, eval_freq=0,
                            eval_episodes=1, checkpoint_freq=10_000, vec_env=kind)
    assert cards["native"]["vec_env"] == "native" and cards["dummy"]["vec_env"] == "dummy"
    a = _load_model("ppo", tmp_path / "native" / "model.zip")
    b = _load_model("ppo", tmp_path / "dummy" / "model.zip")
    assert np.array_equal(_weights(a), _weights(b))
    assert cards["native"]["held_out_final"] == cards["dummy"]["held_out_final"]


def test_pam_train_n_envs_overrides_the_config_and_is_recorded(tmp_path):
    card = train("ppo", tmp_path / "r", timesteps=192, config=_tiny_ppo(tmp_path), seed=4,
                 eval_freq=0, eval_episodes=1, checkpoint_freq=10_000, n_envs=3)
    assert card["n_envs"] == 3 and card["training_env_seeds"] == [4, 5, 6]
    assert card["timesteps_done"] == 192  # n_steps 64 x 3 envs


def test_a_config_naming_another_vec_env_wrapper_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="vec_env_wrapper"):
        train("ppo", tmp_path / "r", config=_tiny_ppo(tmp_path, vec_env_wrapper="x.Y"))
    assert not (tmp_path / "r").exists()
    with pytest.raises(ConfigError, match="--vec-env dummy"):
        train("ppo", tmp_path / "r", vec_env="dummy",
              config=_tiny_ppo(tmp_path, vec_env_wrapper=NATIVE_WRAPPER))


@pytest.mark.parametrize("text, seeds", [("0-4", [0, 1, 2, 3, 4]), ("0,3,7", [0, 3, 7]),
                                         ("0-2,5", [0, 1, 2, 5]), ("9", [9])])
def test_seed_lists_read_ranges_and_lists(text, seeds):
    assert parse_seeds(text) == seeds


@pytest.mark.parametrize("text, why", [("4-0", "backwards"), ("1,1", "twice"),
                                       ("a", "not an integer"), ("", "not a seed list"),
                                       (f"0-{MAX_SEEDS}", "more than"), ("-1", "not an integer")])
def test_bad_seed_lists_are_refused_naming_the_value(text, why):
    with pytest.raises(ValueError, match=why):
        parse_seeds(text)


def test_pam_train_seeds_trains_one_folder_per_seed_and_overwrites_nothing(tmp_path, capsys):
    out = tmp_path / "runs"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    args = ["--algo", "ppo", "--seeds", "0,2", "--out", str(out), "--timesteps", "128",
            "--config", str(_tiny_ppo(tmp_path)), "--eval-freq", "0", "--eval-episodes", "1",
            "--no-progress"]
    assert main(args) == 0
    printed = capsys.readouterr().out
    for s in (0, 2):
        run = out / f"seed_{s}"
        card = json.loads((run / "model_card.json").read_text())
        assert card["seed"] == s and card["training_env_seeds"] == [s, s + 1]
        assert json.loads((run / RUN_MARKER).read_text())["written_by"] == "pam-train"
        assert f"seed {s} done" in printed and str(run) in printed
    assert (out / "notes.txt").read_text() == "mine"
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*")}
    with pytest.raises(SystemExit) as stop:  # seed_2 holds a run: refused before seed 1
        main([*args[:3], "1-2", *args[4:]])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "seed_2" in err and "--force" in err
    assert not (out / "seed_1").exists()
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*")} == before


def test_pam_train_seeds_and_seed_together_are_refused(tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        main(["--algo", "ppo", "--seed", "1", "--seeds", "0-1", "--out", str(tmp_path / "o")])
    assert stop.value.code == 2
    assert "not allowed with" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_ctrl_c_in_a_seeds_run_keeps_the_finished_seeds_and_checkpoints_the_stopped_one(
        tmp_path, monkeypatch, capsys):
    from stable_baselines3.common.callbacks import BaseCallback

    import pam_gym.baselines.train as bt

    class InterruptSeed1(BaseCallback):
        def _on_step(self) -> bool:
            if self.model.seed == 1 and self.num_timesteps >= 64:
                raise KeyboardInterrupt
            return True

    real = bt._callbacks
    monkeypatch.setattr(bt, "_callbacks", lambda *a, **k: [*real(*a, **k), InterruptSeed1()])
    out = tmp_path / "runs"
    code = main(["--algo", "ppo", "--seeds", "0-2", "--out", str(out), "--timesteps", "256",
                 "--config", str(_tiny_ppo(tmp_path)), "--eval-freq", "0",
                 "--eval-episodes", "1", "--no-progress"])
    assert code == 130
    err = capsys.readouterr().err
    assert "at seed 1; seed(s) 0 finished" in err
    assert json.loads((out / "seed_0" / "model_card.json").read_text())["status"] == "done"
    stopped = json.loads((out / "seed_1" / "model_card.json").read_text())
    assert stopped["status"] == "interrupted" and stopped["checkpoint"] in err
    assert not (out / "seed_2").exists()


# torch's thread count set (and read) before numba's pool starts: the order in which a
# plain torch.set_num_threads(1) is lost once the env steps in parallel.
_THREADS_PROBE = """
import torch
torch.set_num_threads(1)
torch.get_num_threads()
import numpy as np
from pam_gym.baselines.vec_env import NativeVecEnv, pin_torch_threads
{setup}
env = NativeVecEnv(8, num_threads=2)  # a parallel step: numba's pool starts here at latest
env.reset()
env.step(np.zeros((8, 1), np.float32))
print(torch.get_num_threads())
"""


@pytest.mark.parametrize("setup, threads", [("pass", "2"), ("pin_torch_threads(1)", "1")])
def test_pin_torch_threads_keeps_torch_on_one_thread_once_numba_runs_in_parallel(setup,
                                                                                 threads):
    import os
    import subprocess
    import sys

    env = {**os.environ, "NUMBA_NUM_THREADS": "2"}
    proc = subprocess.run([sys.executable, "-c", _THREADS_PROBE.format(setup=setup)],
                          capture_output=True, text=True, timeout=300, env=env)
    assert proc.returncode == 0, proc.stderr[-1500:]
    assert proc.stdout.split()[-1] == threads


def test_without_the_rl_extra_the_module_and_the_throughput_command_name_the_install():
    import subprocess
    import sys

    body = """
import sys
for name in ("torch", "stable_baselines3", "rl_zoo3"):
    sys.modules[name] = None
try:
    import pam_gym.baselines.vec_env
except ImportError as err:
    print("ImportError:", err)
from pam_gym.baselines.throughput import main
sys.exit(main([]))
"""
    proc = subprocess.run([sys.executable, "-c", body], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 2
    hint = 'pip install "pam-gym[rl]"'
    assert proc.stdout.startswith("ImportError: pam_gym.baselines.vec_env needs")
    assert hint in proc.stdout
    assert proc.stderr.count("\n") == 1 and hint in proc.stderr and "Traceback" not in proc.stderr


def test_a_config_naming_the_native_wrapper_trains_on_the_native_env(tmp_path):
    card = train("ppo", tmp_path / "r", timesteps=128, eval_freq=0, eval_episodes=1,
                 checkpoint_freq=10_000,
                 config=_tiny_ppo(tmp_path, vec_env_wrapper=NATIVE_WRAPPER))
    assert card["vec_env"] == "native" and card["status"] == "done"


def test_the_throughput_command_prints_both_sides_and_their_ratio(capsys):
    from pam_gym.baselines.throughput import ROLLOUT
    from pam_gym.baselines.throughput import main as throughput

    assert throughput(["--rounds", "1", "--rollouts", "1"]) == 0
    out = capsys.readouterr().out.splitlines()
    rows = {line.split()[0]: line.split() for line in out if "|" in line}
    assert rows["dummy"][1:4] == ["8", "512", str(ROLLOUT)]
    assert rows["native"][1:4] == ["64", "64", str(ROLLOUT)]
    ratio = float(out[-1].split(": ")[1].split("x")[0])
    assert ratio == pytest.approx(float(rows["native"][4]) / float(rows["dummy"][4]),
                                  rel=0.01)


def test_the_throughput_command_refuses_an_env_count_that_does_not_divide_the_rollout(
        capsys):
    from pam_gym.baselines.throughput import main as throughput

    with pytest.raises(SystemExit) as stop:
        throughput(["--native-envs", "48"])
    assert stop.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "48 envs do not divide" in err
