# Table II as the paper asks it: success against the number of attackers (1-5 of 8) on TrustComm/Intersection8-v1,
# zero-shot, for TrustComm, MAGIC and IC3Net, each pretrained here on the batched backend with the large-batch learner
# of highway_v2.yml (64 worlds x 64 steps, minibatch 2048, 4 epochs); evaluation is on highway-env.
#
#   trustcomm campaign run    --spec experiments/paper/table2_intersection8_v1.yml   # one worker per core; resumable
#   trustcomm campaign status --spec experiments/paper/table2_intersection8_v1.yml
#   trustcomm campaign report --spec experiments/paper/table2_intersection8_v1.yml   # -> report.md, Table II, figure
#
# Why 1e6 steps: a cell costs IC3Net ~7 min, MAGIC ~8 min and TrustComm ~41 min of a core here (~410 steps/s, most of
# it in the ToM LSTM's update), so the grid stays within a few core-hours per seed. At
# 1e6 steps MAGIC's test success is 50-60 % and rising; the full-information planner reaches 100 %, the sensor-only
# planner 40.5 % (RESULTS.md section 1). The report's pretraining table says the budget stopped every cell.
name: table2-intersection8-v1
out: runs/campaign/table2-intersection8-v1
storage: null
learner: ppo
seeds: [0, 1, 2, 3, 4]   # a grown grid keeps its done cells
hyperparams:
  backend: batched
  n_envs: 64
  n_steps: 64
  batch_size: 2048
  n_epochs: 4
methods:
  trustcomm_complete: {config: experiments/intersection_zero_shot/trustcomm_complete_ppo.yml}
  magic_complete: {config: experiments/intersection_zero_shot/magic_complete_ppo.yml}
  ic3net: {config: experiments/intersection_zero_shot/ic3net_complete_ppo.yml}
  nocomm: {config: experiments/intersection_zero_shot/nocomm_complete_ppo.yml}   # reference row: what messages buy
scenarios:
  TrustComm/Intersection8-v1: {ceiling: 1.0, attackers: [1, 2, 3, 4, 5], stages: [pretrain, zero_shot]}
pretrain:
  budget: 1000000
  margin: 0.03
  eval_freq: 81920        # every 20 rollouts of 4096 steps
  eval_episodes: 50
  eval_seeds: [1000]      # never used by the final evaluation (seeds 0-2 below)
  keep: best              # the model of the best of these evaluations, not the last: at 1e6 steps the policies
                          # swing between updates (MAGIC seed 0: 50 % on seed 1000 at 9.8e5 steps, 18 % at 1e6)
evaluation:               # 3 blocks x 34 = 102 test episodes per condition, the same episodes for every method
  n_episodes: 34
  seeds: [0, 1, 2]
  n_envs: 34
  attacks:
    - pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.3          # the paper's attack (eq. 2 gate beta = 0.3)
    - pgd:epsilon=1.0,alpha=0.2,steps=10,beta=0.0          # the whole (-1, 1) box, every step
    - adaptive_pgd:epsilon=1.0                             # knows TrustNet; n/a for MAGIC and IC3Net
retrain: {n_timesteps: 200000, attack_start: 4000, attack: "pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.3"}
checkpoint_freq: 40960
max_retry: 3
claim_grace_s: 30
threads: 1
