"""Batched evaluation (pam_gym.eval.batched, runner.run_episodes, and the suite and
studies on top): every rig's trace is bit for bit the scalar loop's, failures stay with
their rig, and the results do not depend on the batch size."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from pam_gym.lab import LabConfig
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
