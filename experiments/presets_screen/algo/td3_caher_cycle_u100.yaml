# @package _global_
# td3_caher with the HER code's target schedule (polyak 0.95, i.e. tau 0.05, once per cycle of updates) at 100
# updates per cycle: one cell of the 5-seed PickAndPlace screen (screen5.yaml).
defaults:
  - td3_caher
  - _self_
algo: td3_caher_cycle_u100
agent:
  random_eps: 0.0  # the td3_caher base it was screened on (td3_caher.yaml had 0.0 then)
  target_update: cycle
  tau: 0.05
train:
  updates_per_cycle: 100
