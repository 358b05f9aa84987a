# DDPG+HER as the HER code ran it (ddpg_her_workers19: 19 workers' 38 episodes a cycle, 40 steps of a 4864-transition
# batch, a 19 M-transition buffer) on Push, 3 seeds x 10 of the HER code's epochs (50 cycles x 38 episodes = 1900
# episodes, 95 k env steps an epoch; 950 k env steps a seed). With 19 workers the HER code's Push reaches 0.89 at
# epoch 9 (../shared/REFERENCE.md), so 10 epochs reach the env steps to 0.5 if it learns as the HER code did.
# One process a seed. 100 eval episodes an epoch (5 % of an epoch's episodes; the HER code tests 380).
# Seconds per epoch: 720, from 5 of an epoch's 50 cycles timed for seed 0 on Push (72 s: 13 s collecting 9500 env
# steps, 58 s for 200 updates of 4864, 1 torch thread) on the 2-core AMD EPYC (AVX2) with two other training runs on
# its cores, times 10; 10 cycles under heavier load took 285 s (24 min an epoch), and about 8 s of CPU a cycle,
# 7 min an epoch on a free core (docs/presets.md#ddpg_her).
#   caher-sweep her_workers defs_dir=experiments/presets_screen profile=her_workers jobs=2
description: DDPG+HER with 19 workers' episodes and averaged gradients (ddpg_her_workers19) on Push, 3 seeds x 10 HER-code epochs
seeds: [0, 1, 2]
tasks: [push]
epochs: {push: 10}
eval_episodes: 100
demo_cap: null
seeds_per_job: 1
overrides:
  - train.updates_per_cycle=40
epoch_s: {default: 720}
stacked_epoch_cost: 0.9
probe_ref: {update_ms: 16.0, step_ms: 1.3, cpu: "AMD EPYC, 2 cores, kernels AVX2, bf16 units: none"}
update_share: {default: 0.8}
start_s: 30
