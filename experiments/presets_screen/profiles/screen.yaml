# Screening of td3_caher's presets: 3 seeds, 20 epochs on PickAndPlace (10 on Push), 50 eval episodes,
# the quick profile's update rate (train.updates_per_cycle=40, 2000 updates per epoch), fp32, each cell's
# 3 seeds in one process. Epoch times as the quick profile's td3_caher (measured on a 2-core AVX2 AMD EPYC).
description: td3_caher preset screening, 3 seeds x 20 epochs at 40 updates per cycle
seeds: [0, 1, 2]
epochs: {push: 10, pick_and_place: 20}
eval_episodes: 50
demo_cap: null
seeds_per_job: 3
overrides:
  - train.updates_per_cycle=40
epoch_s: {default: 47}
stacked_epoch_cost: 0.9
probe_ref: {update_ms: 16.0, step_ms: 1.3, cpu: "AMD EPYC, 2 cores, kernels AVX2, bf16 units: none"}
update_share: {default: 0.77}
start_s: 10
