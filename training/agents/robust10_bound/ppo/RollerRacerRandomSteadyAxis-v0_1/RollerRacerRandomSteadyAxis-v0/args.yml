algo: ppo
env: RollerRacerRandomSteadyAxis-v0
env_kwargs:
  max_episode_steps: 5000
  action_mode: velocity
  domain_randomization: 0.1
  heading_tau: 20.0
  render_mode: null
gym_packages:
- roller_racer
seed: 2
