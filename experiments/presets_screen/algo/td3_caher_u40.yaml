# @package _global_
# td3_caher (Algorithm 1's targets: tau 0.005 after every delayed actor update, line 26) at 40 updates per cycle
# (L of line 15): one cell of the 5-seed PickAndPlace screen (screen5.yaml).
defaults:
  - td3_caher
  - _self_
algo: td3_caher_u40
train:
  updates_per_cycle: 40
agent:
  random_eps: 0.0  # the td3_caher base it was screened on (td3_caher.yaml had 0.0 then)
