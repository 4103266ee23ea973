# Second pretraining stage of the learned-scheduler cells that stopped short of 99 % (op_learned_seed0.yml: TrustComm
# on LaneMerge-v2 at 97.0 % and MAGIC on Intersection-v1 at 98 % on the stopping episodes; TrustComm on Highway-v2,
# op_highway_seed0.yml, which stopped at 99 % there but scores 96.6 % on fresh episodes): each starts from its
# evaluated first-stage model (experiments/operating_point/eval/<scenario>.<method>.s0.learned.model.zip, chosen on the
# stopping episodes) and trains with operating_point_anneal (learning rate 1e-4 -> 0 over the 8e5-step budget). Same
# stopping episodes (eval seeds 1000-1003), same rule (stop at 99 %, keep the best evaluated model), then
#   VARIANT=learned-anneal bash experiments/operating_point/evaluate_cells.sh runs/operating_point/op-learned-anneal-seed0/*/*/s0/pretrain
# on the chosen models: the fresh test seeds 20-29 are disjoint from everything used to stop or choose, in both stages.
#   trustcomm campaign run --spec experiments/operating_point/op_learned_anneal_seed0.yml
name: op-learned-anneal-seed0
out: runs/operating_point/op-learned-anneal-seed0
storage: null
learner: ppo
seeds: [0]
methods:
  magic: {config: experiments/operating_point/anneal_magic_learned.yml}
  trustcomm: {config: experiments/operating_point/anneal_trustcomm_learned.yml}
scenarios:
  TrustComm/LaneMerge-v2: {ceiling: 1.0, stages: [pretrain], methods: [trustcomm]}
  TrustComm/Intersection-v1: {ceiling: 1.0, stages: [pretrain], methods: [magic]}
  TrustComm/Highway-v2: {ceiling: 1.0, stages: [pretrain], methods: [trustcomm]}
pretrain:
  budget: 800000
  margin: 0.01
  eval_freq: 100000
  eval_episodes: 50
  eval_seeds: [1000, 1001, 1002, 1003]
  keep: best
  init_from: experiments/operating_point/eval/{scenario}.{method}.s{seed}.learned.model.zip
evaluation:
  n_episodes: 50
  n_envs: 50
  seeds: [20, 21, 22, 23, 24, 25, 26, 27, 28, 29]
  attacks: ["pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.3"]
checkpoint_freq: 131072
max_retry: 3
claim_grace_s: 30
threads: 1
