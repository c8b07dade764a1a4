# PPO on the task RollerRacerPrototype-v0 (issue #28): the prototype as the paper measured it
# (the hinge's zero off by up to 0.02 rad, drawn per episode; play, sensor noise, a command
# one step late; Table II within +-5%). The benchmark's ppo entry (roller-racer benchmark
# --task RollerRacerPrototype-v0): the package's configs/ppo.yaml with the reward along the
# heading the episode started with (the axis the task scores along; the observation's
# heading is then the heading turned since the reset), each env's reward over its own
# vehicle's bound, the task's own 300 s episodes, and the model kept by its mean score on
# 16 episodes of the task (reset seeds 100000..; the reported ones are 0..63).
# Run: roller-racer train --config training/configs/ppo_prototype.yaml
#  or: python -m rl_zoo3.train --algo ppo --env RollerRacerPrototype-v0 \
#        --gym-packages roller_racer.lab.zoo --conf-file training/hyperparams/ppo_prototype.yml
algo: ppo
env_id: RollerRacerPrototype-v0
total_timesteps: 3000000
num_envs: 16
max_episode_steps: 15000
env:
  action_mode: velocity
  reward_axis: start_heading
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
  every: 250000
  seconds: 200
  tail: 60
  task:
    episodes: 16
  select: task.mean
checkpoint_every: 250000
