name: reach
env_id: FetchReach-v4
max_episode_steps: 50
