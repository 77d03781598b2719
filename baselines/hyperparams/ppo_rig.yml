# PPO on the rig tier with domain randomisation, for the five shipped seeds of
# baselines/policies/ppo_rig/seed_<s>/ (pam-train --algo ppo --config
# baselines/hyperparams/ppo_rig.yml --seeds 0-4 ...; docs/rl_rig.md). Every choice is
# ppo_integral.yml's (the lab family's five seeds, docs/rl.md), so that the two families
# differ in the plant they trained on and in the budget, nothing else:
# - fidelity: rig and params: rig_calibrated: the rig tier (braid hysteresis, guide
#   friction, the line, heat transfer, valve dead band and leaks, I/O latency;
#   docs/model.md#the-rig-tier) around its calibrated plant (docs/calibration.md), the
#   plant the classical controllers' rig studies sample around (docs/robustness.md).
# - randomize: true: every episode is a plant drawn from the env's documented ranges
#   (pam_gym.randomization: payload, stiffness, supply, discharge coefficient,
#   temperature and sensor noise around rig_calibrated, and every rig element's own
#   ranges), from each env's own seeded generator, so a seed trains the same weights
#   every time. The agent cannot know which plant it meets; it must be robust to all.
#   The held-out evaluations (env seeds 10000, ...) draw their plants the same way, so
#   the shipped checkpoint is chosen on randomised rig plants too.
# Kept from ppo_integral.yml, for the same reasons:
# - error_integral: true: the observation's tenth field is the running integral of the
#   measured error (pam_gym.observation), the integral action PISMC and PID have; on the
#   rig it also has to cancel the valve's null offset and leaks, which a plant draw moves.
# - random_max_rest_s: 10 and random_duration_s: 15: rests as long as poly7_rest's.
# - the native vector env, 32 envs of 128 steps (rollouts of 4096 steps), batch 512,
#   5 epochs: the same gradient work per env step as the lab seeds.
# Changed for the rig's cost:
# - n_timesteps 1.0e6, not 1.6e6: the rig tier's kernel integrates its envs one at a
#   time, and a randomised rig plant takes more sub-steps, so an env step costs about as
#   much again as all of PPO's other work per step (the seeds' steps/s against the lab
#   seeds', from their model cards: docs/rl_rig.md); 1.0 M steps keeps a seed within
#   the project's 5 minutes on a quiet core, as the lab seeds' 1.6 M do there.
PAM-Track-v0:
  n_timesteps: !!float 1.0e6
  policy: 'MlpPolicy'
  n_envs: 32
  env_kwargs:
    reference: random
    fidelity: rig
    params: rig_calibrated
    randomize: true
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
