# A2C on RollerRacer-v0: PPO's episodes and discount (100 s episodes, gamma 0.999: a 20 s
# horizon, the friction time constant), one gradient step per 16 x 64-step rollout, and,
# as PPO, gSDE: with white Gaussian noise (the benchmark's a2c-v1 entry, learning rate
# 7e-4) A2C learned nothing in 600k steps (0.01 of the bound over 5 seeds). With gSDE and
# 7e-4 one run reached the bound at 75k steps and fell back to standing still by 150k; at
# 2e-4 it reached it at 425k and stayed: 3e-4 is between the two.
# The observations go to the policy as they are (norm_obs: false): with VecNormalize's
# running statistics of them (the benchmark's a2c-v2 entry) three of five seeds circled or
# never found the stroke (IQM 0.72); as they are, all five reach 0.98-1.00 of the bound.
# The final models can stand still when deterministic (the stroke moves into the gSDE
# noise), so the best model, not the last, is the agent.
algo: a2c
total_timesteps: 600000
num_envs: 16
max_episode_steps: 5000
env:
  action_mode: velocity
  phase_clock: null
normalize:
  norm_obs: false
  norm_reward: true
policy_kwargs:
  net_arch: [64, 64]
hyperparams:
  n_steps: 64
  gamma: 0.999
  gae_lambda: 0.98
  learning_rate: 3.0e-4
  use_sde: true
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
eval:
  every: 25000
  seconds: 200
  tail: 60
checkpoint_every: 100000
