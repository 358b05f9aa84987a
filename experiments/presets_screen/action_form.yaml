# Eq. 17's action loss in its per-sample form: lambda * ||pi(s)||^2 summed over the 4 action dimensions, which
# is actor.action_l2 = 4 in the form td3_caher runs (the HER code's lambda * mean(pi(s)^2) over the batch and the
# action dimensions, caher.agent.actor_loss). Table 1's two td3_caher cells (2000 high-quality demos, 1:1) at
# the verdicts budget, beside their committed lambda = 1 runs (reports/results/verdicts/table1); judged by the
# verdict rules in docs/presets.md, "The action-loss form". Run with
#   caher-sweep action_form defs_dir=experiments/presets_screen profile=verdicts jobs=2
reproduces: action-loss form (not a figure of the paper)
methods: [td3_caher]
tasks: [push, pick_and_place]
axes:
  demos.quality: [high]
  demos.count: [2000]
  demos.ratio: ["1:1"]
  actor.action_l2: [4]
