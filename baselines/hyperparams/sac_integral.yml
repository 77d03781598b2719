# SAC on PAM-Track-v0 with integral action and long rests, for the five shipped seeds of
# baselines/policies/sac/seed_<s>/ (pam-train --algo sac --config
# baselines/hyperparams/sac_integral.yml --seeds 0-4 ...). The same choices as sac.yml
# (docs/rl.md: 100 Hz, gSDE, [64, 64] nets, its learning rate, batch, tau, buffer and
# learning_starts) except:
# - error_integral: true, random_max_rest_s: 10 and random_duration_s: 15, as
#   ppo_integral.yml: the running integral of the measured error in the observation (the
#   integral action PISMC and PID have) and random references resting up to 10 s (the
#   paper's poly7_rest rests 10 s), in 15 s episodes that hold them.
# - normalize the observations (not the rewards). sac.yml feeds the fixed-scale
#   observation as is, but the integral field is not of order one: it runs to +-100 (a
#   0.3 mm offset held for a 10 s rest is 30). A pilot without normalisation (100k env
#   steps, seed 0) held poly7_rest with a 0.25 mm steady-state error (an offset that
#   moves the integral field by 25 over a 10 s rest), where PPO, which normalises, holds
#   0.07 mm (docs/rl.md). SB3
#   stores the raw observations in the replay buffer and normalises each sampled batch
#   with the current statistics, so stored transitions keep their meaning.
# - the native vector env with 16 envs, and a replay ratio of 1/4: train_freq 8 vector
#   steps (128 env steps) then 32 gradient steps. sac.yml does one gradient step per env
#   step with one env (150k steps, 18.6 min): the gradient steps are SAC's cost (one
#   SAC update of these nets takes several ms on one core; the native env's step is a few
#   microseconds per env), so a quarter of them per env step, over more varied env steps
#   (16 references at once), is what fits a seed in a few minutes. train_freq 8 keeps
#   gSDE's noise matrix fixed for 8 steps (80 ms) as sac.yml does: SB3 resamples it at
#   every collection, so train_freq 1 would make the exploration white noise.
# - n_timesteps 7.5e4: 16k gradient steps after the 10k random steps. In the pilot the
#   held-out mean |error| was 0.12 mm at 20k env steps and 0.09-0.11 mm from 60k to 80k.
PAM-Track-v0:
  n_timesteps: !!float 7.5e4
  policy: 'MlpPolicy'
  n_envs: 16
  env_kwargs:
    reference: random
    fidelity: lab
    control_hz: 100.0
    error_integral: true
    random_max_rest_s: 10.0
    random_duration_s: 15.0
  normalize: "{'norm_obs': True, 'norm_reward': False}"
  learning_rate: !!float 7.3e-4
  buffer_size: 300000
  batch_size: 256
  ent_coef: 'auto'
  gamma: 0.99
  tau: 0.01
  train_freq: 8
  gradient_steps: 32
  learning_starts: 10000
  use_sde: true
  policy_kwargs: "dict(log_std_init=-3, net_arch=[64, 64])"
