# The paper's scale: 5 seeds, one update per env step, 100 eval episodes, enough epochs for every
# method's curve to reach its plateau (the paper's curves do not state their epoch range; its
# Table 1 learning times run to 630 minutes, so PickAndPlace gets twice Push's epochs).
description: the paper's scale, 5 seeds; days on 2 cores, meant for a cluster
seeds: [0, 1, 2, 3, 4]
epochs: {push: 50, pick_and_place: 100}
eval_episodes: 100
demo_cap: null
overrides: []
# Seconds per epoch of one run at one update per env step, one torch thread (estimate).
epoch_s: {default: 75, gail: 25, ddpgfd: 120}
# The CPU epoch_s was measured on (no speed probe recorded there, so the plan does not scale it).
probe_ref: {cpu: "a 2-core x86-64 VM with AVX-512 and AMX-BF16, as an estimate"}
start_s: 10
