# SAC on RollerRacer-v0. Off-policy: several envs feed the buffer.
# Why the first setting (norm_reward, white noise, gamma 0.995, train_freq 4) learned nothing
# (0.01 of the bound over 5 seeds; the benchmark's sac-v1 entry): VecNormalize divides
# the reward by the spread of the discounted return, which leaves per-step rewards of about
# 1 - gamma, and SAC-style entropy bonuses (alpha starting at 1) then outweigh the speed for
# the whole budget. Here: raw rewards (norm_reward false; speeds of 0-2.5 m/s per step),
# gamma 0.999 (a 20 s horizon, the friction time constant, as PPO's), 64-step collection
# rounds of 4 envs with 32 gradient steps (the same ratio of updates to samples as before,
# fewer switches between collecting and training),
# gSDE (exploration noise that is a fixed function of the state between collection rounds,
# not white noise that breaks strokes at 50 Hz) and a target entropy of -5 (the best gait is
# bang-bang, |a| = 1: SAC's default target, -1, keeps the squashed Gaussian off the bounds).
algo: sac
total_timesteps: 300000
num_envs: 4
max_episode_steps: 5000
env:
  action_mode: velocity
  phase_clock: null
normalize:
  norm_obs: true
  norm_reward: false
policy_kwargs:
  net_arch: [128, 128]
hyperparams:
  target_entropy: -5
  use_sde: true
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  gamma: 0.999
  tau: 0.01
  learning_rate: 3.0e-4
  train_freq: 64
  gradient_steps: 32
  ent_coef: auto
eval:
  every: 20000
  seconds: 200
  tail: 60
checkpoint_every: 50000
