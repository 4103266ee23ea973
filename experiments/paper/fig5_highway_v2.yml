# Fig. 5 on TrustComm/Highway-v2: the paper's adversarial re-training, from the shipped pretrained checkpoints
# (the 5e5-step cells of highway_v2.yml, checkpoints/TrustComm-Highway-v2/), for the paper's three methods.
#
#   trustcomm campaign run    --spec experiments/paper/fig5_highway_v2.yml    # one worker per core; resumable
#   trustcomm campaign status --spec experiments/paper/fig5_highway_v2.yml
#   trustcomm campaign report --spec experiments/paper/fig5_highway_v2.yml    # -> report.md, fig5_*.png
#   python experiments/paper/fig5_table.py --spec experiments/paper/fig5_highway_v2.yml
#
# Re-training: 2e5 steps, the paper's PGD (eps 0.5, 10 steps, beta 0.3) on from step 4000, on the batched backend with
# the large-batch learner: the learner that pretrained these cells, so nothing but the attack changes at the start.
# Evaluation after re-training: on highway-env, the Table I episodes (3 blocks x 34). Seeds: those shipped (a seed
# whose pretrained cell is not in checkpoints/ is refused by name before anything trains).
name: fig5-highway-v2
out: runs/campaign/fig5-highway-v2
storage: null
learner: ppo
seeds: [0, 1, 2, 3, 4]   # every shipped Highway-v2 seed (highway_v2.yml, all 25 cells)
hyperparams:
  backend: batched
  n_envs: 64
  n_steps: 64
  batch_size: 2048
  n_epochs: 4
  reuse_attack_messages: true
methods:
  trustcomm_complete: {config: experiments/intersection_zero_shot/trustcomm_complete_ppo.yml}
  magic_complete: {config: experiments/intersection_zero_shot/magic_complete_ppo.yml}
  ic3net: {config: experiments/intersection_zero_shot/ic3net_complete_ppo.yml}
scenarios:
  TrustComm/Highway-v2: {ceiling: 1.0, stages: [retrain, retrain_eval]}
pretrain:                  # not run here (the checkpoints were pretrained by highway_v2.yml); kept for the record
  budget: 500000
evaluation:
  n_episodes: 34
  seeds: [0, 1, 2]
  n_envs: 34
  attacks:
    - pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.3          # the attack re-trained against
    - pgd:epsilon=1.0,alpha=0.2,steps=10,beta=0.0          # a stronger one it never saw
    - adaptive_pgd:epsilon=1.0                             # knows TrustNet; n/a for MAGIC and IC3Net
retrain:
  n_timesteps: 200000
  attack_start: 4000
  attack: "pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.3"
  init_from: checkpoints
checkpoint_freq: 20480
max_retry: 3
claim_grace_s: 30
threads: 1
