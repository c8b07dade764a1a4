algo: ppo_teacher_student
env_id: RollerRacerRandom-v0
env:
  action_mode: velocity
seed: 0
teacher:
  algo: ppo
  episodes: 102400
  num_envs: 1024
  spread: 0.1
  observation:
  - m1
  - m2
  - I1
  - I2
  - a1
  - a2
  - c1
  - c2
  - b1
  - b2
  - k1
  - k2
  hyperparams:
    n_steps: 1
    batch_size: 256
    n_epochs: 10
    learning_rate: 0.001
    gamma: 0.0
    gae_lambda: 0.0
    ent_coef: 0.0
    clip_range: 0.2
  policy_kwargs:
    net_arch:
    - 64
    - 64
    log_std_init: -1.0
  relative_advantages: null
  strokes:
    gait: waisted
    amplitude:
    - 0.55
    - 0.25
    - 0.2
    rate:
    - 6.0
    - 4.0
    - 2.0
    waist_share:
    - 0.5
    - 0.5
identifier:
  vehicles: 6000
  seed: 1000
  holdout: 0.1
  epochs: 40
  window: 50
  probe_steps: 750
  first_estimate: 550
  every: 5
  hidden:
  - 256
  - 256
