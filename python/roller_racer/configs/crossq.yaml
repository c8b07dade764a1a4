# CrossQ (sb3-contrib) on RollerRacer-v0, the benchmark's first setting (not tuned yet): SAC's
# (sac.yaml): 4 envs feeding the buffer, 100 s episodes, gamma 0.995.
algo: crossq
total_timesteps: 200000
num_envs: 4
max_episode_steps: 5000
env:
  action_mode: velocity
  phase_clock: null
normalize:
  norm_obs: true
  norm_reward: true
policy_kwargs:
  net_arch: [128, 128]
hyperparams:
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  gamma: 0.995
  learning_rate: 3.0e-4
  train_freq: 4
  gradient_steps: 2
  ent_coef: auto
eval:
  every: 10000
  seconds: 200
  tail: 60
checkpoint_every: 50000
