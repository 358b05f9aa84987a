# The learning-curve protocol of docs/learning.md: 3 seeds, 20 epochs on PickAndPlace and 10 on Push, one
# update per env step (the trainer's default, 5000 updates per epoch), 100 eval episodes per epoch, fp32,
# each cell's 3 seeds in one process. td3_caher's presets are confirmed under it (docs/presets.md): its goal is
# >= 0.95 mean success by epoch 20 on PickAndPlace and by epoch 10 on Push.
#   caher-sweep table1 profile=curves only=td3_caher jobs=2
description: the docs' learning-curve protocol, 3 seeds x 20 epochs (PickAndPlace) / 10 (Push), 100 eval episodes
seeds: [0, 1, 2]
epochs: {push: 10, pick_and_place: 20}
eval_episodes: 100
demo_cap: null
seeds_per_job: 3
overrides: []
# Seconds per epoch of one seed, two 3-seed processes side by side, one torch thread each: the quick profile's
# td3_caher job (2000 updates, 122 s per 3-seed epoch on a 2-core AMD EPYC, AVX2 only, fp32) scaled to 5000
# updates and 100 eval episodes; stacked_epoch_cost as the quick profile's.
epoch_s: {default: 100}
stacked_epoch_cost: 0.9
probe_ref: {update_ms: 16.0, step_ms: 1.3, cpu: "AMD EPYC, 2 cores, kernels AVX2, bf16 units: none"}
update_share: {default: 0.85}
start_s: 10
departs:
  train.updates_per_cycle: "the docs' learning-curve protocol as it ran (100 updates per cycle, the trainer's default), kept so that reports/results/curves rebuilds"
