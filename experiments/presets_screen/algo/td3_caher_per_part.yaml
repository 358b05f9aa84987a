# @package _global_
# td3_caher with one curiosity ranking per part (agent R, demos D) instead of one over R u D.
defaults:
  - td3_caher
  - _self_
algo: td3_caher_per_part
caher:
  ranking: per_part
agent:
  random_eps: 0.0  # the td3_caher base it was screened on (td3_caher.yaml had 0.0 then)
  tau: 0.05
