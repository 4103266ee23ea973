# Highway-v2 at the operating point, seed 0: TrustComm with the paper's learned scheduler (graph: learned) and the
# operating_point recipe, the first Highway-v2 cell of issue 24 (target 99 % on 500 fresh episodes; the budget-stopped
# complete-graph cells of Table I: 79.8 %). Stop at 99 % on the stopping episodes (eval seeds 1000-1003), keep the
# best evaluated model; then
#   VARIANT=learned bash experiments/operating_point/evaluate_cells.sh runs/operating_point/op-highway-seed0/TrustComm-*/trustcomm/s0/pretrain
# (fresh eval seeds 20-29 x 50, disjoint) and python -m sb3_trustcomm.experiment.results_doc.
#   trustcomm campaign run --spec experiments/operating_point/op_highway_seed0.yml
name: op-highway-seed0
out: runs/operating_point/op-highway-seed0
storage: null
learner: ppo
seeds: [0]
methods:
  trustcomm: {config: experiments/operating_point/grid_trustcomm_learned.yml}
scenarios:
  TrustComm/Highway-v2: {ceiling: 1.0, stages: [pretrain]}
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
