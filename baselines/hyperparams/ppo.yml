# PPO on PAM-Track-v0, in rl-zoo3's hyperparameter format (the same file drives pam-train
# and `python -m rl_zoo3.train --algo ppo --env PAM-Track-v0 --gym-packages pam_gym
# --conf-file baselines/hyperparams/ppo.yml`).
#
# What was chosen and why (shared by ppo/sac/td3, see docs/rl.md):
# - control_hz 100: the agent acts every 10 ms. gamma = 0.99 then looks ~1 s ahead, the
#   time scale of the pressure dynamics (10-90 % fill 0.25 s, vent 0.44 s); at the rig's
#   1 kHz the same gamma would see only 0.1 s. At evaluation (1 kHz) the policy controller
#   decimates: it acts every 10th call, holds its action, and rebuilds the 100 Hz
#   observation (baselines/policy.py).
# - random references only (the five evaluation experiments are never trained on),
#   lab fidelity (valve lag, sensor noise), nominal plant, 10 s episodes.
# - observation: already scaled to order one by the env. PPO keeps rl-zoo3's usual
#   VecNormalize (obs + reward): the reward (-|e| in mm per step) spans -20..0 and the
#   value function learns far better on a normalised return; the obs statistics are
#   shipped with the model (vecnormalize.pkl).
# - action smoothness: the reward's chatter term -0.05 (a - a_prev)^2 is left as the env
#   defines it; gSDE (state-dependent exploration, resampled every 4 steps) explores
#   with smooth, low-frequency actions instead of white noise the valve cannot follow.
# - small nets [64, 64] (a few hundred kB per model).
# - n_timesteps 3e6: the shipped run's budget (~16 min on the shared 2-core machine);
#   its best held-out checkpoint came at 1.05M steps.
PAM-Track-v0:
  n_timesteps: !!float 3e6
  policy: 'MlpPolicy'
  n_envs: 8
  env_kwargs:
    reference: random
    fidelity: lab
    control_hz: 100.0
  normalize: true
  n_steps: 512
  batch_size: 256
  gamma: 0.99
  gae_lambda: 0.95
  n_epochs: 10
  ent_coef: 0.0
  learning_rate: !!float 3e-4
  clip_range: 0.2
  max_grad_norm: 0.5
  vf_coef: 0.5
  use_sde: true
  sde_sample_freq: 4
  policy_kwargs: "dict(log_std_init=-2, ortho_init=False, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
