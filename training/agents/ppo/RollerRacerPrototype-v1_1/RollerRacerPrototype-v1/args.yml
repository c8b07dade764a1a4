algo: ppo
env: RollerRacerPrototype-v1
env_kwargs:
  max_episode_steps: 15000
  action_mode: velocity
  reward_axis: start_heading
  render_mode: null
gym_packages:
- roller_racer
seed: 0
