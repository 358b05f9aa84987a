# @package _global_
# td3_caher at 40 updates per cycle (td3_caher_u40, the preset the 5-seed screen kept) with each trajectory ranked
# per part instead of jointly (caher.ranking: per_part): the ranking on the preset's own base, not the old tau
# 0.05 one (td3_caher_per_part). One cell of the 5-seed PickAndPlace screen (screen5.yaml).
defaults:
  - td3_caher
  - _self_
algo: td3_caher_u40_per_part
train:
  updates_per_cycle: 40
caher:
  ranking: per_part
agent:
  random_eps: 0.0  # the td3_caher base it was screened on (td3_caher.yaml had 0.0 then)
