# @package _global_
# ddpg_her as the HER code ran it for its Fetch results: 19 workers (openai/baselines her/README.md reproduces
# Plappert et al. 2018, arXiv:1802.09464, with --num_cpu 19; openai/baselines her/experiment/config.py), in one
# process. In openai/baselines
# her/experiment/config.py (DEFAULT_PARAMS) each worker collects rollout_batch_size = 2 episodes a cycle, samples
# batch_size = 256 transitions from a buffer of its own of buffer_size = 1e6 and takes n_batches = 40 steps a
# cycle, and MpiAdam averages the 19 workers' gradients before each step (the normalisers' statistics are
# summed over workers too). The mean of 19 batch means of 256 is the mean over one batch of 19 x 256 drawn from the
# union of their episodes, so one learner here takes the same 40 steps a cycle of the averaged gradient:
#   train.n_envs 38                 19 workers x 2 episodes a cycle
#   agent.batch_size 4864           19 x 256 transitions a step
#   replay.capacity 19000000        every worker's 1e6 transitions (HER code: one 1e6 buffer per worker)
#   train.updates_per_cycle 40      n_batches = 40 (the count, not scaled: one averaged step per worker step)
#   train.episodes_per_epoch 1900   the HER code's epoch: n_cycles = 50 cycles x 19 workers x 2 episodes
#                                   (95 k env steps, 2000 steps of the averaged gradient). An epoch of this preset
#                                   is 19 of every other preset's (100 episodes, 5 k env steps): compare curves
#                                   by env steps, not epochs
# Departures from the HER code besides ddpg_her's own (docs/presets.md#ddpg_her): one buffer sampled uniformly,
# where each worker samples its own (the same in expectation); the gradient is that of the mean loss over the
# 4864 transitions, where MpiAdam averages 19 gradients of 256 (equal in value for equal-size batches, the sampling
# aside); evaluation episodes are the profile's (HER code: 10 x 2 test episodes per worker, 380 an epoch).
defaults:
  - ddpg_her
  - _self_
algo: ddpg_her_workers19
agent:
  batch_size: 4864
replay:
  capacity: 19000000
train:
  n_envs: 38
  episodes_per_epoch: 1900
  updates_per_cycle: 40
