# @package _global_
# TD3 + HER + demo replay (2000 high-quality demos, 1:1 demo:agent per batch): td3_caher with its three CAHER
# parts off - no curiosity (uniform trajectory replay), lambda_h = 1 (plain HER rewards), no action loss - so it
# measures the effect of demos alone, and each part alone when switched back on (caher.curiosity=true,
# caher.lambda_h=0.5, actor.action_l2=1). Everything else, departures included, is td3_caher's
# (docs/presets.md#td3_her_demos): TD3 (Fujimoto et al. 2018) with the HER code's defaults where it is silent,
# future goals t+1..T, 100 updates per cycle, and td3_caher's exploration (agent.random_eps 0.3, the HER
# code's uniformly random actions beside Gaussian noise, which td3_caher's 5-seed screen chose; Algorithm 1 line 12
# writes Gaussian noise only).
algo: td3_her_demos
agent:
  learner: td3
  random_eps: 0.3
  tau: 0.005
replay:
  her: true
  relabel_prob: 0.8
demos:
  count: 2000
  quality: high
  ratio: "1:1"
