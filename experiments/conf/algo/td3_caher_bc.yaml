# @package _global_
# Beyond the paper: td3_caher plus behaviour cloning on the batch's demo rows with Nair et al.'s
# (2018) Q-filter. Everything else is td3_caher's, departures included (curiosity, lambda_h = 0.5,
# action loss 1, 2000 high demos at 1:1, Gaussian exploration only: agent.random_eps = 0, Algorithm 1
# line 12). The BC term is Nair et al.'s form, sum over action dims of (pi(s) - a)^2 kept where
# Q(s, a) > Q(s, pi(s)), averaged over the demo rows, weight 10 (our choice; the HER code's demo variant weights
# the Q loss 0.001 and BC 0.0078 = 1/128). See docs/presets.md#td3_caher_bc.
defaults:
  - td3_caher
algo: td3_caher_bc
actor:
  bc_weight: 10.0
  bc_qfilter: true
agent:
  random_eps: 0.0  # Gaussian exploration only, as its comment says (td3_caher has 0.3)
