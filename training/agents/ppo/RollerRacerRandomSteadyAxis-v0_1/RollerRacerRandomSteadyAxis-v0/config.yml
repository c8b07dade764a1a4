n_timesteps: 600000
n_envs: 16
policy: MlpPolicy
env_kwargs:
  max_episode_steps: 5000
  action_mode: velocity
  heading_tau: 20.0
  render_mode: null
normalize:
  norm_obs: true
  norm_reward: true
policy_kwargs:
  net_arch:
  - 64
  - 64
n_steps: 512
batch_size: 256
n_epochs: 10
gamma: 0.999
gae_lambda: 0.98
learning_rate: 0.0003
clip_range: 0.2
ent_coef: 0.0
use_sde: true
vec_env_wrapper:
- roller_racer.sb3.BoundRewardScale:
    floor: 0.3
callback:
- roller_racer.lab.train.SteadySpeedEval:
    every: 25000
    seconds: 200.0
    tail: 60.0
    robustness:
      spread: 0.1
      vehicles: 32
