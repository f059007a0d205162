# PPO hyperparameters for stable-baselines3, in rl-zoo3's format (keyed by env id), so that
#   python -m rl_zoo3.train --algo ppo --gym-packages vbpsmc_gym --env VBPSMCArm-v0 \
#       -conf train/hyperparams/ppo.yml
# also works. train/ppo.py reads the same file.
VBPSMCArm-v0:
  n_envs: 8
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  normalize: true
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(log_std_init=-1.0)"
# Gymnasium's Reacher and Pusher behind the servo and without it: the same entries (the
# arm's), so that PPO through the shield and PPO on the raw env differ in the servo alone.
VBPSMCReacher-v0: &peer
  n_envs: 8
  n_timesteps: !!float 3e5
  policy: 'MlpPolicy'
  normalize: true
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.98
  gae_lambda: 0.95
  learning_rate: !!float 3e-4
  clip_range: 0.2
  ent_coef: 0.0
  policy_kwargs: "dict(log_std_init=-1.0)"
Reacher-v5: *peer
VBPSMCPusher-v0: *peer
Pusher-v5: *peer
