# @package _global_
# DDPGfD with slow targets: TD3's tau 0.005 at each update (Fujimoto et al. 2018; DDPG's one soft step per update,
# Lillicrap et al. 2016, at TD3's rate) in place of the preset's tau 0.05, whose targets trail by about 20 updates:
# the fast-target regime that stalled td3_caher on PickAndPlace (docs/presets.md, "the stall"). One cell of the
# DDPGfD screen (ddpgfd_screen.yaml); everything else is ddpgfd's as screened, with the
# HER code's random_eps 0.3 (the screen moved ddpgfd itself to random_eps 0 afterwards).
defaults:
  - ddpgfd
  - _self_
algo: ddpgfd_tau005
agent:
  tau: 0.005
  random_eps: 0.3
