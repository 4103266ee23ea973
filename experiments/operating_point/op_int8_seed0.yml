# Intersection8-v1 (8 agents, occluders, 1 attacker of 8) at the operating point, seed 0: TrustComm with the paper's
# learned scheduler and NoComm, both with the operating_point recipe (one cell per core). The scenario where the
# budget-stopped teams were furthest apart (TrustComm 56.7 %, NoComm 38.8 %) and furthest from the paper (> 99 %):
# does a converged NoComm team stay below a communicating one here? Issue 24's target for this scenario is 97 %
# (stop at 98 % on the stopping episodes, eval seeds 1000-1003, keep the best evaluated model); then
#   VARIANT=learned bash experiments/operating_point/evaluate_cells.sh runs/operating_point/op-int8-seed0/TrustComm-*/trustcomm/s0/pretrain
#   bash experiments/operating_point/evaluate_cells.sh runs/operating_point/op-int8-seed0/TrustComm-*/nocomm/s0/pretrain
# (fresh eval seeds 20-29 x 50, disjoint) and python -m sb3_trustcomm.experiment.results_doc.
#   trustcomm campaign run --spec experiments/operating_point/op_int8_seed0.yml     # one worker per core
name: op-int8-seed0
out: runs/operating_point/op-int8-seed0
storage: null
learner: ppo
seeds: [0]
methods:
  nocomm: {config: experiments/operating_point/grid_nocomm.yml}
  trustcomm: {config: experiments/operating_point/grid_trustcomm_learned.yml}
scenarios:
  TrustComm/Intersection8-v1: {ceiling: 0.99, stages: [pretrain]}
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
