# @package _global_
# DDPGfD with the HER code's target schedule: polyak 0.95 (tau 0.05) once per cycle of updates (openai/baselines
# her/her.py calls policy.update_target_net() after each cycle's n_batches; agent.target_update cycle, as ddpg and
# ddpg_her) in place of the preset's tau 0.05 after every update. One cell of the DDPGfD screen
# (ddpgfd_screen.yaml); everything else is ddpgfd's as screened, with the
# HER code's random_eps 0.3 (the screen moved ddpgfd itself to random_eps 0 afterwards).
defaults:
  - ddpgfd
  - _self_
algo: ddpgfd_cycle
agent:
  target_update: cycle
  tau: 0.05
  random_eps: 0.3
