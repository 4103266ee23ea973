TrustComm/Intersection8-v1:
  policy: MagicPolicy
  n_timesteps: 1000000.0
  n_envs: 64
  n_steps: 64
  batch_size: 2048
  n_epochs: 4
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
      n_agents: 8
      attackers:
      - 0
  backend: batched
