# Table I on TrustComm/LaneMerge-v2 (LaneMerge-v1 with a 40 s limit, README) with the complete communication graph:
# the protocol of intersection_v1.yml (same configs, budget, evaluation) on the second scenario.
#
#   trustcomm campaign run    --spec experiments/paper/lanemerge_v2.yml     # one worker per core; resumable
#   trustcomm campaign status --spec experiments/paper/lanemerge_v2.yml
#   trustcomm campaign report --spec experiments/paper/lanemerge_v2.yml     # -> runs/campaign/lanemerge-v2/report/
#
# Why v2: trained for 1.5e5 steps on LaneMerge-v1, every method merged safely but too late for its 20 s (0-12 %
# success); the same models reach 82.5-87.5 % at 40 s, and a MAGIC trained 1e6 steps on v1 (batched backend) still
# scores 0 % at 20 s and 86 % at 40 s (docs/notes/v1-to-v2.md). The full-information planner's ceiling is 100 % on both.
name: lanemerge-v2
out: runs/campaign/lanemerge-v2
storage: null
learner: ppo
seeds: [0, 1, 2, 3, 4]   # a grown grid keeps its done cells
methods:
  trustcomm_complete: {config: experiments/intersection_zero_shot/trustcomm_complete_ppo.yml}
  magic_complete: {config: experiments/intersection_zero_shot/magic_complete_ppo.yml}
  ic3net: {config: experiments/intersection_zero_shot/ic3net_complete_ppo.yml}
  nocomm: {config: experiments/intersection_zero_shot/nocomm_complete_ppo.yml}   # reference row: what messages buy
  ame: {config: experiments/intersection_zero_shot/ame_complete_ppo.yml}         # certified baseline
scenarios:
  TrustComm/LaneMerge-v2: {ceiling: 1.0, stages: [pretrain, zero_shot]}
pretrain:
  budget: 150000
  margin: 0.03
  eval_freq: 20480
  eval_episodes: 50
  eval_seeds: [1000]      # never used by the final evaluation (seeds 0-2 below)
evaluation:               # 3 blocks x 34 = 102 test episodes per condition, the same episodes for every method
  n_episodes: 34
  seeds: [0, 1, 2]
  attacks:
    - pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.3          # the paper's attack (eq. 2 gate beta = 0.3)
    - pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.0          # every step attacked
    - pgd:epsilon=1.0,alpha=0.2,steps=10,beta=0.0          # epsilon sweep: the whole (-1, 1) box
    - adaptive_pgd:epsilon=0.5                             # knows TrustNet; n/a for methods without it
    - adaptive_pgd:epsilon=1.0
    - gaussian
    - nan
    - replay
retrain: {n_timesteps: 200000, attack_start: 4000, attack: "pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.3"}
checkpoint_freq: 20480
max_retry: 3
claim_grace_s: 30
threads: 1
