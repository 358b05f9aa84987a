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
# Seconds per epoch of one run, two processes side by side, one torch thread each, measured in this profile's
# Table 1 sweep on a 2-core AMD EPYC (AVX2 only, fp32): DDPGfD 50-55 s, GAIL 15 s per epoch alone; a 3-seed
# td3_caher job 122 s and a ddpg_her job 114 s per epoch (40.6 and 38.1 s per seed). stacked_epoch_cost 0.9:
# stacked 3 at a time, an fp32 update costs 1/1.15 per seed there (benchmarks/bench_seeds.py --ks 1 3,
# 16.5 against 14.2 ms), and updates are ~0.78 of an epoch; so one seed alone is ~45 s (td3_caher) and ~42 s
# (ddpg, ddpg_her) per epoch. probe_ref is that machine's probe (experiments/probe.py) beside the sweep, and
# update_share each method's time/update_s over its wall time in those runs: the plan scales epoch_s to the
# machine it runs on.
epoch_s: {default: 45, ddpg: 42, ddpg_her: 42, ddpgfd: 52, gail: 15}
stacked_epoch_cost: 0.9
probe_ref: {update_ms: 16.0, step_ms: 1.3, cpu: "AMD EPYC, 2 cores, kernels AVX2, bf16 units: none"}
update_share: {default: 0.79, ddpg: 0.78, ddpg_her: 0.76, ddpgfd: 0.82, gail: 0.34}
start_s: 10
