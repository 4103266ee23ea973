# Fig. 5 on TrustComm/Intersection-v1: the paper's adversarial re-training, from the shipped pretrained checkpoints
# (the 1.5e5-step cells of intersection_v1.yml, checkpoints/TrustComm-Intersection-v1/), for the paper's three methods.
#
#   trustcomm campaign run    --spec experiments/paper/fig5_intersection_v1.yml    # one worker per core; resumable
#   trustcomm campaign status --spec experiments/paper/fig5_intersection_v1.yml
#   trustcomm campaign report --spec experiments/paper/fig5_intersection_v1.yml    # -> report.md, fig5_*.png
#
# Re-training: 2e5 steps, the paper's PGD (eps 0.5, 10 steps, beta 0.3) on from step 4000, as in the paper. It runs on
# the batched backend with the large-batch learner (docs/notes/training-cost.md: 64 worlds x 64 steps, minibatch 2048, 4 epochs,
# the rollout's PGD messages replayed in train(): PPO-exact). The pretraining used highway-env with 4 x 256 steps,
# minibatch 256 and 10 epochs, so the learner settings change at the start of re-training (the weights do not); the
# batched backend plays highway-env's episodes of the v1 ids to ~1e-6 m (RESULTS.md section 8). Evaluation after re-training:
# on highway-env, the Table I episodes (3 blocks x 34), fewer attacks than Table I to keep a cell short.
name: fig5-intersection-v1
out: runs/campaign/fig5-intersection-v1
storage: null
learner: ppo
seeds: [0, 1, 2, 3, 4]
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
  TrustComm/Intersection-v1: {ceiling: 1.0, stages: [retrain, retrain_eval]}
pretrain:                  # not run here (the checkpoints were pretrained by intersection_v1.yml); kept for the record
  budget: 150000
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
