# Scaling study (paper Sec. V.C, Table II / Fig. 7): 8-agent Intersection, clean training, zero-shot evaluation with
# 1..4 PGD attackers. Same settings as experiments/intersection_zero_shot/trustcomm_complete_ppo.yml (G = comm_mask),
# 1e5 steps (this machine's budget).
TrustComm/Intersection8-v0:
  policy: TrustCommPolicy
  n_timesteps: !!float 1e5
  n_envs: 4
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.97
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
  tom_coef: 0.1
  trust_coef: 0.1
  recon_coef: 0.1
  policy_kwargs: {graph: complete, msg_dim: 16, eta_trust: 0.5}
  env_kwargs:
    config: {n_agents: 8, attackers: [0]}

# v1 scenarios (the default of run.sh): the same settings as the v0 entries above.
TrustComm/Intersection8-v1:
  policy: TrustCommPolicy
  n_timesteps: !!float 1e5
  n_envs: 4
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  learning_rate: !!float 3e-4
  gamma: 0.97
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
  tom_coef: 0.1
  trust_coef: 0.1
  recon_coef: 0.1
  policy_kwargs: {graph: complete, msg_dim: 16, eta_trust: 0.5}
  env_kwargs:
    config: {n_agents: 8, attackers: [0]}
