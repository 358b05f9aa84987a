# Behaviour cloning alone: GAIL's policy mean after the BC start, no GAIL update (train.updates_per_cycle=0),
# one epoch of 100 eval episodes. docs/presets.md#gail:
#   caher-sweep table1 defs_dir=experiments/presets_screen profile=bc_only only=gail jobs=1
description: behaviour cloning alone, GAIL policy mean after +extra.bc_steps=10000 and no GAIL update (train.updates_per_cycle=0), 3 seeds, 1 epoch, 100 eval episodes
seeds: [0, 1, 2]
tasks: [push]
epochs: {push: 1}
eval_episodes: 100
demo_cap: null
seeds_per_job: 3
overrides:
  - +extra.bc_steps=10000
  - train.updates_per_cycle=0
epoch_s: {default: 45, ddpg: 42, ddpg_her: 42, ddpgfd: 52, gail: 15}
stacked_epoch_cost: 0.9
probe_ref: {update_ms: 16.0, step_ms: 1.3, cpu: "AMD EPYC, 2 cores, kernels AVX2, bf16 units: none"}
update_share: {default: 0.79, ddpg: 0.78, ddpg_her: 0.76, ddpgfd: 0.82, gail: 0.34}
start_s: 10
departs:
  train.updates_per_cycle: "behaviour cloning alone: no GAIL update at all"
