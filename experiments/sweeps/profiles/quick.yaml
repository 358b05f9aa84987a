# The ordering of the methods on a 2-core machine in about an hour: 3 seeds, 6 epochs, fp32. Why these numbers:
# - train.updates_per_cycle=40 (0.4 updates per env step, the original HER code's 40 per cycle):
#   per wall second it learns more than one update per step (docs/learning.md), so a short budget
#   buys more epochs, and the learning-time column needs epochs.
# - 20 eval episodes: a success rate to +-0.1 for a fifth of an epoch's env steps (100 would double them).
# - 6 epochs: the ordering the quick profile can show is set by then (the two methods with demos near their
#   plateau, ~0.8, by epoch 4; the three without at chance: the paper took 165-630 min to reach their bests).
# - fp32, the schema's default: the same arithmetic on every CPU. bf16 pays only on CPUs with bf16 matrix
#   units (AMX-BF16, AVX512-BF16), where `precision=bf16` may be asked for; elsewhere it is refused
#   (emulated, about 20x slower: caher.hardware).
# - seeds_per_job: 3: a td3_caher, ddpg or ddpg_her cell's 3 seeds train in one process
#   (train.seeds_per_process=3, docs/stacked.md); in fp32 that is about 1.1x per seed on an AVX2 CPU.
#   DDPGfD and GAIL run one seed per process (they do not stack). `SEEDS_PER_JOB=1` runs every seed alone.
description: the ordering of the methods on 2 cores, about an hour for Table 1
seeds: [0, 1, 2]
epochs: {push: 6, pick_and_place: 6}
eval_episodes: 20
demo_cap: null
seeds_per_job: 3
overrides:
  - train.updates_per_cycle=40
# Seconds per epoch of one run alone, two processes side by side, one torch thread each, on the CPU that
# `epoch_cpu` names; the plan scales them to the machine it runs on (experiments/probe.py). A 3-seed job's
# epoch is 3 x stacked_epoch_cost x epoch_s.
epoch_s: {default: 31, gail: 15, ddpgfd: 34}
stacked_epoch_cost: 0.86
start_s: 10
