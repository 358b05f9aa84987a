# @package _global_
# DDPG + HER (future, k=4): one critic, no target smoothing, actor every step (Andrychowicz et al. 2017).
algo: ddpg_her
agent:
  learner: ddpg
replay:
  her: true
