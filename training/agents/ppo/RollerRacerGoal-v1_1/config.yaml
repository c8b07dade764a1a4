algo: ppo
total_timesteps: 3000000
num_envs: 32
max_episode_steps: 3000
env:
  action_mode: velocity
  phase_clock: 0.4867
normalize:
  norm_obs: false
  norm_reward: true
policy_kwargs:
  net_arch:
  - 64
  - 64
  log_std_init: 0.0
hyperparams:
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
eval:
  every: 250000
  seconds: 200
  tail: 60
  task:
    episodes: 50
  select: task.mean
checkpoint_every: 100000
env_id: RollerRacerGoal-v1
policy: roller_racer.goal_policies.GoalActorCriticPolicy
seed: 0
config_file: roller_racer/configs/ppo.yaml
