# Tables 1-2's demo methods run long enough to plateau: the verdicts profile's settings (40 updates per cycle, 20
# eval episodes, 5 seeds a cell stacked in one process) for 30 epochs on Push and 40 on PickAndPlace, where the
# verdicts runs (12 / 15 epochs) were still rising (their best EMA peaks at the last epoch). The report measures
# "at plateau" as the slope of success over the last 5 epochs with its interval (reports.stats.plateau_slope).
# DDPGfD anneals PER's beta over the whole run, so its plateau runs are runs of their own from epoch 1 (their
# first 12 / 15 epochs are not the verdicts runs'); td3_caher's are the same run as far as those go, and a
# machine that holds the verdicts runs' dirs can go on from them: extend_from=verdicts (docs/sweeps.md).
#   caher-sweep table1,table2 profile=plateau only=td3_caher,ddpgfd jobs=2
description: Tables 1-2's demo methods to their plateau, 5 seeds x 30 / 40 epochs at 40 updates per cycle
seeds: [0, 1, 2, 3, 4]
epochs: {push: 30, pick_and_place: 40}
eval_episodes: 20
demo_cap: null
seeds_per_job: 5
overrides:
  - train.updates_per_cycle=40
epoch_s: {default: 45, ddpgfd: 52}
stacked_epoch_cost: 0.9
probe_ref: {update_ms: 16.0, step_ms: 1.3, cpu: "AMD EPYC, 2 cores, kernels AVX2, bf16 units: none"}
update_share: {default: 0.79, ddpgfd: 0.82}
start_s: 10
