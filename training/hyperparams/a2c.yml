# rl-zoo3 hyper-parameters of roller_racer/configs/a2c.yaml for a2c on RollerRacer-v0, written by
# `roller-racer zoo-config`. Train with:
#   python -m rl_zoo3.train --algo a2c --env RollerRacer-v0 --gym-packages roller_racer.lab.zoo --conf-file <this file>
# (--gym-packages roller_racer: the same with the zoo's DummyVecEnv of single envs)
RollerRacer-v0:
  n_timesteps: 600000
  n_envs: 16
  policy: MlpPolicy
  env_kwargs:
    max_episode_steps: 5000
    action_mode: velocity
  normalize:
    norm_obs: false
    norm_reward: true
  policy_kwargs:
    net_arch:
    - 64
    - 64
  n_steps: 64
  gamma: 0.999
  gae_lambda: 0.98
  learning_rate: 0.0003
  use_sde: true
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  callback:
  - roller_racer.lab.train.SteadySpeedEval:
      every: 25000
      seconds: 200.0
      tail: 60.0
