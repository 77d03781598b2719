# SAC on PAM-Track-v0, in rl-zoo3's hyperparameter format (the same file drives pam-train
# and `python -m rl_zoo3.train --algo sac --env PAM-Track-v0 --gym-packages pam_gym
# --conf-file baselines/hyperparams/sac.yml`).
#
# - control_hz 100 (gamma 0.99 spans ~1 s, the pressure dynamics' time scale; the policy
#   controller decimates the harness's 1 kHz loop, baselines/policy.py).
# - random references, lab fidelity, nominal plant, 10 s episodes (1000 steps).
# - no VecNormalize: the env's observation is already scaled to order one by fixed
#   scales, and a replay buffer is best fed a fixed input scaling (running statistics
#   would shift the meaning of stored observations as they change).
# - gSDE exploration (smooth, state-dependent noise) with log_std_init -3, as rl-zoo3
#   uses for SAC on continuous control: white action noise at 100 Hz would be mostly
#   chatter, which the reward's (a - a_prev)^2 term punishes.
# - train_freq 8 / gradient_steps 8 (one gradient step per env step, batched; the gSDE
#   noise matrix is resampled once per 8-step rollout).
# - small nets [64, 64].
# - n_timesteps 1.5e5: the shipped run's budget (~19 min on the shared 2-core machine,
#   ~80-250 steps/s); its best held-out checkpoint came at 120k steps.
PAM-Track-v0:
  n_timesteps: !!float 1.5e5
  policy: 'MlpPolicy'
  n_envs: 1
  env_kwargs:
    reference: random
    fidelity: lab
    control_hz: 100.0
  learning_rate: !!float 7.3e-4
  buffer_size: 300000
  batch_size: 256
  ent_coef: 'auto'
  gamma: 0.99
  tau: 0.01
  train_freq: 8
  gradient_steps: 8
  learning_starts: 10000
  use_sde: true
  policy_kwargs: "dict(log_std_init=-3, net_arch=[64, 64])"
