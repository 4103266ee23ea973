# Table I on TrustComm/Intersection-v1 with the complete communication graph (the settings of the learning check,
# experiments/v1_learning_check): the part of the paper grid (campaign.yml) that fits 2 cores in a few hours.
#
#   trustcomm campaign run    --spec experiments/paper/intersection_v1.yml     # one worker per core; resumable
#   trustcomm campaign status --spec experiments/paper/intersection_v1.yml
#   trustcomm campaign report --spec experiments/paper/intersection_v1.yml     # -> runs/campaign/intersection-v1/report/
#
# Why complete graph and not the zoo configs' learned (Gumbel) scheduler: with the scheduler, both TrustComm and MAGIC
# learned to close the channel on the v0 intersection (adjacency density ~0, docs/notes/v0-first-results.md), so no message could
# reach a victim; with G = comm_mask every agent within 60 m is heard and a policy must use what it receives.
# Pretraining: until the deterministic test success reaches the full-information planner's ceiling (100 %, RESULTS.md
# section 1) minus 3 points, or 1.5e5 steps (the budget of the v1 learning check, docs/notes/v1-to-v2.md).
# Re-training (Fig. 5) runs from the shipped cells in the fig5_*.yml specs.
name: intersection-v1
out: runs/campaign/intersection-v1
storage: null
learner: ppo
seeds: [0, 1, 2, 3, 4]   # a grown grid keeps its done cells (see worker.study_name)
methods:
  trustcomm_complete: {config: experiments/intersection_zero_shot/trustcomm_complete_ppo.yml}
  magic_complete: {config: experiments/intersection_zero_shot/magic_complete_ppo.yml}
  ic3net: {config: experiments/intersection_zero_shot/ic3net_complete_ppo.yml}
  nocomm: {config: experiments/intersection_zero_shot/nocomm_complete_ppo.yml}   # reference row: what messages buy
  ame: {config: experiments/intersection_zero_shot/ame_complete_ppo.yml}         # certified baseline
scenarios:
  TrustComm/Intersection-v1: {ceiling: 1.0, stages: [pretrain, zero_shot]}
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
