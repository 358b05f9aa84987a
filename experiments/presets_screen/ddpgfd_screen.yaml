# DDPGfD's unscreened choices against its preset, on PickAndPlace with 2000 low-quality demos (Table 2's DDPGfD
# cell), at the verdicts budget (5 seeds, 15 epochs, 40 updates per cycle): slow targets, either TD3's tau 0.005 at
# each update (ddpgfd_tau005) or the HER code's polyak step once per cycle (ddpgfd_cycle), and Gaussian exploration
# only (ddpgfd_eps0), each switched alone (docs/presets.md#ddpgfd). The screen moved ddpgfd to random_eps 0; its
# 20 runs, with the ddpgfd cell of the preset as screened (random_eps 0.3), are in reports/results/ddpgfd_screen.
# Run with
#   caher-sweep ddpgfd_screen defs_dir=experiments/presets_screen profile=verdicts committed=reports/results/ddpgfd_screen jobs=2
# which counts the three screened cells as done and trains the ddpgfd cell with today's preset.
reproduces: DDPGfD preset screening (not a figure of the paper)
methods: [ddpgfd, ddpgfd_tau005, ddpgfd_cycle, ddpgfd_eps0]
tasks: [pick_and_place]
axes:
  demos.quality: [low]
  demos.count: [2000]
  demos.ratio: ["1:1"]
