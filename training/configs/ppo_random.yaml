# PPO on the task RollerRacerRandom-v0 (issue #27): every Table II parameter within +-10%,
# drawn at each reset. The setting of training/configs/ppo_robust.yaml (robust10_bound:
# gSDE, a 20 s reward axis, each env's reward over its own vehicle's bound, the model kept by
# the 10th percentile of its scores on 32 vehicles), on the registered task with 100 s
# training episodes (the task's own are 300 s, scored over the last 100 s; docs/tasks.md).
# Run: roller-racer train --config training/configs/ppo_random.yaml
#  or: python -m rl_zoo3.train --algo ppo --env RollerRacerRandom-v0 \
#        --gym-packages roller_racer.lab.zoo --conf-file training/hyperparams/ppo_random.yml
algo: ppo
env_id: RollerRacerRandom-v0
total_timesteps: 600000
num_envs: 16
max_episode_steps: 5000
env:
  action_mode: velocity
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
