# @package _global_
# DDPGfD exploring with Gaussian noise only (agent.random_eps 0, as td3_caher: Algorithm 1, line 12) in place of the
# HER code's 30 % uniformly random actions (random_eps 0.3), which DDPGfD's text does not ask for. One cell of the
# DDPGfD screen (ddpgfd_screen.yaml); everything else is ddpgfd's.
defaults:
  - ddpgfd
  - _self_
algo: ddpgfd_eps0
agent:
  random_eps: 0.0
