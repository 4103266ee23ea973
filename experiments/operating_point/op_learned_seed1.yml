# Seed 1 of op_learned_seed0.yml: TrustComm with the learned scheduler (graph: learned) and the operating_point recipe on
# Intersection-v1, to see whether seed 0's 99.6 % (500 fresh episodes) repeats. (scenario-level `methods:` keeps it to TrustComm).
# Same stopping rule and episodes (eval seeds 1000-1003, stop at 99 %, keep the best evaluated model); then
# bash experiments/operating_point/evaluate_cells.sh on the chosen models (fresh seeds 20-29, disjoint), and
# python -m sb3_trustcomm.experiment.results_doc for the density and success tables.
#   trustcomm campaign run --spec experiments/operating_point/op_learned_seed1.yml     # one worker per core
name: op-learned-seed1
out: runs/operating_point/op-learned-seed1
storage: null
learner: ppo
seeds: [1]
methods:
  magic: {config: experiments/operating_point/grid_magic_learned.yml}
  trustcomm: {config: experiments/operating_point/grid_trustcomm_learned.yml}
scenarios:
  TrustComm/Intersection-v1: {ceiling: 1.0, stages: [pretrain], methods: [trustcomm]}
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
