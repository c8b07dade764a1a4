algo: td3
total_timesteps: 300000
num_envs: 4
max_episode_steps: 5000
env:
  action_mode: velocity
  phase_clock: null
  heading_tau: 20.0
normalize:
  norm_obs: true
  norm_reward: false
policy_kwargs:
  net_arch:
  - 128
  - 128
hyperparams:
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  gamma: 0.999
  learning_rate: 0.0003
  train_freq: 64
  gradient_steps: 32
  action_noise_sigma: 0.3
  n_steps: 16
eval:
  every: 20000
  seconds: 200
  tail: 60
  robustness:
    spread: 0.1
    vehicles: 32
  select: robustness.p10
checkpoint_every: 50000
env_id: RollerRacerRandomSteadyAxis-v0
reward_per_bound:
  floor: 0.3
seed: 0
config_file: roller_racer/configs/td3.yaml
