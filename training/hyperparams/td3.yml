# rl-zoo3 hyper-parameters of roller_racer/configs/td3.yaml for td3 on RollerRacer-v0, written by
# `roller-racer zoo-config`. Train with:
#   python -m rl_zoo3.train --algo td3 --env RollerRacer-v0 --gym-packages roller_racer.lab.zoo --conf-file <this file>
# (--gym-packages roller_racer: the same with the zoo's DummyVecEnv of single envs)
RollerRacer-v0:
  n_timesteps: 300000
  n_envs: 4
  policy: MlpPolicy
  env_kwargs:
    max_episode_steps: 5000
    action_mode: velocity
  normalize:
    norm_obs: true
    norm_reward: false
  policy_kwargs:
    net_arch:
    - 128
    - 128
  noise_type: normal
  noise_std: 0.3
  buffer_size: 300000
  learning_starts: 5000
  batch_size: 256
  gamma: 0.999
  learning_rate: 0.0003
  train_freq: 64
  gradient_steps: 32
  n_steps: 16
  callback:
  - roller_racer.lab.train.SteadySpeedEval:
      every: 10000
      seconds: 200.0
      tail: 60.0
