# SAC on the rig tier with domain randomisation, for the five shipped seeds of
# baselines/policies/sac_rig/seed_<s>/ (pam-train --algo sac --config
# baselines/hyperparams/sac_rig.yml --seeds 0-4 ...; docs/rl_rig.md "SAC and TD3 on the
# rig tier"). Every choice is sac_integral.yml's (the lab family's five seeds, docs/rl.md;
# its comments give the reasons: 16 native envs, a replay ratio of 1/4, gSDE, no
# VecNormalize, the error integral, 10 s rests), so that the two families differ in the
# plant they trained on, nothing else:
# - fidelity: rig and params: rig_calibrated: the rig tier around its calibrated plant,
#   the plant the classical controllers' rig studies sample around (as ppo_rig.yml).
# - randomize: true: every episode is a plant drawn from the env's documented ranges
#   (pam_gym.randomization), from each env's own seeded generator, so a seed trains the
#   same weights every time; the held-out evaluations draw their plants the same way.
# - n_timesteps 6e4, sac_integral.yml's budget, unlike ppo_rig.yml: SAC's cost is its
#   gradient steps (32 per 128 env steps), not the env, so the rig's slower env steps
#   add little to a seed's wall time (the seeds' wall times: docs/rl_rig.md) and the
#   budget need not shrink to stay within a few minutes.
PAM-Track-v0:
  n_timesteps: !!float 6e4
  policy: 'MlpPolicy'
  n_envs: 16
  env_kwargs:
    reference: random
    fidelity: rig
    params: rig_calibrated
    randomize: true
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
