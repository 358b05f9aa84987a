# @package _global_
# The paper's method (Algorithm 1): TD3 from demonstrations with CAHER and the action loss. Where the
# paper is silent, the original HER code's defaults (openai/baselines her, experiment/config.py).
# Each part switches off alone for ablations:
#   caher.curiosity=false   uniform trajectory replay instead of complementary-density rank
#   caher.lambda_h=1.0      plain HER rewards instead of the aggressive lambda_h * r
#   actor.action_l2=0       no action loss
#   demos.count=0           no demonstrations
# Deliberate departures from Algorithm 1 / the paper (docs/presets.md#td3_caher has the full list):
#   actor.action_l2 1.0     eq. 17's lambda * pi^2 is computed as lambda * mean(pi^2) over the batch AND the 4
#                           action dims, i.e. lambda/4 * ||pi||^2 per sample: the HER code's action_l2 form
#   future goals            relabel from achieved goals t+1..T (HER code, SB3); line 18 writes s_{t+1}..s_{T-1},
#                           empty for t = T-1 (caher/her.py)
#   density                 of the achieved-goal sequence (Zhao & Tresp's code; the paper: states s_0..s_T),
#                           BayesianGaussianMixture(3) as their code but diagonal covariances, fitted once per
#                           epoch on the agent buffer R (line 27), at most 2000 trajectories per refit; ONE
#                           dense ranking over R u D from 1 (their code ranks from 0), each part renormalised,
#                           the parts' shares fixed by demos.ratio (caher/density.py)
#   TD targets              clipped to [-1/(1-gamma), 0]; obs/goals normalised (eps 0.01, clip 5), obs clip 200:
#                           HER code, not in the paper
#   train.updates_per_cycle 100 (L of line 15, paper silent; HER code 40); 2 episodes per cycle (HER code)
#   sigma = 0.2             HER noise_eps (TD3 paper: 0.1); target noise 0.2 clipped at 0.5 (TD3 paper)
# agent.tau: 0.005 after every policy_delay = 2nd critic update is Algorithm 1, line 26 with TD3's tau (the paper
# gives no value). The HER code's tau 0.05 at that rate made the targets trail by ~40 updates and stalled
# PickAndPlace (docs/presets.md, "the stall, each suspect measured alone").
# agent.random_eps: 0.3, the HER code's uniformly random actions beside Gaussian noise (Algorithm 1, line 12 writes
# Gaussian noise only): the 5-seed PickAndPlace screen found it higher in final success over epochs 28-30,
# +0.089 [+0.021, +0.157] against random_eps 0 (docs/presets.md, "The 5-seed screen").
algo: td3_caher
agent:
  learner: td3
  random_eps: 0.3
  tau: 0.005
replay:
  her: true
  relabel_prob: 0.8
caher:
  curiosity: true
  lambda_h: 0.5
actor:
  action_l2: 1.0
demos:
  count: 2000
  quality: high
  ratio: "1:1"
