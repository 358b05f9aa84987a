# The 5-seed screen of td3_caher's update rate and target schedule (screen5.yaml): 5 seeds, 30 epochs on
# PickAndPlace, 50 eval episodes, fp32, each cell's 5 seeds in one process. Updates per cycle come from each
# preset (no profile override: it is the axis screened). Epoch times as the verdicts profile's td3_caher at 40
# updates per cycle, measured on a 2-core AMD EPYC (AVX2 only); the 20-update cells take about 0.6 of that.
description: td3_caher update rate x target schedule, 5 seeds x 30 epochs on PickAndPlace
seeds: [0, 1, 2, 3, 4]
epochs: {push: 30, pick_and_place: 30}
eval_episodes: 50
demo_cap: null
seeds_per_job: 5
overrides: []
epoch_s: {default: 47}
stacked_epoch_cost: 0.9
probe_ref: {update_ms: 16.0, step_ms: 1.3, cpu: "AMD EPYC, 2 cores, kernels AVX2, bf16 units: none"}
update_share: {default: 0.77}
start_s: 10
departs:
  train.updates_per_cycle: "updates per cycle is the axis this screen varies, set by each preset"
