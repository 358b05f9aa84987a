# @package _global_
# TD3 + HER (future, k=4). No demos, uniform trajectory replay, plain hindsight rewards.
algo: td3_her
agent:
  learner: td3
replay:
  her: true
