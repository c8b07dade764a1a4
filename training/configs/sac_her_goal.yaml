# SAC with HER on the goal task RollerRacerGoal-v0 (issue #29, item 3): the package's
# configs/sac.yaml for the task, with HER's "future" relabelling (4 relabelled goals per
# transition) of the dense reward (the progress toward the goal, which needs the step's info:
# copy_info_dict), the goal seen from the vehicle (roller_racer.goal_policies.GoalSACPolicy,
# on the raw Dict) and a phase clock of the best stroke's period. SB3's HER buffer has no
# n-step returns, without which SAC learns a slow gait here as on the nominal task:
# roller_racer.her.NStepHerReplayBuffer sums 16 steps of rewards under each sample's goal
# (its gamma is the algorithm's), and 64 gradient steps per 64 env steps (sac.yaml: 32)
# learn faster. Learning starts once every env has ended an episode (3000 steps each).
# The model is kept by its mean time score on 50 goals (reset seeds 200000..); the probes
# that led here are in docs/tasks.md.
# Run: roller-racer train --config training/configs/sac_her_goal.yaml
algo: sac
env_id: RollerRacerGoal-v0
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
  net_arch: [128, 128]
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
  n_steps: 1
  replay_buffer_class: NStepHerReplayBuffer
  replay_buffer_kwargs:
    n_steps: 16
    gamma: 0.999
    n_sampled_goal: 4
    goal_selection_strategy: future
    copy_info_dict: true
eval:
  every: 50000
  task:
    episodes: 50
  select: task.mean
checkpoint_every: 100000
