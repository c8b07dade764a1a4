# rl-zoo3 hyper-parameters of roller_racer/configs/ppo.yaml for ppo on RollerRacer-v0, written by
# `roller-racer zoo-config`. Train with:
#   python -m rl_zoo3.train --algo ppo --env RollerRacer-v0 --gym-packages roller_racer.lab.zoo --conf-file <this file>
# (--gym-packages roller_racer: the same with the zoo's DummyVecEnv of single envs)
RollerRacer-v0:
  n_timesteps: 400000
  n_envs: 32
  policy: MlpPolicy
  env_kwargs:
    max_episode_steps: 5000
    action_mode: velocity
  normalize:
    norm_obs: true
    norm_reward: true
  policy_kwargs:
    net_arch:
    - 64
    - 64
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  gamma: 0.999
  gae_lambda: 0.98
  learning_rate: 0.0003
  clip_range: 0.2
  ent_coef: 0.0
  use_sde: true
  callback:
  - roller_racer.lab.train.SteadySpeedEval:
      every: 50000
      seconds: 200.0
      tail: 60.0
