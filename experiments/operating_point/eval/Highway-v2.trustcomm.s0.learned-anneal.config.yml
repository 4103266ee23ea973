TrustComm/Highway-v2:
  n_envs: 64
  n_steps: 64
  batch_size: 1024
  n_epochs: 10
  learning_rate: lin_1e-4
  gamma: 0.97
  gae_lambda: 0.95
  clip_range: 0.2
  ent_coef: 0.01
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    hidden_dim: 128
    latent_dim: 128
    critic_dim: 128
    graph: learned
    msg_dim: 16
    eta_trust: 0.5
  policy: TrustCommPolicy
  recipe: operating_point_anneal
  backend: batched
  n_timesteps: 800000.0
  tom_coef: 0.1
  trust_coef: 0.1
  recon_coef: 0.1
  env_kwargs:
    config:
      attackers:
      - 0
