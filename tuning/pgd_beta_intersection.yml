# Attack study: the attacker's thresholds. For a trained model, find the PGD when-to-attack threshold beta (eq. 2),
# step size alpha and step count that minimise the victims' success within the budget epsilon. No training: cheap.
#   trustcomm tune --study tuning/pgd_beta_intersection.yml --n-trials 30
study_name: pgd-beta-intersection
mode: attack
env_id: TrustComm/Intersection-v0
method: trustcomm
learner: ppo
model: runs/TrustComm-Intersection-v0_trustcomm_ppo_s0/model.zip
attack: {name: pgd, epsilon: 0.5}
n_eval_episodes: 20
eval_seeds: [10000, 10001, 10002]   # one pruning point per seed
sampler: {name: tpe, n_startup_trials: 8}
pruner: {name: median, n_startup_trials: 5, n_warmup_steps: 0}
search_space:
  attack.beta: {type: float, low: 0.0, high: 0.9}
  attack.alpha: {type: float, low: 0.01, high: 0.5, log: true}
  attack.steps: {type: int, low: 1, high: 20}
