# @package _global_
# GAIL without its three measured handicaps (docs/presets.md#gail), everything else the gail preset's:
#   extra.disc_steps 2             discriminator Adam steps a round, in place of 50 (accuracy 0.96 at 50 on Push).
#                                  Ho & Ermon's Algorithm 1 takes one discriminator step per policy step; 2 of 256
#                                  + 256 transitions see about half of the 1000-step rollout
#   extra.value_after_kl_stop true once the KL stop ends the policy's steps (6-10 % of the planned 150 ran), the
#                                  value goes on over the planned passes (openai/spinningup ppo.py: train_pi_iters
#                                  stop early at the KL limit, train_v_iters always run)
#   extra.bc_steps 10000           a behaviour-cloning start of the policy mean (OpenAI baselines' GAIL
#                                  --pretrained, BC_max_iter 1e4; the mean alone, so the std stays at 0.5)
#   extra.bc_coef 1.0              ... that the updates keep: each PPO policy step adds 1.0 x the mean's squared error
#                                  to the demo actions on 128 demo transitions (BC loss beside the policy-gradient
#                                  loss: Jena, Liu & Sycara, CoRL 2020; DAPG, Rajeswaran et al. 2018; both anneal the
#                                  weight, here constant). 1.0 is our choice: the BC term and the clipped surrogate
#                                  of normalised advantages are then of one order at the start
# Run on Push to 2 M env steps, 3 seeds: caher-sweep gail_fair defs_dir=experiments/presets_screen profile=gail_fair
defaults:
  - gail
  - _self_
algo: gail_fair
extra:
  disc_steps: 2
  value_after_kl_stop: true
  bc_steps: 10000
  bc_coef: 1.0
