# @package _global_
# Beyond the paper: td3_caher plus behaviour cloning on the batch's demo rows with Nair et al.'s
# (2018) Q-filter, and Gaussian exploration noise only (Algorithm 1, line 12: no uniformly random
# actions). Everything else is td3_caher's (curiosity, lambda_h = 0.5, action loss 1, 2000 high
# demos at 1:1). Measured against td3_caher in the README (Benchmarks, Learning).
defaults:
  - td3_caher
algo: td3_caher_bc
agent:
  random_eps: 0.0
actor:
  bc_weight: 10.0
  bc_qfilter: true
