algo: a2c
env: RollerRacer-v0
env_kwargs:
  max_episode_steps: 5000
  action_mode: velocity
  render_mode: null
gym_packages:
- roller_racer
seed: 0
