# Defence study: tune TrustComm's trust threshold and learning hyper-parameters on 4-agent Intersection.
#   trustcomm tune --study tuning/trustcomm_intersection.yml --n-trials 20 --worker-id 0 &
#   trustcomm tune --study tuning/trustcomm_intersection.yml --n-trials 20 --worker-id 1 &
#   optuna-dashboard sqlite:///tuning_runs/study.db
# Each trial trains zoo_configs/trustcomm_ppo.yml's entry with the sampled values (attack from step 4000) and is
# scored by its success rate under PGD, guarded by clean success.
study_name: trustcomm-intersection
mode: defence
env_id: TrustComm/Intersection-v0
method: trustcomm
learner: ppo
n_timesteps: 24576          # per trial; 4 envs x 256 steps per rollout
seed: 0                     # sampler seed = seed + worker id; trial seed = seed + trial number
attack: {name: pgd, epsilon: 0.5, alpha: 0.1, steps: 10, beta: 0.3}
n_eval_episodes: 20
n_evaluations: 4            # intermediate evaluations = pruning points (step = num_timesteps)
eval_seeds: [10000]
min_clean_success: 0.5      # below: score = attacked success - 1
sampler: {name: tpe, n_startup_trials: 8}
pruner: {name: median, n_startup_trials: 4, n_warmup_steps: 8192}
search_space:
  policy_kwargs.eta_trust: {type: float, low: 0.05, high: 0.95}
  policy_kwargs.p_corrupt: {type: float, low: 0.1, high: 0.6}
  tom_coef: {type: float, low: 0.01, high: 1.0, log: true}
  trust_coef: {type: float, low: 0.01, high: 1.0, log: true}
  learning_rate: {type: float, low: 1.0e-4, high: 3.0e-3, log: true}
  ent_coef: {type: float, low: 1.0e-4, high: 0.05, log: true}
