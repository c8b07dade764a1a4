# TD3 on RollerRacer-v0: SAC's setting (sac.yaml) with a deterministic actor and white
# Gaussian exploration noise (std 0.3; TD3 has no gSDE). The first setting (norm_reward,
# gamma 0.995, train_freq 4; the benchmark's td3-v1 entry) learned nothing (0.01 of the
# bound over 5 seeds). Here: raw rewards (norm_reward false; VecNormalize divides the reward
# by the spread of the discounted return, which leaves per-step rewards of about 1 - gamma),
# gamma 0.999 (a 20 s horizon, the friction time constant, as PPO's), 64-step collection
# rounds of 4 envs with 32 gradient steps.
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
eval:
  every: 10000
  seconds: 200
  tail: 60
checkpoint_every: 50000
