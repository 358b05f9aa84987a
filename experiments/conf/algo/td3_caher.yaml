# @package _global_
# The paper's method (Algorithm 1): TD3 from demonstrations with CAHER and the action loss.
# Each part switches off alone for ablations:
#   caher.curiosity=false   uniform trajectory replay instead of complementary-density rank
#   caher.lambda_h=1.0      plain HER rewards instead of the aggressive lambda_h * r
#   actor.action_l2=0       no action loss
#   demos.count=0           no demonstrations
algo: td3_caher
agent:
  learner: td3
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
