algo: crossq
total_timesteps: 200000
num_envs: 4
max_episode_steps: 5000
env:
  action_mode: velocity
  phase_clock: null
normalize:
  norm_obs: false
  norm_reward: false
policy_kwargs:
  net_arch:
  - 128
  - 128
  renorm_warmup_steps: 5000
hyperparams:
  use_sde: false
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  gamma: 0.999
  learning_rate: 0.0003
  train_freq: 64
  gradient_steps: 32
  ent_coef: auto
  n_steps: 16
  policy_delay: 1
eval:
  every: 10000
  seconds: 200
  tail: 60
checkpoint_every: 50000
policy: roller_racer.policies.MirrorCrossQPolicy
seed: 3
config_file: roller_racer/configs/crossq.yaml
