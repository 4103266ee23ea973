TrustComm/Intersection-v1:
  policy: MagicPolicy
  n_timesteps: 150000.0
  n_envs: 4
  n_steps: 256
  batch_size: 256
  n_epochs: 10
  learning_rate: 0.0003
  gamma: 0.97
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    graph: complete
    msg_dim: 16
  env_kwargs:
    config:
      n_agents: 4
      attackers:
      - 0
