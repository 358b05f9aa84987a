# The three methods without demos at a budget where they can leave chance: Push only, 3 seeds, 50 epochs
# (the paper's DDPG+HER reaches 1.00 on Push, GAIL 0.86, DDPG 0.39), the quick profile's update rate
# (train.updates_per_cycle=40, the HER code's n_batches) and 20 eval episodes, fp32. Run with
#   caher-sweep table1 profile=long only=ddpg_her,ddpg,gail
# Epoch times as measured in the quick profile on a 2-core AMD EPYC (AVX2 only): ddpg and ddpg_her 3 seeds
# in one process, GAIL one seed per process (it does not stack).
description: the no-demo baselines on Push, 3 seeds x 50 epochs
seeds: [0, 1, 2]
tasks: [push]
epochs: {push: 50}
eval_episodes: 20
demo_cap: null
seeds_per_job: 3
overrides:
  - train.updates_per_cycle=40
epoch_s: {default: 45, ddpg: 42, ddpg_her: 42, ddpgfd: 52, gail: 15}
stacked_epoch_cost: 0.9
probe_ref: {update_ms: 16.0, step_ms: 1.3, cpu: "AMD EPYC, 2 cores, kernels AVX2, bf16 units: none"}
update_share: {default: 0.79, ddpg: 0.78, ddpg_her: 0.76, ddpgfd: 0.82, gail: 0.34}
start_s: 10
