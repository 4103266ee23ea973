# Seconds-per-trial defence study on the toy relay env (smoke test of the whole tuning pipeline).
#   trustcomm tune --study tuning/trustcomm_commrelay.yml --n-trials 4 --storage tuning_runs/relay.log
study_name: trustcomm-commrelay
mode: defence
env_id: TrustComm/CommRelay-v0
method: trustcomm
learner: ppo
n_timesteps: 2048
attack: {name: pgd, epsilon: 0.5, alpha: 0.1, steps: 3, beta: 0.3}
n_eval_episodes: 5
n_evaluations: 2
min_clean_success: 0.0
sampler: {name: tpe, n_startup_trials: 4}
pruner: {name: median, n_startup_trials: 2, n_warmup_steps: 512}
search_space:
  policy_kwargs.eta_trust: {type: float, low: 0.05, high: 0.95}
  learning_rate: {type: float, low: 1.0e-4, high: 3.0e-3, log: true}
