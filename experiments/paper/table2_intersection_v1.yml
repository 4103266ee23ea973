# Table II's question (success against the number of attackers) on TrustComm/Intersection-v1, zero-shot, from the
# shipped pretrained checkpoints (checkpoints/TrustComm-Intersection-v1/, the cells of intersection_v1.yml):
# 1, 2 and 3 attackers of the 4 agents, drawn per episode. The paper asks it with 1-5 of 8 agents on
# Intersection8-v1 (campaign.yml's row); its 8-agent row is table2_intersection8_v1.yml.
#
#   trustcomm campaign run    --spec experiments/paper/table2_intersection_v1.yml   # evaluation only; one worker per core
#   trustcomm campaign report --spec experiments/paper/table2_intersection_v1.yml   # -> report.md, Table II, figure
name: table2-intersection-v1
out: runs/campaign/table2-intersection-v1
storage: null
learner: ppo
seeds: [0, 1, 2, 3, 4]
methods:
  trustcomm_complete: {config: experiments/intersection_zero_shot/trustcomm_complete_ppo.yml}
  magic_complete: {config: experiments/intersection_zero_shot/magic_complete_ppo.yml}
  ic3net: {config: experiments/intersection_zero_shot/ic3net_complete_ppo.yml}
scenarios:
  TrustComm/Intersection-v1: {ceiling: 1.0, attackers: [1, 2, 3], stages: [zero_shot]}
pretrain:                # not run here (the checkpoints were pretrained by intersection_v1.yml)
  budget: 150000
evaluation:              # the Table I episodes: 3 blocks x 34, the same for every method and attacker count
  n_episodes: 34
  seeds: [0, 1, 2]
  n_envs: 34
  attacks:
    - pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.3          # the paper's attack
    - pgd:epsilon=1.0,alpha=0.2,steps=10,beta=0.0          # the whole (-1, 1) box, every step
    - adaptive_pgd:epsilon=1.0                             # knows TrustNet; n/a for MAGIC and IC3Net
retrain:
  init_from: checkpoints
max_retry: 3
claim_grace_s: 30
threads: 1
