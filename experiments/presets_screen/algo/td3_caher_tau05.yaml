# @package _global_
# td3_caher as it was before TD3's tau: the HER code's tau 0.05 after every delayed update (the screen's
# reference; its rows in reports/results/screen/ are this preset).
defaults:
  - td3_caher
  - _self_
algo: td3_caher_tau05
agent:
  random_eps: 0.0  # the td3_caher base it was screened on (td3_caher.yaml had 0.0 then)
  tau: 0.05
