# The curves profile (the docs' learning-curve protocol) run the stacked way: a cell's 3 seeds in one
# process (seeds_per_job: 3, train.seeds_per_process=3) with bf16 hidden layers, for the check that stacking
# and bf16 leave learning within the seed spread of the single-seed fp32 runs (docs/stacked.md).
description: the curves protocol as one 3-seed bf16 process per cell
seeds: [0, 1, 2]
epochs: {push: 10, pick_and_place: 10}
eval_episodes: 100
demo_cap: null
seeds_per_job: 3
overrides:
  - agent.precision=bf16
# Seconds per epoch of one single-seed run, two processes side by side (profile curves); a 3-seed job's
# epoch is estimated at 3 x stacked_epoch_cost of it.
epoch_s: {default: 150}
stacked_epoch_cost: 0.8
# The CPU epoch_s was measured on (no speed probe recorded there, so the plan does not scale it).
probe_ref: {cpu: "a 2-core x86-64 VM with AVX-512 and AMX-BF16"}
start_s: 10
departs:
  train.updates_per_cycle: "the stacked-seeds curves as they ran (reports/results/curves_k3), at the trainer's default 100"
