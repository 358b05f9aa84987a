# The learning-curve protocol of docs/learning.md: 3 seeds, 10 epochs, one update per env step (the
# trainer's default), 100 eval episodes per epoch. Used for td3_caher's curves under the faithful
# presets (docs/learning.md); about 23 min per run with two runs side by side on 2 cores.
description: the docs' learning-curve protocol, 3 seeds x 10 epochs, 100 eval episodes
seeds: [0, 1, 2]
epochs: {push: 10, pick_and_place: 10}
eval_episodes: 100
demo_cap: null
overrides: []
# Seconds per epoch of one run, two runs side by side, one torch thread each (docs/learning.md: 22-23 min
# for 10 epochs).
epoch_s: {default: 135}
# The CPU epoch_s was measured on (no speed probe recorded there, so the plan does not scale it).
probe_ref: {cpu: "a 2-core x86-64 VM with AVX-512 and AMX-BF16"}
start_s: 10
