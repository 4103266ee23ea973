# Adversarial re-training phase (paper Sec. V.B, Fig. 5): same hyper-parameters as the pretraining config, started
# from the pretrained weights (`trustcomm train --init-from`); PGD from agent 0 switches on at timestep 4000 (the first
# rollout boundary at or after it: 4 envs x 256 steps -> 4096). PGD has 5 steps here, not 10, because SB3 recomputes
# the attacked forward pass in every minibatch of train().
TrustComm/Intersection-v0:
  policy: MagicPolicy
  n_timesteps: !!float 3e4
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
    config: {n_agents: 4, attackers: [0]}
  callback:
    - sb3_trustcomm.callbacks.AttackCallback:
        start_timestep: 4000
        attack: {name: pgd, epsilon: 0.5, alpha: 0.2, steps: 5, beta: 0.0}

# v1 scenarios (the default of run.sh): the same settings as the v0 entries above.
TrustComm/Intersection-v1:
  policy: MagicPolicy
  n_timesteps: !!float 3e4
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
    config: {n_agents: 4, attackers: [0]}
  callback:
    - sb3_trustcomm.callbacks.AttackCallback:
        start_timestep: 4000
        attack: {name: pgd, epsilon: 0.5, alpha: 0.2, steps: 5, beta: 0.0}
