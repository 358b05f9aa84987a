# The ordering of the methods on a 2-core machine over lunch: 3 seeds, the whole of Table 1 in about
# 90 minutes with two runs side by side. Why these numbers:
# - train.updates_per_cycle=40 (0.4 updates per env step, the original HER code's 40 per cycle):
#   per wall second it learns more than one update per step (docs/learning.md), so a short budget
#   buys more epochs, and the learning-time column needs epochs.
# - 20 eval episodes: a success rate to +-0.1 for a fifth of an epoch's env steps (100 would double them).
# - 6 epochs: what fits 30 runs in the budget at the epoch times measured below.
# - seeds_per_job: 3 with agent.precision=bf16: a td3_caher, ddpg or ddpg_her cell's 3 seeds train in one
#   process (train.seeds_per_process=3, docs/stacked.md), their hidden layers in bfloat16, which this CPU's
#   matrix units run faster; DDPGfD and GAIL run one seed per process (not stacked), in bf16 too, so that
#   every method of the table has the same arithmetic. `make reproduce-table1 SEEDS_PER_JOB=1` runs every
#   seed alone (same bf16), the comparison the README's wall times come from.
description: the ordering of the methods on 2 cores, about 90 minutes for Table 1
seeds: [0, 1, 2]
epochs: {push: 6, pick_and_place: 6}
eval_episodes: 20
demo_cap: null
seeds_per_job: 3
overrides:
  - train.updates_per_cycle=40
  - agent.precision=bf16
# Seconds per epoch of one run, two runs side by side on 2 cores, one torch thread each, with other
# work on the machine (first quick sweep: ddpg 67 s, of which 54 s updates).
epoch_s: {default: 60, gail: 30, ddpgfd: 100}
# a 3-seed job's epoch is estimated at 3 x stacked_epoch_cost x epoch_s
stacked_epoch_cost: 0.8
start_s: 10
