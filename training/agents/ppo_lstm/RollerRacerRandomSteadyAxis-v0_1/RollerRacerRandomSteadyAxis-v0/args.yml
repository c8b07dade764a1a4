algo: ppo_lstm
env: RollerRacerRandomSteadyAxis-v0
env_kwargs:
  max_episode_steps: 5000
  action_mode: velocity
  heading_tau: 20.0
  render_mode: null
gym_packages:
- roller_racer
seed: 0
