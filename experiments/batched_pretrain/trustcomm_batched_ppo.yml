# TrustComm pretraining on Intersection-v1 with the batched backend and the large-batch learner settings
# (docs/notes/training-cost.md: 64 worlds x 64 steps = 4096 samples per rollout, minibatch 2048, 4 epochs; the ToM LSTM and the
# TrustNet / f_Rec losses run over the whole minibatch). Same network, PPO constants and auxiliary-loss weights as
# experiments/intersection_zero_shot/trustcomm_complete_ppo.yml (the highway-env-trained TrustComm of the Table I grid),
# and the same n_timesteps as magic_batched_ppo.yml next to it. Clean pretraining (no attack during training).
#
#   trustcomm train --env TrustComm/Intersection-v1 -c experiments/batched_pretrain/trustcomm_batched_ppo.yml --seed 0 --out runs/batched_trustcomm
#   trustcomm evaluate runs/batched_trustcomm --attack none --attack pgd --n-episodes 100 --seeds 0 1     # highway-env
#   trustcomm evaluate runs/batched_trustcomm --backend batched --attack none --attack pgd --n-episodes 100 --seeds 0 1
TrustComm/Intersection-v1:
  policy: TrustCommPolicy
  backend: batched
  n_timesteps: !!float 6e5
  n_envs: 64
  n_steps: 64
  batch_size: 2048
  n_epochs: 4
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

# LaneMerge-v2 (LaneMerge-v1 with 40 s): the same learner; the budget the campaign gives it is its pretrain.budget.
TrustComm/LaneMerge-v2:
  policy: TrustCommPolicy
  backend: batched
  n_timesteps: !!float 6e5
  n_envs: 64
  n_steps: 64
  batch_size: 2048
  n_epochs: 4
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
  backend: batched
  n_timesteps: !!float 6e5
  n_envs: 64
  n_steps: 64
  batch_size: 2048
  n_epochs: 4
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
