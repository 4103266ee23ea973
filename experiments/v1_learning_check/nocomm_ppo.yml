# NoComm with the settings of experiments/intersection_zero_shot/*_complete_ppo.yml (what messages buy over no communication).
TrustComm/LaneMerge-v1:
  policy: NoCommPolicy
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
  policy_kwargs: {}
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}

TrustComm/Intersection-v1:
  policy: NoCommPolicy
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
  policy_kwargs: {}
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}

# LaneMerge-v2 (v1 with a 40 s limit): the LaneMerge-v1 settings.
TrustComm/LaneMerge-v2:
  policy: NoCommPolicy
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
  policy_kwargs: {}
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}
