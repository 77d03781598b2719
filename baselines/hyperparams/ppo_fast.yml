# PPO on PAM-Track-v0 chosen for WALL TIME on this project's 2-core machine (torch on one
# thread, the native vector env on one numba thread): the default config of
# `python -m pam_gym.baselines.time_to_target` (docs/time_to_target.md), which trains
# until the agent's held-out max error reaches PISMC's. The same file trains with
# pam-train (`pam-train --algo ppo --config baselines/hyperparams/ppo_fast.yml`) and
# rl-zoo3. What differs from ppo_integral.yml (the five shipped seeds), and why:
# - 64 native envs x 64 steps: the same rollout of 4096 env steps, collected in half
#   the Python calls of 32 x 128 (the policy's forward pass, the buffer and SB3's loop
#   run once per step of all envs; docs/rl.md measured the rollout at 25 ms per 1000
#   env steps with 64 envs against 164 with 8 DummyVecEnv envs).
# - batch 1024 and 4 epochs: 16 gradient steps per rollout instead of 40. PPO's
#   gradient phase, not the env, is what limits PPO's env steps per second here
#   (docs/rl.md: 175 ms of 200 per 1000 env steps with ppo.yml's batch 256 x 10
#   epochs); a larger batch costs less per sample (torch's fixed cost per step is
#   shared), fewer epochs cost proportionally less: measured 41-60 ms per 1000 env
#   steps under load (docs/time_to_target.md). learning_rate 5e-4 (instead of 3e-4)
#   partly makes up for the fewer, larger steps.
# - the default random references (10 s, rests up to 3 s): the held-out references the
#   time-to-target run scores on are drawn with these env_kwargs (env seeds 10000, ...),
#   the family pam-train and pam-tune train on by default.
# - error_integral: true, as the shipped seeds (integral action for the rests).
# - n_timesteps 5e6: time_to_target's default step cap; at the 9-17 k env steps/s
#   measured on this machine under load it came after 314-414 s, before the default
#   wall-time cap of 600 s (docs/time_to_target.md).
# Kept from ppo.yml: VecNormalize, gamma 0.99 at 100 Hz, gSDE, [64, 64] tanh nets.
PAM-Track-v0:
  n_timesteps: !!float 5e6
  policy: 'MlpPolicy'
  n_envs: 64
  env_kwargs:
    reference: random
    fidelity: lab
    control_hz: 100.0
    error_integral: true
  normalize: true
  n_steps: 64
  batch_size: 1024
  gamma: 0.99
  gae_lambda: 0.95
  n_epochs: 4
  ent_coef: 0.0
  learning_rate: !!float 5e-4
  clip_range: 0.2
  max_grad_norm: 0.5
  vf_coef: 0.5
  use_sde: true
  sde_sample_freq: 4
  policy_kwargs: "dict(log_std_init=-2, ortho_init=False, activation_fn=nn.Tanh, net_arch=dict(pi=[64, 64], vf=[64, 64]))"
