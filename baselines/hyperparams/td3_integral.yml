# TD3 on PAM-Track-v0 with integral action and long rests, for the five shipped seeds of
# baselines/policies/td3/seed_<s>/ (pam-train --algo td3 --config
# baselines/hyperparams/td3_integral.yml --seeds 0-4 ...). The same choices as td3.yml
# (docs/rl.md: 100 Hz, no VecNormalize, Gaussian action noise of std 0.1, [64, 64] nets,
# its learning rate, batch, tau and buffer) except:
# - error_integral: true, random_max_rest_s: 10 and random_duration_s: 15, as
#   ppo_integral.yml: the running integral of the measured error in the observation (the
#   integral action PISMC and PID have) and random references resting up to 10 s (the
#   paper's poly7_rest rests 10 s), in 15 s episodes that hold them.
# - the native vector env with 16 envs, and a replay ratio of 1/4: 4 gradient steps per
#   vector step of 16 env steps. td3.yml does one gradient step per env step with one env
#   (250k steps, 22.6 min): the gradient steps are most of TD3's cost (the native env
#   steps all 16 envs in one compiled call), so a quarter of them per env step, over more
#   varied env steps (16 references at once), is what fits a seed in a few minutes.
#   (pam-train gives TD3 one NormalActionNoise of the action's shape; SB3's off-policy
#   setup wraps it in a VectorizedActionNoise when the env has more than one env
#   (OffPolicyAlgorithm._setup_learn), so each of the 16 envs draws its own noise.)
# - learning_starts 10000 env steps (625 vector steps of random actions) as td3.yml.
# - no VecNormalize, as td3.yml (unlike sac_integral.yml): the pilot of this file (100k
#   env steps, seed 0, 351 s on the shared machine) held poly7_rest with 0.074 mm
#   steady-state error on the raw observation (the single TD3 agent: 0.208 mm), its
#   held-out mean |error| falling from 0.22 mm at 20k env steps to 0.11 mm at 100k.
# - n_timesteps 1e5: 22.5k gradient steps after the 10k random steps, the pilot's budget.
PAM-Track-v0:
  n_timesteps: !!float 1e5
  policy: 'MlpPolicy'
  n_envs: 16
  env_kwargs:
    reference: random
    fidelity: lab
    control_hz: 100.0
    error_integral: true
    random_max_rest_s: 10.0
    random_duration_s: 15.0
  learning_rate: !!float 1e-3
  buffer_size: 300000
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 4
  learning_starts: 10000
  noise_type: 'normal'
  noise_std: 0.1
  policy_kwargs: "dict(net_arch=[64, 64])"
