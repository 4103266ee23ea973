# ame with the operating-point recipe (sb3_trustcomm/config/recipes.py: 64 x 64 rollout, minibatch 1024 x 10 epochs,
# widths 128) on every scenario (one `default` entry; the env id sets the number of agents), complete graph, one
# sender ablated per vote (ablate_k 1).
default:
  policy: AMEPolicy
  recipe: operating_point
  backend: batched
  n_timesteps: !!float 4e6
  policy_kwargs: {graph: complete, msg_dim: 16, ablate_k: 1}
  env_kwargs:
    config: {attackers: [0]}
