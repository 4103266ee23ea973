# MAGIC with the learned scheduler on LaneMerge-v2, seed 0: the cell that pairs with TrustComm's learned-graph
# LaneMerge-v2 cell of op_learned_seed0.yml (a spec of its own, so that the cells of that spec stopped by hand are not
# resumed by this one). Same recipe, stopping rule and episodes (eval seeds 1000-1003, stop at 99 %, keep the best
# evaluated model); then
#   VARIANT=learned bash experiments/operating_point/evaluate_cells.sh runs/operating_point/op-learned-magic-lanemerge-seed0/TrustComm-LaneMerge-v2/magic/s0/pretrain
#   trustcomm campaign run --spec experiments/operating_point/op_learned_magic_lanemerge_seed0.yml
name: op-learned-magic-lanemerge-seed0
out: runs/operating_point/op-learned-magic-lanemerge-seed0
storage: null
learner: ppo
seeds: [0]
methods:
  magic: {config: experiments/operating_point/grid_magic_learned.yml}
scenarios:
  TrustComm/LaneMerge-v2: {ceiling: 1.0, stages: [pretrain], methods: [magic]}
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
