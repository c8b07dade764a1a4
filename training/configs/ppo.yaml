# PPO on RollerRacer-v0 (the default env: derived dynamics, default limits, velocity actions).
# The friction time constant is about 20 s (1000 steps); gamma 0.99 looks 2 s ahead, which
# rewards a gait's immediate thrust and learned faster than 0.999 in the prototype.
algo: ppo
total_timesteps: 600000
num_envs: 16
env:
  action_mode: velocity
  phase_clock: null
normalize:
  norm_obs: true
  norm_reward: true
policy_kwargs:
  net_arch: [64, 64]
hyperparams:
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.98
  learning_rate: 3.0e-4
  clip_range: 0.2
  ent_coef: 0.0
eval:
  every: 50000
  seconds: 200
  tail: 60
checkpoint_every: 100000
