# PPO on RollerRacer-v0 (the default env: derived dynamics, default limits, velocity actions).
# The friction time constant is about 20 s (1000 steps): the speed a gait reaches takes a
# minute to build up. With the registered 20 s episodes every episode starts from rest and
# PPO learns a gait for the acceleration phase (1.4 m/s steady); with 100 s training
# episodes and gamma 0.999 (a 20 s horizon) it learns the full-stroke gait (2.48 m/s).
# Evaluation always uses the default env and the steady-speed measurement.
# Tuned for wall time (issue #16): gSDE (state-dependent exploration: the noise is a fixed
# function of the state over each rollout, not white noise that breaks strokes at 50 Hz)
# with 32 envs and 256-step rollouts reaches 0.99 of the bound in a median 9 training
# seconds against 25 s for the earlier 16 envs, 512 steps, Gaussian noise (the benchmark's
# ppo-v1 entry), measured side by side in docs/benchmark.md.
algo: ppo
total_timesteps: 400000
num_envs: 32
max_episode_steps: 5000
env:
  action_mode: velocity
  phase_clock: null
normalize:
  norm_obs: true
  norm_reward: true
policy_kwargs:
  net_arch: [64, 64]
hyperparams:
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.999
  gae_lambda: 0.98
  learning_rate: 3.0e-4
  clip_range: 0.2
  ent_coef: 0.0
  use_sde: true
eval:
  every: 50000
  seconds: 200
  tail: 60
checkpoint_every: 100000
