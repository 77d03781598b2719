# PPO on PAM-Joint-v0 (the antagonistic pair on a revolute joint), in rl-zoo3's format:
# the top-level key is the env id, so pam-train trains on the joint
# (`pam-train --algo ppo --config baselines/hyperparams/ppo_joint.yml --seeds 0-4
# --out runs/ppo_joint`), and so does `python -m rl_zoo3.train --algo ppo --env
# PAM-Joint-v0 --gym-packages pam_gym --conf-file baselines/hyperparams/ppo_joint.yml`.
#
# The rig's ppo_integral.yml carried over (without the error integral, which the joint's
# env does not have), and why each choice (docs/rl_joint.md):
# - control_hz 100, as the rig's agents: the agent acts every 10 ms and gamma 0.99 looks
#   ~1 s ahead, the time scale of the chamber pressures (each muscle's own valve and
#   chamber, the rig's). At evaluation (1 kHz) the policy controller decimates and
#   rebuilds the 100 Hz observation (baselines/policy.py).
# - random references only (the five paper experiments mapped onto the joint are for
#   evaluation), lab fidelity (encoder quantum, sensor noise, valve lag), the nominal
#   joint, 10 s episodes. The joint env has no error integral option.
# - the action is both valve commands, (2,): the agent finds its own co-contraction
#   (the classical laws get theirs from a pressure-sum loop); the observation holds both
#   measured pressures for it.
# - VecNormalize on observations and reward, as the rig's PPO: the reward (-|e| per
#   0.05 rad, 1 per mm of cable) spans a wide range and the value function learns far
#   better on a normalised return; the statistics ship with the model.
# - gSDE (resampled every 4 steps): smooth, low-frequency exploration the valves can
#   follow, instead of white noise the (a - a_prev)^2 reward term punishes.
# - small nets [64, 64].
# - the native vector env with 32 envs x 128 steps, batch 512 and 5 epochs, for 1.6 M
#   env steps: the settings of the rig's shipped PPO seeds (ppo_integral.yml).
# - n_timesteps: the rig's PPO seeds' budget; docs/rl_joint.md has the wall times of the
#   shipped seeds.
PAM-Joint-v0:
  n_timesteps: !!float 1.6e6
  policy: 'MlpPolicy'
  n_envs: 32
  env_kwargs:
    reference: random
    fidelity: lab
    control_hz: 100.0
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
