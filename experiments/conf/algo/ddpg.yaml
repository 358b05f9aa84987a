# @package _global_
# DDPG with uniform random replay and no relabelling (Lillicrap et al. 2016): the paper's
# "DDPG with random sampling".
algo: ddpg
agent:
  learner: ddpg
replay:
  her: false
