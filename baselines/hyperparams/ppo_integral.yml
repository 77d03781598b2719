# PPO on PAM-Track-v0 with integral action and long rests, for the five shipped seeds of
# baselines/policies/ppo/seed_<s>/ (pam-train --algo ppo --config
# baselines/hyperparams/ppo_integral.yml --seeds 0-4 ...). The same choices as ppo.yml
# (docs/rl.md) except:
# - error_integral: true: the observation's tenth field is the running integral of the
#   measured error (pam_gym.observation), the integral action PISMC and PID have.
# - random_max_rest_s: 10 and random_duration_s: 15: the random "moves" references rest
#   up to 10 s (the paper's poly7_rest rests 10 s), in 15 s episodes that hold them.
# - the native vector env, 32 envs of 128 steps (a rollout of 4096 steps, as the
#   throughput comparison of docs/rl.md), batch 512 and 5 epochs: a quarter of ppo.yml's
#   gradient work per env step, so that a seed trains in a few minutes on a 2-core machine.
PAM-Track-v0:
  n_timesteps: !!float 1.6e6
  policy: 'MlpPolicy'
  n_envs: 32
  env_kwargs:
    reference: random
    fidelity: lab
    control_hz: 100.0
    error_integral: true
    random_max_rest_s: 10.0
    random_duration_s: 15.0
  normalize: true
  n_steps: 128
  batch_size: 512
  gamma: 0.99
  gae_lambda: 0.95
  n_epochs: 5
  ent_coef: 0.0
  learning_rate: !!float 3e-4
  clip_range: 0.2
  max_grad_norm: 0.5
  vf_coef: 0.5
  use_sde: true
  sde_sample_freq: 4
  policy_kwargs: "dict(log_std_init=-2, ortho_init=False, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
