# Residual RL on PISMC (the pismc+ppo family, pam_gym.baselines.residual): PPO adds a
# bounded correction to the paper's PISMC, which runs at 1 kHz at its registry gains.
# pam-train --algo ppo --config baselines/hyperparams/pismc_ppo.yml --seeds 0-4 --out runs/pismc+ppo
# The same file trains under rl-zoo3 (python -m rl_zoo3.train --algo ppo --env PAM-Track-v0
# --gym-packages pam_gym --conf-file baselines/hyperparams/pismc_ppo.yml): env_wrapper is
# rl-zoo3's own key.
# - env_wrapper: the residual. The policy acts at policy_hz = 100 Hz (as the other agents;
#   gamma 0.99 looks ~1 s ahead) and its action a in [-1, 1] adds bound_v * a volts to
#   PISMC's command, held for 10 ms; bound_v 0.5 V is a fifth of the valve's range, so
#   the policy can shape the command but never take the valve away from PISMC.
#   error_integral false: PISMC already holds a position (its own integral action); the
#   policy's observation is the nine fields at 100 Hz plus PISMC's command.
# - env_kwargs: the 1 kHz env PISMC runs in (control_hz 1000, the harness's rate; no
#   error_integral: PISMC reads the nine-field observation). Random references, lab
#   fidelity, 10 s episodes; the rests of ppo.yml (PISMC holds rests).
# - the native vector env (pam-train: ResidualVecEnv), 16 envs of 128 steps (a rollout of
#   2048 policy steps = 20480 env steps at 1 kHz), batch 512, 5 epochs; the rest as
#   ppo_integral.yml. log_std_init -1: the correction explores at about a third of its
#   bound.
# - n_timesteps 4e5 policy steps (4e6 env steps at 1 kHz): the budget of the shipped seeds,
#   a few minutes each on a 2-core machine.
PAM-Track-v0:
  n_timesteps: !!float 4e5
  policy: 'MlpPolicy'
  n_envs: 16
  env_kwargs:
    reference: random
    fidelity: lab
    control_hz: 1000.0
  env_wrapper:
    - pam_gym.baselines.residual.PISMCResidual:
        bound_v: 0.5
        policy_hz: 100.0
        error_integral: false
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
  policy_kwargs: "dict(log_std_init=-1, ortho_init=False, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
