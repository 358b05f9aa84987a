# The verdicts profile reading success five times an epoch, for the claims about speed (env steps to success
# 0.5). Read once an epoch, every 5 k env steps, a seed's crossing is known only to within those 5 k, and at
# 5 seeds a side that span alone keeps every speed interval of the verdicts profile wide enough for "cannot
# tell" (README, "How to read it"). Why these numbers:
# - train.evals_per_epoch=5: a reading every 1 k env steps (after 10, 20, 30 and 40 of an epoch's 50 cycles,
#   then at its end), each of the profile's 20 eval episodes on seeds of its own. Training is the same as
#   without them (tests/test_train.py), so the epoch-end curves are the verdicts profile's own.
# - everything else as the verdicts profile: 5 seeds, 12 / 15 epochs, 40 updates per cycle, fp32.
# - Meant for Table 1 (ours against DDPGfD, both tasks: `make reproduce-table1 PROFILE=speed`); any grid runs
#   under it, its runs apart from the verdicts profile's (experiment caher-speed, runs/speed/).
# epoch_s is the verdicts profile's plus four more evaluations: in the verdicts runs an evaluation of 20
# episodes took 1.9 s per seed stacked 5 at a time (time/eval_s, 2-core AMD EPYC, AVX2 only), about 3 s for
# a seed alone; an estimate from those runs, not yet measured under this profile.
description: the verdicts profile with 5 readings of success an epoch, for the speed claims
seeds: [0, 1, 2, 3, 4]
epochs: {push: 12, pick_and_place: 15}
eval_episodes: 20
demo_cap: null
seeds_per_job: 5
overrides:
  - train.updates_per_cycle=40
  - train.evals_per_epoch=5
epoch_s: {default: 53, ddpg: 50, ddpg_her: 50, ddpgfd: 64, gail: 27}
stacked_epoch_cost: 0.9
probe_ref: {update_ms: 16.0, step_ms: 1.3, cpu: "AMD EPYC, 2 cores, kernels AVX2, bf16 units: none"}
update_share: {default: 0.67, ddpg: 0.65, ddpg_her: 0.64, ddpgfd: 0.67, gail: 0.19}
start_s: 10
