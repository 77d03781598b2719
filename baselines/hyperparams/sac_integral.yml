# SAC on PAM-Track-v0 with integral action and long rests, for the five shipped seeds of
# baselines/policies/sac/seed_<s>/ (pam-train --algo sac --config
# baselines/hyperparams/sac_integral.yml --seeds 0-4 ...). The same choices as sac.yml
# (docs/rl.md: 100 Hz, gSDE, [64, 64] nets, its learning rate, batch, tau, buffer and
# learning_starts) except:
# - error_integral: true, random_max_rest_s: 10 and random_duration_s: 15, as
#   ppo_integral.yml: the running integral of the measured error in the observation (the
#   integral action PISMC and PID have) and random references resting up to 10 s (the
#   paper's poly7_rest rests 10 s), in 15 s episodes that hold them.
# - no VecNormalize, as sac.yml. Tried once, after a pilot of this file without it (100k
#   env steps, seed 0) held poly7_rest with 0.25 mm steady-state error where PPO, which
#   normalises, holds 0.07 mm (docs/rl.md): with the observations normalised (not the
#   rewards) seed 0 learned far slower, held-out mean |error| 0.77 mm at 60k env steps
#   and 0.66 mm at 75k, against the pilot's 0.12 mm at 20k and 0.11 mm at 60k
#   (runs' evaluations.csv). So the raw, fixed-scale observation stays.
# - the native vector env with 16 envs, and a replay ratio of 1/4: train_freq 8 vector
#   steps (128 env steps) then 32 gradient steps. sac.yml does one gradient step per env
#   step with one env (150k steps, 18.6 min): the gradient steps are most of SAC's cost
#   (the native env steps all 16 envs in one compiled call), so a quarter of them per env
#   step, over more varied env steps
#   (16 references at once), is what fits a seed in a few minutes. train_freq 8 keeps
#   gSDE's noise matrix fixed for 8 steps (80 ms) as sac.yml does: SB3 resamples it at
#   every collection, so train_freq 1 would make the exploration white noise.
# - n_timesteps 6e4: 12.5k gradient steps after the 10k random steps. In the pilot the
#   held-out mean |error| was 0.12 mm at 20k env steps, 0.11 mm at 60k (0.09 at 80k, 0.13
#   at 100k); 6e4 is what fits five seeds in this session's shared CPU.
PAM-Track-v0:
  n_timesteps: !!float 6e4
  policy: 'MlpPolicy'
  n_envs: 16
  env_kwargs:
    reference: random
    fidelity: lab
    control_hz: 100.0
    error_integral: true
    random_max_rest_s: 10.0
    random_duration_s: 15.0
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
