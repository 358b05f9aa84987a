# The paper's scale: 5 seeds, td3_caher's 40 updates per cycle (experiments.profiles.UPDATES_PER_CYCLE), 100 eval episodes, enough epochs for every
# method's curve to reach its plateau (the paper's curves do not state their epoch range; its
# Table 1 learning times run to 630 minutes, so PickAndPlace gets twice Push's epochs).
description: the paper's scale, 5 seeds; days on 2 cores, meant for a cluster
seeds: [0, 1, 2, 3, 4]
epochs: {push: 50, pick_and_place: 100}
eval_episodes: 100
demo_cap: null
overrides:
  - train.updates_per_cycle=40
# Seconds per epoch of one run: the verdicts profile's, measured at 40 updates per cycle on a 2-core AMD EPYC
# (AVX2 only, fp32), plus 80 more eval episodes (about 5 s at 1.3 ms a step; an estimate), scaled to the machine by
# the probe.
epoch_s: {default: 50, ddpg: 47, ddpg_her: 47, ddpgfd: 57, gail: 20}
stacked_epoch_cost: 0.9
probe_ref: {update_ms: 16.0, step_ms: 1.3, cpu: "AMD EPYC, 2 cores, kernels AVX2, bf16 units: none"}
update_share: {default: 0.79, ddpg: 0.78, ddpg_her: 0.76, ddpgfd: 0.82, gail: 0.34}
start_s: 10
