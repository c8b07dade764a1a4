n_timesteps: 300000
n_envs: 4
policy: MlpPolicy
env_kwargs:
  max_episode_steps: 5000
  action_mode: velocity
  heading_tau: 20.0
  render_mode: null
normalize:
  norm_obs: true
  norm_reward: false
policy_kwargs:
  net_arch:
  - 128
  - 128
noise_type: normal
noise_std: 0.3
buffer_size: 300000
learning_starts: 5000
batch_size: 256
gamma: 0.999
learning_rate: 0.0003
train_freq: 64
gradient_steps: 32
n_steps: 16
vec_env_wrapper:
- roller_racer.sb3.BoundRewardScale:
    floor: 0.3
callback:
- roller_racer.lab.train.SteadySpeedEval:
    every: 20000
    seconds: 200.0
    tail: 60.0
    robustness:
      spread: 0.1
      vehicles: 32
