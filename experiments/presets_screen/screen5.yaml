# td3_caher's update rate and target schedule, chosen on 5 seeds (docs/presets.md, "The 5-seed screen"):
# updates per cycle {20, 40} x {Algorithm 1's delayed tau 0.005, the HER code's tau 0.05 once per cycle} on
# PickAndPlace with 2000 high-quality demos, 30 epochs, 50 eval episodes. 100 updates per cycle (known to stall
# at 3 seeds) is td3_caher_u100 / td3_caher_cycle_u100, run with only=... where the budget allows. On the preset
# that screen keeps (td3_caher_u40), the ranking per part and random_eps 0.3: td3_caher_u40_per_part,
# td3_caher_u40_eps03. Run with
#   caher-sweep screen5 defs_dir=experiments/presets_screen profile=screen5 jobs=2 only=td3_caher_u40,td3_caher_cycle_u40,td3_caher_u20,td3_caher_cycle_u20
#   caher-sweep screen5 defs_dir=experiments/presets_screen profile=screen5 jobs=2 only=td3_caher_u40_per_part,td3_caher_u40_eps03
reproduces: preset screening (not a figure of the paper)
methods: [td3_caher_u40, td3_caher_cycle_u40, td3_caher_u20, td3_caher_cycle_u20, td3_caher_u40_per_part, td3_caher_u40_eps03,
          td3_caher_u100, td3_caher_cycle_u100]
tasks: [pick_and_place]
axes:
  demos.quality: [high]
  demos.count: [2000]
  demos.ratio: ["1:1"]
