TrustComm/LaneMerge-v2:
  policy: TrustCommPolicy
  n_timesteps: 200000.0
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
  tom_coef: 0.1
  trust_coef: 0.1
  recon_coef: 0.1
  policy_kwargs:
    graph: complete
    msg_dim: 16
    eta_trust: 0.5
  env_kwargs:
    config:
      n_agents: 4
      attackers:
      - 0
  backend: batched
  reuse_attack_messages: true
  callback:
  - sb3_trustcomm.callbacks.AttackCallback:
      start_timestep: 4000
      attack:
        name: pgd
        epsilon: 0.5
        alpha: 0.1
        steps: 10
        beta: 0.3
