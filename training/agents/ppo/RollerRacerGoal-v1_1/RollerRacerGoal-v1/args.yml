algo: ppo
env: RollerRacerGoal-v1
env_kwargs:
  max_episode_steps: 3000
  action_mode: velocity
  phase_clock: 0.4867
  render_mode: null
gym_packages:
- roller_racer
seed: 0
