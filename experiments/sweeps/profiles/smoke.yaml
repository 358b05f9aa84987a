# Seconds per run, for CI: proves the plumbing, not the learning. Demo counts are capped at 20:
# every demo cell uses a 20-episode set of its task and quality made for the smoke profile
# (the 2000- and 20000-episode standard sets take minutes to build), and the plan says so.
description: plumbing check for CI, seconds per run; learns nothing
seeds: [0]
epochs: {push: 1, pick_and_place: 1}
eval_episodes: 2
demo_cap: 20
overrides:
  - train.episodes_per_epoch=2
  - train.updates_per_cycle=5
# Seconds per epoch of one run at this profile, one torch thread, and per process start (imports, env and
# MLflow set-up, which dominate here): Table 1's 10 runs took 1.2 min two at a time on a 2-core AMD EPYC (AVX2).
# Not scaled to other machines (a start is mostly imports, not updates or env steps).
epoch_s: {default: 2}
probe_ref: {cpu: "AMD EPYC, 2 cores, kernels AVX2, bf16 units: none"}
start_s: 12
departs:
  train.updates_per_cycle: "a CI-sized check of every code path (5 updates a cycle), not a learning run"
