# @package _global_
# td3_caher at 40 updates per cycle (td3_caher_u40, the preset the 5-seed screen kept) with the HER code's
# uniformly random actions (agent.random_eps 0.3) beside Gaussian noise: random_eps on the preset's own base, not
# the old tau 0.05 one (td3_caher_eps03). One cell of the 5-seed PickAndPlace screen (screen5.yaml).
defaults:
  - td3_caher
  - _self_
algo: td3_caher_u40_eps03
train:
  updates_per_cycle: 40
agent:
  random_eps: 0.3
