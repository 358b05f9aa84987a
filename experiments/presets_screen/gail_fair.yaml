# GAIL with fewer discriminator steps, value training past the KL stop and a behaviour-cloning start that its
# updates keep (gail_fair), on Push with 2000 high-quality demos (Table 1's GAIL cell), 3 seeds to 2 M env steps
# (profile gail_fair; docs/presets.md#gail). Run with
#   caher-sweep gail_fair defs_dir=experiments/presets_screen profile=gail_fair jobs=2
reproduces: GAIL baseline screening (not a figure of the paper)
methods: [gail_fair]
tasks: [push]
axes:
  demos.quality: [high]
  demos.count: [2000]
  demos.ratio: ["1:1"]
