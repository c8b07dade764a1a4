# PPO on the goal task RollerRacerGoal-v0 (issue #29, item 3): the dense reward (the progress
# toward the goal), the goal seen from the vehicle (roller_racer.goal_policies: the vector
# to the goal turned into platform 1's frame, computed in the network from the Dict, so the
# observation is not normalised), and a phase clock of the best stroke's period (0.4867 s),
# without which the deterministic policy stalls at rest on some goals, and a learning rate
# falling linearly to 0 over 3M steps, without which one seed in three ends below the
# reference controller (docs/tasks.md). The benchmark's ppo entry (roller-racer benchmark
# --task RollerRacerGoal-v0); the committed agent is its seed 0.
# The model is kept by its mean time score (0 for a goal not reached) on 50 goals (reset
# seeds 200000..; the reported ones are 100000..100199, the reference controller's).
# Run: roller-racer train --config training/configs/ppo_goal.yaml
algo: ppo
env_id: RollerRacerGoal-v0
total_timesteps: 3000000
num_envs: 32
env:
  action_mode: velocity
  phase_clock: 0.4867
policy: roller_racer.goal_policies.GoalActorCriticPolicy
normalize:
  norm_obs: false
  norm_reward: true
policy_kwargs:
  net_arch: [64, 64]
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
  task:
    episodes: 50
  select: task.mean
checkpoint_every: 500000
