algo: sac
env_id: RollerRacerGoal-v1
total_timesteps: 800000
num_envs: 4
env:
  action_mode: velocity
  phase_clock: 0.4867
policy: roller_racer.goal_policies.GoalSACPolicy
normalize:
  norm_obs: false
  norm_reward: false
policy_kwargs:
  net_arch:
  - 128
  - 128
  clip_mean: 2.0
hyperparams:
  use_sde: false
  buffer_size: 800000
  learning_starts: 12000
  batch_size: 256
  gamma: 0.999
  tau: 0.01
  learning_rate: 0.0003
  train_freq: 64
  gradient_steps: 64
  ent_coef: auto
  replay_buffer_class: NStepHerReplayBuffer
  replay_buffer_kwargs:
    n_sampled_goal: 4
    goal_selection_strategy: future
    copy_info_dict: true
    n_steps: 16
    gamma: 0.999
eval:
  every: 50000
  task:
    episodes: 50
  select: task.mean
checkpoint_every: 100000
seed: 0
config_file: training/configs/sac_her_goal.yaml
