# The operating-point recipe for TrustComm (complete graph) and IC3Net on Intersection-v1 (trustcomm_op_complete.yml, ic3net_op.yml).
# Pretraining only: greedy clean success every 2e5 steps on 200 stopping episodes (eval seeds 1000-1003), stop at
# 99 %; the final models are then evaluated on fresh episodes (seeds 20-29) that no stop or choice used.
#   trustcomm campaign run --spec experiments/operating_point/op_intersection_v1_trustcomm_ic3net.yml
name: op-intersection-v1-trustcomm-ic3net
out: runs/operating_point/op-trustcomm-ic3net
storage: null
learner: ppo
seeds: [0]
methods:
  trustcomm_complete: {config: experiments/operating_point/trustcomm_op_complete.yml}
  ic3net: {config: experiments/operating_point/ic3net_op.yml}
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
