# GAIL on Push, 30 epochs, started from OpenAI baselines' BC (mean and log std, on sampled actions:
# +extra.bc_std=true). docs/presets.md#gail:
#   caher-sweep table1 defs_dir=experiments/presets_screen profile=long_gail_bcstd only=gail jobs=1
description: GAIL on Push with OpenAI baselines' BC start (mean and log std on sampled actions, +extra.bc_steps=10000 +extra.bc_std=true), 3 seeds x 30 epochs
seeds: [0, 1, 2]
tasks: [push]
epochs: {push: 30}
eval_episodes: 20
demo_cap: null
seeds_per_job: 3
overrides:
  - +extra.bc_steps=10000
  - +extra.bc_std=true
  - train.updates_per_cycle=40
epoch_s: {default: 45, ddpg: 42, ddpg_her: 42, ddpgfd: 52, gail: 15}
stacked_epoch_cost: 0.9
probe_ref: {update_ms: 16.0, step_ms: 1.3, cpu: "AMD EPYC, 2 cores, kernels AVX2, bf16 units: none"}
update_share: {default: 0.79, ddpg: 0.78, ddpg_her: 0.76, ddpgfd: 0.82, gail: 0.34}
start_s: 10
