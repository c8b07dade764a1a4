# TD3 on RollerRacer-v0: SAC's setting (sac.yaml, which says why: raw rewards, gamma
# 0.999, 64-step collection rounds of 4 envs with 32 gradient steps) with a deterministic
# actor and white Gaussian exploration noise (std 0.3; TD3 has no gSDE). The first setting
# (normalised rewards, gamma 0.995, 4-step rounds: the benchmark's td3-v1 entry) learned
# nothing (0.01 of the bound over 5 seeds). Single runs of seed 0 at 300k steps, this
# setting: best 0.06 of the bound; with Ornstein-Uhlenbeck noise (std 0.5, correlated over
# 10 steps) 0.10. The cure was n-step returns (n_steps 16: each target sums 16 rewards,
# 0.32 s, before it bootstraps): seed 0 reached 0.9997 of the bound at 80k steps (51 s of
# training). With 1-step targets and gamma 0.999 the reward of a stroke reaches the critic
# one bootstrap at a time, through a critic that is still wrong; the td3-v2 entry of the
# benchmark is this setting with n_steps 1. Needs SB3 >= 2.7.
algo: td3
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
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  gamma: 0.999
  learning_rate: 3.0e-4
  train_freq: 64
  gradient_steps: 32
  action_noise_sigma: 0.3
  n_steps: 16
eval:
  every: 10000
  seconds: 200
  tail: 60
checkpoint_every: 50000
