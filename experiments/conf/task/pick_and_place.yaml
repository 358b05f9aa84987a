name: pick_and_place
env_id: FetchPickAndPlace-v4
max_episode_steps: 50
