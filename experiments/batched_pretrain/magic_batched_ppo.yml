# A pretraining run of Intersection-v1 on the batched backend (large-batch learner settings
# (docs/notes/training-cost.md: 64 worlds x 64 steps, minibatch 2048, 4 epochs), and a policy trained on one backend evaluated on
# the other. Same network and PPO constants as experiments/intersection_zero_shot/magic_complete_ppo.yml.
#
#   trustcomm train --env TrustComm/Intersection-v1 --method magic_complete -c experiments/batched_pretrain/magic_batched_ppo.yml --out runs/batched_magic
#   trustcomm evaluate runs/batched_magic --attackers 0 --n-episodes 50 --seeds 0 1          # on highway-env
#
# LaneMerge-v1 (the open question: its 20 s limit or the training budget?): the same learner for 1e6 steps,
#   trustcomm train --env TrustComm/LaneMerge-v1 --method magic_complete -c experiments/batched_pretrain/magic_batched_ppo.yml --out runs/batched_magic_lanemerge
TrustComm/Intersection-v1:
  policy: MagicPolicy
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
  policy_kwargs: {graph: complete, msg_dim: 16}
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}

TrustComm/LaneMerge-v1:
  policy: MagicPolicy
  backend: batched
  n_timesteps: !!float 1e6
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
  policy_kwargs: {graph: complete, msg_dim: 16}
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}

# LaneMerge-v2 (LaneMerge-v1 with 40 s): the same learner; the budget the campaign gives it is its pretrain.budget.
TrustComm/LaneMerge-v2:
  policy: MagicPolicy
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
  policy_kwargs: {graph: complete, msg_dim: 16}
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}

# Highway-v1 and Intersection8-v1: the same learner, for the learnability probes of docs/notes/v1-to-v2.md.
TrustComm/Highway-v1:
  policy: MagicPolicy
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
  policy_kwargs: {graph: complete, msg_dim: 16}
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}

TrustComm/Intersection8-v1:
  policy: MagicPolicy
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
  policy_kwargs: {graph: complete, msg_dim: 16}
  env_kwargs:
    config: {n_agents: 8, attackers: [0]}

# Highway-v2 (Highway-v1 with a 34 s limit): the same settings.
TrustComm/Highway-v2:
  policy: MagicPolicy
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
  policy_kwargs: {graph: complete, msg_dim: 16}
  env_kwargs:
    config: {n_agents: 4, attackers: [0]}
