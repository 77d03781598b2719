# TD3 on PAM-Track-v0, in rl-zoo3's hyperparameter format (the same file drives pam-train
# and `python -m rl_zoo3.train --algo td3 --env PAM-Track-v0 --gym-packages pam_gym
# --conf-file baselines/hyperparams/td3.yml`).
#
# - control_hz 100 (gamma 0.99 spans ~1 s, the pressure dynamics' time scale; the policy
#   controller decimates the harness's 1 kHz loop, baselines/policy.py).
# - random references, lab fidelity, nominal plant, 10 s episodes (1000 steps).
# - no VecNormalize: the observation is already scaled to order one by fixed scales,
#   which suits a replay buffer.
# - exploration: Gaussian action noise of std 0.1 (rl-zoo3's TD3 default). TD3 has no
#   gSDE; the chatter this noise causes while exploring is punished by the reward's
#   (a - a_prev)^2 term, but the deterministic policy that is evaluated is noise-free.
# - small nets [64, 64].
# - n_timesteps 2.5e5: the shipped run's budget (~23 min on the shared 2-core machine);
#   its best held-out checkpoint came at 60k steps, later ones were not better.
PAM-Track-v0:
  n_timesteps: !!float 2.5e5
  policy: 'MlpPolicy'
  n_envs: 1
  env_kwargs:
    reference: random
    fidelity: lab
    control_hz: 100.0
  learning_rate: !!float 1e-3
  buffer_size: 300000
  batch_size: 256
  gamma: 0.99
  tau: 0.005
  train_freq: 1
  gradient_steps: 1
  learning_starts: 10000
  noise_type: 'normal'
  noise_std: 0.1
  policy_kwargs: "dict(net_arch=[64, 64])"
