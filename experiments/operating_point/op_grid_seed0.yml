# The operating-point recipe (sb3_trustcomm/config/recipes.py) on LaneMerge-v2, seed 0, IC3Net, MAGIC and TrustComm
# (complete graph). The campaign takes open cells in no fixed order, so the grid grows a scenario at a time (a grown
# grid keeps its done cells): Highway-v2 and Intersection8-v1 next, grid_nocomm.yml for NoComm; experiments/paper_op/
# holds the full paper grid with the recipe. Pretraining only: greedy clean success every 2e5 steps on 200 stopping
# episodes (eval seeds 1000-1003), stop at 99 %, keep the best evaluated model; then bash
# experiments/operating_point/evaluate_cells.sh on the chosen models (fresh seeds 20-29, disjoint).
#   trustcomm campaign run --spec experiments/operating_point/op_grid_seed0.yml     # one worker per core
name: op-grid-seed0
out: runs/operating_point/op-grid-seed0
storage: null
learner: ppo
seeds: [0]
methods:
  ic3net: {config: experiments/operating_point/grid_ic3net.yml}
  magic_complete: {config: experiments/operating_point/grid_magic.yml}
  trustcomm_complete: {config: experiments/operating_point/grid_trustcomm.yml}
scenarios:
  TrustComm/LaneMerge-v2: {ceiling: 1.0, stages: [pretrain]}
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
