# sb3-contrib's RecurrentPPO (rl-zoo3's ppo_lstm): PPO with an LSTM of 64 units before the
# actor's and the critic's MLPs, which carries what the policy has seen over an episode.
# ppo.yaml's settings otherwise (gSDE, gamma 0.999, VecNormalize), with rollouts of 128
# steps per env and two minibatches per rollout: an LSTM minibatch costs many MLP ones
# (measured here on one core: 0.8 ms per env step with these, 3.2 ms with 512-step rollouts
# in minibatches of 1024, 2.4 ms with 128 in minibatches of 512).
algo: ppo_lstm
total_timesteps: 400000
num_envs: 16
max_episode_steps: 5000
env:
  action_mode: velocity
  phase_clock: null
policy: MlpLstmPolicy
normalize:
  norm_obs: true
  norm_reward: true
policy_kwargs:
  net_arch: [64, 64]
  lstm_hidden_size: 64
hyperparams:
  n_steps: 128
  batch_size: 1024
  n_epochs: 10
  gamma: 0.999
  gae_lambda: 0.98
  learning_rate: 3.0e-4
  clip_range: 0.2
  ent_coef: 0.0
  use_sde: true
eval:
  every: 50000
  seconds: 200
  tail: 60
checkpoint_every: 100000
