name: push
env_id: FetchPush-v4
max_episode_steps: 50
