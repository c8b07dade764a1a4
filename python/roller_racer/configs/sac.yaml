# SAC on RollerRacer-v0: several envs feed the buffer.
# The first setting (normalised rewards, gamma 0.995, 4-step collection rounds, white
# noise: the benchmark's sac-v1 entry) learned nothing: 0.01 of the bound over 5 seeds,
# while its stochastic policy moved at about 0.4 m/s in training (the deterministic one
# stood still). Single runs of seed 0 (issue #16): raw rewards (norm_reward false) alone
# 0.37 of the bound at 200k steps; with gSDE (exploration noise that is a fixed function
# of the state between collection rounds, not white noise that breaks strokes at 50 Hz) and
# 64-step rounds of 4 envs with 32 gradient steps (the same ratio of updates to samples)
# 0.49; with gamma 0.999 as well (a 20 s horizon, the friction time constant, as PPO's)
# 0.66 at 300k steps, the training return still rising. Why normalised rewards stall it
# was not isolated (VecNormalize leaves per-step rewards of about 1 - gamma; the entropy
# coefficient fell alike with and without). A target entropy of -5 (for bang-bang
# strokes, |a| = 1) let the entropy coefficient fall to 2e-5 and one of two seeds stalled.
# clip_mean 2 (SB3's default, written out): with gSDE the actor's mean is clipped to +-2,
# so the deterministic action is at most tanh(2) = 0.964 of the rate limit: the best
# models of the five seeds here command at most 0.96 (median |a| 0.56-0.96, where the
# bound's gait is bang-bang at 1). Raising the clip to 4 (the
# benchmark's sac-clip4 entry, 2 seeds: 0.42 and 0.58 against 0.56 and 0.69) did not help
# at this budget: the policies did not saturate either. Those are the benchmark's sac-v2 and
# sac-clip4 entries (0.59 and 0.50 of the bound).
# The cure was n-step returns (n_steps 16: each target sums 16 rewards, 0.32 s, before it
# bootstraps) with white noise (SAC's own squashed Gaussian, use_sde false) in place of
# gSDE: seed 0 reached 0.98 of the bound at 40k steps. n-step returns with gSDE stayed at
# 0.21 of the bound (reward rate 0.42 of it) over 220k steps: a faster, smaller stroke
# (deterministic |a| <= 0.96, a half-period of 0.16 s where the bound's is 0.24 s).
# clip_mean acts only with gSDE. n_steps needs SB3 >= 2.7.
algo: sac
total_timesteps: 200000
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
  clip_mean: 2.0
hyperparams:
  use_sde: false
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  gamma: 0.999
  tau: 0.01
  learning_rate: 3.0e-4
  train_freq: 64
  gradient_steps: 32
  ent_coef: auto
  n_steps: 16
eval:
  every: 20000
  seconds: 200
  tail: 60
checkpoint_every: 50000
