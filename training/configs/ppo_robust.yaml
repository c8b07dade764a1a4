# PPO on vehicles drawn within +-10% of Table II (issue #17): robust10's setting (gSDE, a
# 20 s reward axis) with each env's reward over its own vehicle's bound, and the model kept
# by the 10th percentile of its scores on 32 vehicles (reset seeds 100000..; the reported
# vehicles are 0..63). Run: roller-racer train --config training/configs/ppo_robust.yaml
# The task is the id its agent runs on (training/agents/robust10_bound/ppo/...): its env
# measures each vehicle's bound, which the reward is divided by.
env_id: RollerRacerRandomSteadyAxis-v0
algo: ppo
total_timesteps: 600000
num_envs: 16
max_episode_steps: 5000
env:
  action_mode: velocity
  phase_clock: null
  domain_randomization: 0.1
  heading_tau: 20.0
reward_per_bound:
  floor: 0.3
normalize:
  norm_obs: true
  norm_reward: true
policy_kwargs:
  net_arch: [64, 64]
hyperparams:
  n_steps: 512
  batch_size: 256
  n_epochs: 10
  gamma: 0.999
  gae_lambda: 0.98
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
  use_sde: true
eval:
  every: 25000
  seconds: 200
  tail: 60
  robustness:
    spread: 0.1
    vehicles: 32
  select: robustness.p10
checkpoint_every: 100000
