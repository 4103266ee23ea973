# Second pretraining stage of the cells that stopped at 96-98 % with the operating_point recipe (they swing by about
# +-2.5 points between evaluations at its fixed learning rate): each starts from its evaluated first-stage model
# (experiments/operating_point/eval/, chosen on the stopping episodes) and trains with operating_point_anneal (the
# learning rate decays 1e-4 -> 0 over the 8e5-step budget). Same stopping episodes (eval seeds 1000-1003), same rule
# (stop at 99 %, keep the best evaluated model), then bash experiments/operating_point/evaluate_cells.sh on the chosen
# models: the fresh test seeds 20-29 are disjoint from everything used to stop or choose, in both stages.
#   trustcomm campaign run --spec experiments/operating_point/op_anneal_seed0.yml     # one worker per core
name: op-anneal-seed0
out: runs/operating_point/op-anneal-seed0
storage: null
learner: ppo
seeds: [0]
methods:
  ic3net: {config: experiments/operating_point/anneal_ic3net.yml}
  trustcomm_complete: {config: experiments/operating_point/anneal_trustcomm.yml}
scenarios:
  TrustComm/Intersection-v1: {ceiling: 1.0, stages: [pretrain]}
pretrain:
  budget: 800000
  margin: 0.01
  eval_freq: 100000
  eval_episodes: 50
  eval_seeds: [1000, 1001, 1002, 1003]
  keep: best
  init_from: experiments/operating_point/eval/{scenario}.{method}.s{seed}.model.zip
evaluation:
  n_episodes: 50
  n_envs: 50
  seeds: [20, 21, 22, 23, 24, 25, 26, 27, 28, 29]
  attacks: ["pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.3"]
checkpoint_freq: 131072
max_retry: 3
claim_grace_s: 30
threads: 1
