# @package _global_
# td3_caher with TD3's target schedule: tau 0.005 after every delayed actor update (td3_caher's preset now).
defaults:
  - td3_caher
  - _self_
algo: td3_caher_tau_td3
agent:
  random_eps: 0.0  # the td3_caher base it was screened on (td3_caher.yaml had 0.0 then)
  tau: 0.005
