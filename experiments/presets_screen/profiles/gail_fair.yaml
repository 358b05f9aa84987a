# GAIL's fair-baseline preset (gail_fair: 2 discriminator steps a round, value training past the KL stop, a
# behaviour-cloning start kept by a BC term) on Push to 2 M env steps: 400 epochs of 100 episodes x 50 steps, 3 seeds,
# one process a seed (GAIL does not stack seeds), 20 eval episodes an epoch as the verdicts profile. Seconds per
# epoch: 8-9 measured (2 epochs of gail_fair, seed 0, with two other runs on the 2 cores; the 10000-step BC start
# and the demo set are not in it).
# docs/presets.md#gail:
#   caher-sweep gail_fair defs_dir=experiments/presets_screen profile=gail_fair jobs=2
description: GAIL without its measured handicaps (gail_fair) on Push to 2 M env steps, 3 seeds x 400 epochs
seeds: [0, 1, 2]
tasks: [push]
epochs: {push: 400}
eval_episodes: 20
demo_cap: null
seeds_per_job: 1
overrides:
  - train.updates_per_cycle=40
epoch_s: {default: 9, gail_fair: 9}
stacked_epoch_cost: 0.9
probe_ref: {update_ms: 16.0, step_ms: 1.3, cpu: "AMD EPYC, 2 cores, kernels AVX2, bf16 units: none"}
update_share: {default: 0.34}
start_s: 30
