# Table I on TrustComm/Highway-v2 (Highway-v1 with a 34 s limit, README) with the complete communication graph: the
# protocol of lanemerge_v2.yml (same methods, networks, PPO constants, evaluation), pretrained on the batched backend.
#
#   trustcomm campaign run    --spec experiments/paper/highway_v2.yml     # one worker per core; resumable
#   trustcomm campaign status --spec experiments/paper/highway_v2.yml
#   trustcomm campaign report --spec experiments/paper/highway_v2.yml     # -> runs/campaign/highway-v2/report/
#
# Why batched and 5e5 steps: on highway-env a 1.5e5-step cell costs 10-25 min of a core; on the batched backend with the
# large-batch learner (docs/notes/training-cost.md: 64 worlds x 64 steps, minibatch 2048, 4 epochs) 5e5 steps cost 4-12 min, and
# the batched backend plays highway-env's episodes of the road ids to ~1e-6 m (RESULTS.md section 8). Evaluation is on highway-env.
# Why v2: a MAGIC trained 3e5 steps on Highway-v1 scores 0 % at 17 s and 57.5 % at 34 s (docs/notes/v1-to-v2.md).
name: highway-v2
out: runs/campaign/highway-v2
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
  ame: {config: experiments/intersection_zero_shot/ame_complete_ppo.yml}         # certified baseline
scenarios:
  TrustComm/Highway-v2: {ceiling: 1.0, stages: [pretrain, zero_shot]}   # planners: RESULTS.md section 1
pretrain:
  budget: 500000
  margin: 0.03
  eval_freq: 40960        # every 10 rollouts of 4096 steps
  eval_episodes: 50
  eval_seeds: [1000]      # never used by the final evaluation (seeds 0-2 below)
evaluation:               # 3 blocks x 34 = 102 test episodes per condition, the same episodes for every method
  n_episodes: 34
  seeds: [0, 1, 2]
  n_envs: 34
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
checkpoint_freq: 40960
max_retry: 3
claim_grace_s: 30
threads: 1
