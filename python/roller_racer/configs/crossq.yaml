# CrossQ (sb3-contrib) on RollerRacer-v0: SAC's setting (sac.yaml, which says why: raw
# rewards, gamma 0.999, 64-step collection rounds, n-step returns with white noise)
# without target networks, with the actor updated at every gradient step (policy_delay 1;
# CrossQ's default 3 is for one gradient step per env step, and at this setting's 1 per 8 it
# left the actor a third of SAC's updates) and BatchRenorm's running statistics in use after
# 5k gradient steps (the default, 100k, is more than the 25k of the whole run, so the critics
# normalised by batch statistics throughout). Seed 1, single runs: the best reward rate rose
# from 2.25 to 2.40 m/s (the bound: 2.48) and the best steady speed from 0.28 to 1.87 m/s.
# The actor is equivariant under the vehicle's mirror (roller_racer.policies.
# MirrorCrossQPolicy: pi(M s) = -pi(s)) and sees the raw observations (norm_obs: false),
# which its exact mirror needs: IQM 0.859 -> 0.967 over 5 seeds, fewer runs circling.
# The former settings are the benchmark's entries crossq-v4 (CrossQ's own actor on
# VecNormalize's observations), crossq-v3 (policy_delay 3, the default warm-up besides)
# and crossq-v2 (gSDE and 1-step targets besides: 0.22 of the bound over 5 seeds).
algo: crossq
total_timesteps: 200000
num_envs: 4
max_episode_steps: 5000
env:
  action_mode: velocity
  phase_clock: null
policy: roller_racer.policies.MirrorCrossQPolicy
normalize:
  norm_obs: false
  norm_reward: false
policy_kwargs:
  net_arch: [128, 128]
  renorm_warmup_steps: 5000
hyperparams:
  use_sde: false
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  gamma: 0.999
  learning_rate: 3.0e-4
  train_freq: 64
  gradient_steps: 32
  ent_coef: auto
  n_steps: 16
  policy_delay: 1
eval:
  every: 10000
  seconds: 200
  tail: 60
checkpoint_every: 50000
