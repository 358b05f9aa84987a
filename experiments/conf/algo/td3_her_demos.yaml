# @package _global_
# TD3 + HER + demo replay (2000 high-quality demos, 1:1 demo:agent per batch). No curiosity,
# lambda_h = 1, no action loss: measures the effect of demos alone.
algo: td3_her_demos
agent:
  learner: td3
replay:
  her: true
demos:
  count: 2000
  quality: high
  ratio: "1:1"
