# @package _global_
# DDPGfD: DDPG from demonstrations (Vecerik et al. 2017), see baselines/ddpgfd.py.
# Switches relative to `ddpg`:
#   impl: ddpgfd          one proportional prioritised replay over agent + (permanent) demo
#                         transitions, 1-step + n-step critic loss, actor/critic L2
#   agent.weight_decay    critic L2 regularisation (DDPGfD lambda_2; value of DQfD's 1e-5)
#   replay.her: false     as in DDPGfD; replay.her=true gives DDPGfD + HER ('future', k=4)
#   demos                 2000 high-quality demos (the paper's Tables 1-2). demos.ratio is NOT
#                         used: demo and agent transitions come from one prioritised buffer, so
#                         the demo share of a batch follows the priorities (train/demo_share).
# extra.* (DDPGfD gives the form, DQfD - Hester et al. 2018, sec. 4 - the numbers):
#   n_step 10             n of the n-step return (DQfD n = 10)
#   lambda_n 1.0          weight of the n-step loss (DQfD lambda_1 = 1); 0 = 1-step only
#   per_alpha 0.4         priority exponent (DQfD alpha = 0.4)
#   per_beta0 0.6         importance-weight exponent at the start (DQfD beta_0 = 0.6) ...
#   per_beta_steps 0      ... annealed linearly to 1 over this many updates; 0 = the whole run
#   per_eps 0.001         priority constant of every transition (DQfD eps_a = 0.001)
#   per_eps_demo 1.0      extra priority of demo transitions, DDPGfD's eps_D (DQfD eps_d = 1.0)
#   actor_l2 1.0e-5       actor L2 regularisation (Adam weight decay; DQfD lambda_3 = 1e-5)
algo: ddpgfd
impl: ddpgfd
agent:
  learner: ddpg
  weight_decay: 1.0e-5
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
