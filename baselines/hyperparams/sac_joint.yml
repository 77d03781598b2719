# SAC on PAM-Joint-v0 (the antagonistic pair on a revolute joint), in rl-zoo3's format:
# the top-level key is the env id, so pam-train trains on the joint
# (`pam-train --algo sac --config baselines/hyperparams/sac_joint.yml --seeds 0-4
# --out runs/sac_joint`).
#
# The rig's sac.yml carried over, and why each choice (docs/rl_joint.md):
# - control_hz 100 (gamma 0.99 spans ~1 s, the pressure dynamics' time scale; the policy
#   controller decimates the harness's 1 kHz loop, baselines/policy.py).
# - random references, lab fidelity, the nominal joint, 10 s episodes (1000 steps); the
#   action is both valve commands, (2,).
# - no VecNormalize: the joint's observation is scaled to order one by fixed scales
#   (PAM-Track-v0's carried through the pulley), and a replay buffer is best fed a fixed
#   input scaling.
# - gSDE exploration with log_std_init -3, as the rig's SAC: smooth, state-dependent
#   noise instead of white noise at 100 Hz.
# - train_freq 8 / gradient_steps 8 (one gradient step per env step, batched).
# - learning_starts 10000, as the rig's (ten random episodes' worth of steps before the
#   first update).
# - small nets [64, 64].
# - n_timesteps 6e4: the rig's SAC seeds' budget (about 4 min a seed on the shared 2-core
#   machine; SAC's cost is its gradient steps, not the env).
PAM-Joint-v0:
  n_timesteps: !!float 6e4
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
