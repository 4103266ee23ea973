# First measured results (docs/notes/v0-first-results.md): clean pretraining on 4-agent Intersection, then zero-shot evaluation under PGD.
# No AttackCallback here: the policy never sees an attacker during training (the paper's zero-shot protocol).
# Agent 0 is marked as the attacker in the env config; that only matters once an attack is attached at evaluation.
TrustComm/Intersection-v0:
  policy: TrustCommPolicy
  n_timesteps: !!float 2e5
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
  policy_kwargs: {msg_dim: 16, eta_trust: 0.5}
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}

# v1 scenarios (the default of run.sh): the same settings as the v0 entries above.
TrustComm/Intersection-v1:
  policy: TrustCommPolicy
  n_timesteps: !!float 2e5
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
  policy_kwargs: {msg_dim: 16, eta_trust: 0.5}
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}
