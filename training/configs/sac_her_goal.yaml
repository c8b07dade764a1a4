# SAC with HER on the goal task RollerRacerGoal-v0 (issue #29, item 3): the package's
# configs/sac.yaml for the task, with HER's "future" relabelling (4 relabelled goals per
# transition) of the dense reward (the progress toward the goal, which needs the step's info:
# copy_info_dict), the goal seen from the vehicle (roller_racer.goal_policies.GoalSACPolicy,
# on the raw Dict) and a phase clock of the best stroke's period. HER's buffer stores whole
# episodes, so it has no n-step returns (sac.yaml's n_steps) and learning starts once every
# env has ended an episode (3000 steps each).
# The model is kept by its mean time score on 50 goals (reset seeds 200000..).
# Run: roller-racer train --config training/configs/sac_her_goal.yaml
algo: sac
env_id: RollerRacerGoal-v0
total_timesteps: 300000
num_envs: 4
env:
  action_mode: velocity
  phase_clock: 0.4867
policy: roller_racer.goal_policies.GoalSACPolicy
normalize:
  norm_obs: false
  norm_reward: false
policy_kwargs:
  net_arch: [128, 128]
  clip_mean: 2.0
hyperparams:
  use_sde: false
  buffer_size: 300000
  learning_starts: 12000
  batch_size: 256
  gamma: 0.999
  tau: 0.01
  learning_rate: 0.0003
  train_freq: 64
  gradient_steps: 32
  ent_coef: auto
  replay_buffer_class: HerReplayBuffer
  replay_buffer_kwargs:
    n_sampled_goal: 4
    goal_selection_strategy: future
    copy_info_dict: true
eval:
  every: 25000
  task:
    episodes: 50
  select: task.mean
checkpoint_every: 100000
