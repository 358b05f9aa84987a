# The ordering of the methods on a 2-core machine over lunch: 3 seeds, the whole of Table 1 in 40 minutes
# (measured on the idle 2-core machine, two processes side by side). Why these numbers:
# - train.updates_per_cycle=40 (0.4 updates per env step, the original HER code's 40 per cycle):
#   per wall second it learns more than one update per step (docs/learning.md), so a short budget
#   buys more epochs, and the learning-time column needs epochs.
# - 20 eval episodes: a success rate to +-0.1 for a fifth of an epoch's env steps (100 would double them).
# - 6 epochs: the ordering the quick profile can show is set by then (the two methods with demos near their
#   plateau, ~0.8, by epoch 4; the three without at chance: the paper took 165-630 min to reach their bests).
#   More epochs mostly lift the smoothed best out of the EMA's ~10-epoch lag: 12 would still fit in ~80 min.
# - seeds_per_job: 3 with agent.precision=bf16: a td3_caher, ddpg or ddpg_her cell's 3 seeds train in one
#   process (train.seeds_per_process=3, docs/stacked.md), their hidden layers in bfloat16, which this CPU's
#   matrix units run faster; DDPGfD and GAIL run one seed per process (not stacked), in bf16 too, so that
#   every method of the table has the same arithmetic. `make reproduce-table1 SEEDS_PER_JOB=1` runs every
#   seed alone (same bf16), the comparison the README's wall times come from.
description: the ordering of the methods on 2 cores, about 40 minutes for Table 1
seeds: [0, 1, 2]
epochs: {push: 6, pick_and_place: 6}
eval_episodes: 20
demo_cap: null
seeds_per_job: 3
overrides:
  - train.updates_per_cycle=40
  - agent.precision=bf16
# Seconds per epoch of one run alone, two processes side by side on the idle 2-core machine, one torch thread
# each (seeds_per_job=1 sweep: 3.0-3.3 min per 6-epoch run, DDPGfD 3.3, GAIL 1.5); a 3-seed job's epoch is
# 3 x stacked_epoch_cost x epoch_s (measured: 7.4-8.4 min per 6-epoch job). The plan then says 40 and 45 min,
# as measured.
epoch_s: {default: 31, gail: 15, ddpgfd: 34}
stacked_epoch_cost: 0.86
start_s: 10
