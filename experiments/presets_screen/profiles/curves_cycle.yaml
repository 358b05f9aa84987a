# The curves protocol (profiles/curves.yaml: one update per env step, 100 eval episodes, 3 seeds x 20 epochs, fp32)
# on PickAndPlace with the HER code's target schedule, polyak 0.95 once per cycle of updates, in place of
# td3_caher's TD3 tau 0.005 at every delayed update (Algorithm 1, line 26). docs/learning.md has the curves:
#   caher-sweep table1 defs_dir=experiments/presets_screen profile=curves_cycle only=td3_caher jobs=1
description: the curves protocol on PickAndPlace with the HER code target schedule (polyak 0.95 once per cycle)
seeds: [0, 1, 2]
tasks: [pick_and_place]
epochs: {push: 10, pick_and_place: 20}
eval_episodes: 100
demo_cap: null
seeds_per_job: 3
overrides:
  - agent.target_update=cycle
  - agent.tau=0.05
epoch_s: {default: 100}
stacked_epoch_cost: 0.9
probe_ref: {update_ms: 16.0, step_ms: 1.3, cpu: "AMD EPYC, 2 cores, kernels AVX2, bf16 units: none"}
update_share: {default: 0.85}
start_s: 10
departs:
  train.updates_per_cycle: "the target-schedule screen as it ran (reports/results/curves_cycle), at the trainer's default 100"
