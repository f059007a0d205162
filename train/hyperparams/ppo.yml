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
