# Seed 1 of op_nocomm_seed0.yml, Intersection-v1 only: NoComm with the operating_point recipe (grid_nocomm.yml). Seed 0
# reached 99.0 % on 500 fresh episodes, level with the communicating teams (RESULTS 1.1); this checks it on a second
# seed. The team that does not communicate, trained like the others, is the floor of issue 25's
# targets and the "reported at whatever they reach" row of the operating-point table. Same stopping rule and episodes as
# every operating-point cell (eval seeds 1000-1003, stop at 99 %, keep the best evaluated model); budget 2e6 steps, twice
# what TrustComm with the learned graph needed on Intersection-v1. Then
#   bash experiments/operating_point/evaluate_cells.sh runs/operating_point/op-nocomm-seed1/*/nocomm/s1/pretrain
#   trustcomm campaign run --spec experiments/operating_point/op_nocomm_seed1.yml
name: op-nocomm-seed1
out: runs/operating_point/op-nocomm-seed1
storage: null
learner: ppo
seeds: [1]
methods:
  nocomm: {config: experiments/operating_point/grid_nocomm.yml}
scenarios:
  TrustComm/Intersection-v1: {ceiling: 1.0, stages: [pretrain]}
pretrain:
  budget: 2000000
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
