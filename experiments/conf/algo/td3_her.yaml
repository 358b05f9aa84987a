# @package _global_
# TD3 + HER (future, k = 4; Fujimoto et al. 2018 + Andrychowicz et al. 2017): td3_her_demos without demos, i.e.
# td3_caher with no demos and none of its CAHER parts (uniform trajectory replay, plain HER rewards, no action
# loss). Same departures as td3_caher (docs/presets.md#td3_her): the HER code's defaults where TD3 is silent
# (obs/goal normalisation, TD targets clipped to [-1/(1-gamma), 0], TD3's tau 0.005 applied every policy_delay
# = 2 updates, Algorithm 1 line 26), future goals t+1..T, 100 updates per cycle, the HER code's uniformly random actions beside Gaussian
# noise (agent.random_eps 0.3, as td3_caher, whose 5-seed screen chose it; TD3 alone explores with Gaussian noise only). TD3's own numbers (400-300 nets, lr 1e-3, sigma 0.1,
# batch 100) are replaced by the paper's shared settings (3x256, batch 256, sigma 0.2); tau is TD3's 0.005.
algo: td3_her
agent:
  learner: td3
  random_eps: 0.3
  tau: 0.005
replay:
  her: true
  relabel_prob: 0.8
