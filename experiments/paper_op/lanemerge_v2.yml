# The paper's protocol at its operating point, LaneMerge-v2: every method pretrained with the operating-point recipe
# (experiments/operating_point/grid_<method>.yml; sb3_trustcomm/config/recipes.py) until greedy clean success on 200
# stopping episodes (eval seeds 1000-1003) reaches 99 % or the 4e6-step budget, the best evaluated model kept; then
# zero-shot on 500 fresh episodes per condition (eval seeds 20-29 x 50, disjoint from stopping and choice, checked by
# the spec loader), re-training under the paper's PGD (2e5 steps, attack on at step 4000, Fig. 5) and the same
# evaluation after it. Not yet run to completion: RESULTS 1.1 has the cells that exist.
#   trustcomm campaign run --spec experiments/paper_op/lanemerge_v2.yml      # one worker per core
#   trustcomm campaign report --spec experiments/paper_op/lanemerge_v2.yml --out <out>
name: op-lanemerge_v2
out: runs/paper_op/lanemerge_v2
storage: null
learner: ppo
hyperparams: {reuse_attack_messages: true}   # re-training: the rollout's PGD messages replayed in train(), as the shipped Fig. 5
seeds: [0, 1, 2, 3, 4]
methods:
  trustcomm: {config: experiments/operating_point/grid_trustcomm_learned.yml}   # the paper's learned scheduler: 99.6 % against 96.4 % complete (RESULTS 1.1)
  magic: {config: experiments/operating_point/grid_magic_learned.yml}   # the paper's learned scheduler; magic_complete: grid_magic.yml
  ic3net: {config: experiments/operating_point/grid_ic3net.yml}
  nocomm: {config: experiments/operating_point/grid_nocomm.yml}
  ame: {config: experiments/operating_point/grid_ame.yml}
scenarios:
  TrustComm/LaneMerge-v2: {ceiling: 1.0, stages: [pretrain, zero_shot, retrain, retrain_eval]}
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
  attacks:
    - pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.3          # the paper's attack (eq. 2 gate beta = 0.3)
    - pgd:epsilon=1.0,alpha=0.2,steps=10,beta=0.0          # epsilon sweep: the whole (-1, 1) box
    - adaptive_pgd:epsilon=1.0                             # knows TrustNet; n/a for methods without it
retrain: {n_timesteps: 200000, attack_start: 4000, attack: "pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.3"}
checkpoint_freq: 262144
max_retry: 3
claim_grace_s: 30
threads: 1
