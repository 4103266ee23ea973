# Recipe comparison on Intersection-v1, MAGIC with the complete graph, recipe "op" (see magic_op_complete.yml).
# Pretraining only: greedy clean success every 2e5 steps on 200 stopping episodes (eval seeds 1000-1003), stop at
# 99 %; the final models are then evaluated on fresh episodes (seeds 20-29) that no stop or choice used.
#   trustcomm campaign run --spec experiments/operating_point/recipe_intersection_v1_op_complete.yml
name: recipe-intersection-v1-op-complete
out: runs/operating_point/recipe-op-complete
storage: null
learner: ppo
seeds: [0]
methods:
  magic_complete: {config: experiments/operating_point/magic_op_complete.yml}
scenarios:
  TrustComm/Intersection-v1: {ceiling: 1.0, stages: [pretrain]}
pretrain:
  budget: 4000000
  margin: 0.01
  eval_freq: 200000
  eval_episodes: 50
  eval_seeds: [1000, 1001, 1002, 1003]
  keep: best
evaluation:
  n_episodes: 50
  n_envs: 50
  seeds: [20, 21, 22, 23, 24, 25, 26, 27, 28, 29]
  attacks: ["pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.3"]
checkpoint_freq: 262144
max_retry: 3
claim_grace_s: 30
threads: 1
