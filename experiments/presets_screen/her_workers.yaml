# DDPG+HER as the HER code ran it for its Fetch results, 19 workers' episodes a cycle and their gradients averaged
# (ddpg_her_workers19; docs/presets.md#ddpg_her), on Push: profile her_workers, 3 seeds x 10 of the HER code's
# epochs (950 k env steps a seed). Run with
#   caher-sweep her_workers defs_dir=experiments/presets_screen profile=her_workers jobs=2
reproduces: DDPG+HER baseline as the HER code ran it (not a figure of the paper)
methods: [ddpg_her_workers19]
tasks: [push]
axes:
  demos.quality: [high]
  demos.count: [2000]
  demos.ratio: ["1:1"]
