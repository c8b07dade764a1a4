algo: adaptive_stroke
env:
  action_mode: velocity
identifier:
  spread: 0.1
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
