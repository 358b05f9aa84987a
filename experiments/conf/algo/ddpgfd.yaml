# @package _global_
# DDPGfD: DDPG from demonstrations (Vecerik et al. 2017, arXiv:1707.08817), see baselines/ddpgfd.py and
# docs/presets.md#ddpgfd. Switches relative to `ddpg`:
#   impl: ddpgfd          one proportional prioritised replay over agent + (permanent) demo transitions with
#                         Vecerik's priority p = delta^2 + lambda_3 |grad_a Q(s, a)|^2 + eps + eps_D,
#                         1-step + n-step critic loss, actor/critic L2
#   agent.weight_decay    critic L2 regularisation (DDPGfD lambda_2; value of DQfD's L2 weight 1e-5)
#   replay.her: false     as in DDPGfD; replay.her=true gives DDPGfD + HER ('future', k=4)
#   demos                 2000 high-quality demos (the paper's Tables 1-2). demos.ratio is NOT used: demo and
#                         agent transitions come from one prioritised buffer, so the demo share of a batch
#                         follows the priorities (train/demo_share).
#   actor.action_l2 0     DDPGfD's actor loss has no action penalty (the ddpg presets' HER-code action_l2 is off)
#   agent.random_eps 0    Gaussian exploration noise only (as td3_caher, Algorithm 1 line 12), not the HER code's
#                         30 % uniformly random actions: DDPGfD's text asks for neither, and on 5 seeds it ends
#                         higher by a decided difference (docs/presets.md, "The DDPGfD screen")
# extra.* (DDPGfD gives the form of loss and priority but no numbers; the numbers are those of DQfD - Hester
# et al. 2018 - which DDPGfD builds on):
#   n_step 10             n of the n-step return (DQfD n = 10)                         [not checked, see below]
#   lambda_n 1.0          weight of the n-step loss (DQfD lambda_1 = 1); 0 = 1-step only           [checked*]
#   per_alpha 0.4         priority exponent (DQfD alpha = 0.4)                          [not checked, see below]
#   per_beta0 0.6         importance-weight exponent at the start (DQfD beta_0 = 0.6) ... [not checked, see below]
#   per_beta_steps 0      ... annealed linearly to 1 over this many updates; 0 = the whole run (Schaul et al. 2016)
#   per_eps 0.001         priority constant of every transition (DQfD eps_a = 0.001)               [checked*]
#   per_eps_demo 1.0      extra priority of demo transitions, DDPGfD's eps_D (DQfD eps_d = 1.0)     [checked*]
#   actor_l2 1.0e-5       actor L2 regularisation (Adam weight decay; DQfD's L2 weight 1e-5)       [checked*]
#   lambda_3 1.0          DDPGfD's weight of |grad_a Q|^2 in the priority: no value of Vecerik et al.'s could be
#                         found here, 1.0 is our choice (also medipixel/rl_algorithms' DDPGfD configs)
# * checked only against public DQfD re-implementations whose defaults follow the paper (chainerrl-based DQfD
#   train scripts, cf. github.com/chainer/chainerrl/pull/480: loss_coeff_nstep 1.0, loss_coeff_l2 1e-5, bonus_priority_agent
#   0.001, bonus_priority_demo 1.0, margin 0.8). The papers' own texts could not be read past their openings
#   here, so n = 10, alpha = 0.4 and beta_0 = 0.6 remain unchecked values recalled from DQfD.
algo: ddpgfd
impl: ddpgfd
agent:
  learner: ddpg
  weight_decay: 1.0e-5
  random_eps: 0.0
replay:
  her: false
demos:
  count: 2000
  quality: high
  ratio: "1:1"
extra:
  n_step: 10
  lambda_n: 1.0
  per_alpha: 0.4
  per_beta0: 0.6
  per_beta_steps: 0
  per_eps: 0.001
  per_eps_demo: 1.0
  actor_l2: 1.0e-5
  lambda_3: 1.0
