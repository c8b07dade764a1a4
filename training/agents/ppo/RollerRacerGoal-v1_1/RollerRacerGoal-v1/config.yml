n_timesteps: 3000000
n_envs: 32
policy: roller_racer.goal_policies.GoalActorCriticPolicy
env_kwargs:
  max_episode_steps: 3000
  action_mode: velocity
  phase_clock: 0.4867
  render_mode: null
normalize:
  norm_obs: false
  norm_reward: true
policy_kwargs:
  net_arch:
  - 64
  - 64
  log_std_init: 0.0
n_steps: 256
batch_size: 512
n_epochs: 10
gamma: 0.999
gae_lambda: 0.98
learning_rate: lin_0.0003
clip_range: 0.2
ent_coef: 0.0
use_sde: true
sde_sample_freq: 4
callback:
- roller_racer.lab.train.SteadySpeedEval:
    every: 250000
    seconds: 200.0
    tail: 60.0
    task:
      id: RollerRacerGoal-v0
      episodes: 50
    select: task.mean
