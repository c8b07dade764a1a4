# SAC on RollerRacer-v0. Off-policy: one env step per gradient step is slow on 2 cores, so
# several envs feed the buffer and train_freq/gradient_steps trade sample reuse for time.
# With these settings (100 s episodes, gamma 0.995) SAC did not learn a gait in 200k steps
# (best steady speed 0.02 m/s, 7.5 min); see the README.
algo: sac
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
  tau: 0.01
  learning_rate: 3.0e-4
  train_freq: 4
  gradient_steps: 2
  ent_coef: auto
eval:
  every: 20000
  seconds: 200
  tail: 60
checkpoint_every: 50000
