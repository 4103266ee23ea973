# Scaling study, IC3Net (its own learned gate, gated mean of the messages; see trustcomm_ppo.yml here).
TrustComm/Intersection8-v0:
  policy: IC3NetPolicy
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
  policy_kwargs: {msg_dim: 16}
  env_kwargs:
    config: {n_agents: 8, attackers: [0]}

# v1 scenarios (the default of run.sh): the same settings as the v0 entries above.
TrustComm/Intersection8-v1:
  policy: IC3NetPolicy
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
  policy_kwargs: {msg_dim: 16}
  env_kwargs:
    config: {n_agents: 8, attackers: [0]}
