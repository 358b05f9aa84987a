# @package _global_
# td3_caher with TD3's target schedule (tau 0.005 after every delayed actor update) and the HER code's
# uniformly random actions in 30 % of its steps.
defaults:
  - td3_caher
  - _self_
algo: td3_caher_tau_td3_eps03
agent:
  tau: 0.005
  random_eps: 0.3
