# The paper's grid: Table I, Table II and Fig. 5 on the v1 scenarios, 5 training seeds.
#
#   trustcomm campaign run    --spec experiments/paper/campaign.yml     # one per core, any number of machines
#   trustcomm campaign status --spec experiments/paper/campaign.yml
#   trustcomm campaign report --spec experiments/paper/campaign.yml     # -> runs/campaign/paper-v1/report/
#
# Every name here is checked before the first cell trains (unknown method / scenario / attack / zoo entry:
# ConfigError naming it). The v1 env ids are checked against the gymnasium registry at run time, so this file is
# only runnable once the scenarios v1 have landed (and the zoo configs have entries for them).
#
# Ceilings: success of the scenario's full-information reference planner (what perfect communication gives), as
# the protocol asks, measured over 200 fixed seeds in RESULTS.md section 1 (`benchmarks/scenario_ceiling.py`): 100 % on
# all four v1 ids, hence 1.0 (LaneMerge-v2 plays v1's episodes with a longer limit: the same 100 %). Pretraining stops at ceiling - margin or at the
# budget, whichever first; the report's pretraining table says which.
name: paper-v1
out: runs/campaign/paper-v1
storage: null            # default <out>/campaign.db (SQLite); a .log path = journal file; postgresql://... for machines
learner: ppo
seeds: [0, 1, 2, 3, 4]
hyperparams:             # merged into every method's zoo entry
  reuse_attack_messages: true   # re-training: train() replays the rollout's PGD messages (PPO-exact, ~2x cheaper)
methods:
  trustcomm: {config: zoo_configs/trustcomm_ppo.yml}
  magic: {config: zoo_configs/magic_ppo.yml}
  ic3net: {config: zoo_configs/ic3net_ppo.yml}
  nocomm: {config: zoo_configs/nocomm_ppo.yml}     # reference row: what communication buys
scenarios:
  TrustComm/Highway-v1: {ceiling: 1.0}
  TrustComm/Intersection-v1: {ceiling: 1.0}
  TrustComm/LaneMerge-v2: {ceiling: 1.0}          # v1 + 40 s: at 20 s the learners time out (docs/notes/v1-to-v2.md)
  TrustComm/Intersection8-v1:                      # Table II: 1-5 attackers of 8, zero-shot
    ceiling: 1.0
    methods: [trustcomm, magic, ic3net]
    attackers: [1, 2, 3, 4, 5]
    stages: [pretrain, zero_shot]
pretrain:
  budget: 1000000        # step budget per cell (upper bound on the grid's cost; most cells should stop earlier)
  margin: 0.03           # stop at ceiling - 3 points
  eval_freq: 20480       # deterministic test evaluation every 20 rollouts of 1024 steps
  eval_episodes: 50
  eval_seeds: [1000]     # never used by the final evaluation (seeds 0-2 below)
evaluation:              # Table I: 100 test episodes per condition over fixed seeds
  n_episodes: 34
  seeds: [0, 1, 2]       # 3 blocks x 34 = 102 episodes; std over blocks inside each eval JSON
  attacks:
    - pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.3          # the paper's attack (eq. 2 gate beta = 0.3)
    - pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.0          # every step attacked
    - pgd:epsilon=0.25,alpha=0.05,steps=10,beta=0.3        # epsilon sweep
    - pgd:epsilon=1.0,alpha=0.2,steps=10,beta=0.3
    - gaussian
    - nan
    - replay
retrain:                 # Fig. 5: 2e5 steps from the pretrained weights, PGD on at step 4000
  n_timesteps: 200000
  attack_start: 4000
  attack: pgd:epsilon=0.5,alpha=0.1,steps=10,beta=0.3
checkpoint_freq: 20480
max_retry: 3             # a cell whose worker died more often than this is reported failed
claim_grace_s: 30
threads: 1
