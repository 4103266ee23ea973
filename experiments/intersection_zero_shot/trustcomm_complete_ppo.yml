# Variant of trustcomm_ppo.yml with graph: complete (G = comm_mask: every agent within 60 m is heard, no learned
# scheduler; MAGIC's own Traffic-Junction setting). With the learned scheduler both methods learned to close the
# channel (adjacency density ~0), so no message could hurt them; here the policy must use what it receives.
TrustComm/Intersection-v0:
  policy: TrustCommPolicy
  n_timesteps: !!float 1.5e5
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
    config: {n_agents: 4, attackers: [0]}

# Same settings on Highway-v0, same 1.5e5 steps: ENV=TrustComm/Highway-v0 in run.sh.
TrustComm/Highway-v0:
  policy: TrustCommPolicy
  n_timesteps: !!float 1.5e5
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
    config: {n_agents: 4, attackers: [0]}

# Same settings on LaneMerge-v0, same 1.5e5 steps: ENV=TrustComm/LaneMerge-v0 in run.sh.
TrustComm/LaneMerge-v0:
  policy: TrustCommPolicy
  n_timesteps: !!float 1.5e5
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
    config: {n_agents: 4, attackers: [0]}

# v1 scenarios (the default of run.sh): the same settings as the v0 entries above.
TrustComm/Intersection-v1:
  policy: TrustCommPolicy
  n_timesteps: !!float 1.5e5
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
    config: {n_agents: 4, attackers: [0]}

TrustComm/Highway-v1:
  policy: TrustCommPolicy
  n_timesteps: !!float 1.5e5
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
    config: {n_agents: 4, attackers: [0]}

TrustComm/LaneMerge-v1:
  policy: TrustCommPolicy
  n_timesteps: !!float 1.5e5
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
    config: {n_agents: 4, attackers: [0]}

# LaneMerge-v2 (v1 with a 40 s limit): the LaneMerge-v1 settings.
TrustComm/LaneMerge-v2:
  policy: TrustCommPolicy
  n_timesteps: !!float 1.5e5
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
    config: {n_agents: 4, attackers: [0]}

# Highway-v2 (Highway-v1 with a 34 s limit): the same settings.
TrustComm/Highway-v2:
  policy: TrustCommPolicy
  n_timesteps: !!float 1.5e5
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
    config: {n_agents: 4, attackers: [0]}

# Intersection8-v1 (Table II: 1-5 attackers of 8, experiments/paper/table2_intersection8_v1.yml): the same settings.
TrustComm/Intersection8-v1:
  policy: TrustCommPolicy
  n_timesteps: !!float 1.5e5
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
