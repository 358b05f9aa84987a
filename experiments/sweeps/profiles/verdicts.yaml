# Every grid of the paper at the 5 seeds a side that the claims' verdicts need (reports/stats.py: fewer
# seeds give "too few seeds"), at the quick profile's update rate. Why not the quick profile at 5 seeds:
# - its 6 epochs stop td3_caher before its plateau (Push 0.88 best, 0.72 final in the quick Table 1), so
#   "slower" and "alike" could not be told apart;
# - at 5 seeds its Table 1 alone would take about 1.5 h on 2 cores (fp32), past the hour it is meant for.
# Why these numbers:
# - train.updates_per_cycle=40 (the HER code's n_batches): per wall second it learns more than one update per
#   env step (docs/learning.md), and it is the rate of the PickAndPlace screen (docs/presets.md).
# - 15 epochs on PickAndPlace: in that screen td3_caher (TD3's tau) averaged 0.87 over epochs 8-10 and 0.90
#   over epochs 13-15, 0.85 over 18-20: flat after about epoch 12.
# - 12 epochs on Push: under the curves protocol Push is flat from about epoch 8 (0.92, 0.89, 0.92 over
#   epochs 8-10).
# - Checked on this profile's own Table 1 cells (td3_caher, 5 seeds, reports/results/verdicts/table1/;
#   `caher-report curves --window 3`): PickAndPlace 0.82 / 0.91 / 0.90 over epochs 7-9 / 10-12 / 13-15,
#   Push 0.86 / 0.91 over epochs 7-9 / 10-12: both flat over their last 6 epochs, within the intervals.
# - 20 eval episodes (as quick): a reading's success has a standard error of about 0.11 at 0.5; 100 would add a
#   fifth of each epoch's env steps. The speed verdicts take each seed's first raw reading at or above 0.5, once
#   an epoch here, so their intervals are as wide as an epoch's 5 k env steps (docs/reports.md, Statistics).
# - seeds_per_job 5: a td3_caher, ddpg or ddpg_her cell's 5 seeds in one process (docs/stacked.md);
#   DDPGfD and GAIL run one seed per process.
# A grid cut off resumes where it stopped (its run dirs), and a grid run over several machines finishes
# with committed=reports/results/verdicts (docs/sweeps.md, "A grid over several machines").
#   caher-sweep table1 profile=verdicts      then table2, demos, ratio, lambda (or make reproduce-all PROFILE=verdicts)
description: every grid at 5 seeds (the verdicts' minimum), 12 / 15 epochs at 40 updates per cycle
seeds: [0, 1, 2, 3, 4]
epochs: {push: 12, pick_and_place: 15}
eval_episodes: 20
demo_cap: null
seeds_per_job: 5
overrides:
  - train.updates_per_cycle=40
# As the quick profile (same update rate and eval episodes): seconds per epoch of one run measured on a
# 2-core AMD EPYC (AVX2 only, fp32), scaled to the machine by the probe.
epoch_s: {default: 45, ddpg: 42, ddpg_her: 42, ddpgfd: 52, gail: 15}
stacked_epoch_cost: 0.9
probe_ref: {update_ms: 16.0, step_ms: 1.3, cpu: "AMD EPYC, 2 cores, kernels AVX2, bf16 units: none"}
update_share: {default: 0.79, ddpg: 0.78, ddpg_her: 0.76, ddpgfd: 0.82, gail: 0.34}
start_s: 10
